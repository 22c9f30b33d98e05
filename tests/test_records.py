"""Typed suite and firmware-model records: a document that does not match the schema is refused
at load with one line naming the place, and code reading a record by a wrong name fails."""
import copy

import pytest

from testsupport import fw_fixtures as fx
from generator.cli.bench import _mac_lower_bound
from generator.codegen import fwmodel, render
from generator.core import records, suitefile
from generator.core.errors import InputError


@pytest.fixture(scope="module")
def suite_doc():
    doc = fx.make_suite(("A", "F"))
    doc.pop("content_hash")
    return doc


def _write(doc, path):
    return suitefile.write_suite(copy.deepcopy(doc), path)


def test_suite_round_trip_gives_a_typed_record(suite_doc, tmp_path):
    doc = suitefile.load_suite(_write(suite_doc, tmp_path / "s.json") and tmp_path / "s.json")
    rec = suitefile.suite_record(doc)
    assert sorted(rec.controllers) == ["A", "F"]
    assert rec.controllers["F"].plugins.rc.n == 200
    assert rec.controllers["F"].kfb_sos == doc["controllers"]["F"]["kfb_sos"]
    with pytest.raises(AttributeError):
        rec.controllers["F"].plugins.rc.bp_taps            # noqa: B018 - the misspelt read fails


@pytest.mark.parametrize("tamper, place", [
    (lambda c: c["plugins"]["rc"].__setitem__("bp_taps", []), "unknown field `bp_taps`"),
    (lambda c: c.__setitem__("rp_peak", "0.9"), "Expected `float`, got `str`"),
    (lambda c: c["plugins"]["ff"].pop("preview"), "missing required field `preview`"),
    (lambda c: c["kfb_z"].__setitem__("nmu", [1.0]), "unknown field `nmu`"),
])
def test_suite_that_breaks_the_schema_is_one_input_error(suite_doc, tmp_path, tamper, place):
    doc = copy.deepcopy(suite_doc)
    tamper(doc["controllers"]["F"])
    path = tmp_path / "bad.json"
    _write(doc, path)
    with pytest.raises(InputError) as err:
        suitefile.load_suite(path)
    msg = str(err.value)
    assert str(path) in msg and "controller F" in msg and place in msg
    assert "\n" not in msg


def test_firmware_model_is_checked_before_render(tmp_path):
    model = fx.make_model(("A",))
    fwmodel.record(model)
    bad = copy.deepcopy(model)
    bad["controllers"][0]["rc"]["sections"] = bad["controllers"][0]["rc"].pop("sec")
    with pytest.raises(InputError, match="unknown field `sections`"):
        render.render(bad, "host", tmp_path / "fw")
    assert not (tmp_path / "fw").exists()


def test_mac_bound_counts_the_one_over_b_plus_sections():
    ctrl = copy.deepcopy(fx.make_model(("A",))["controllers"][0])
    base = _mac_lower_bound(ctrl)["all"] - 5 * len(ctrl["rc"]["sec"])
    ctrl["rc"]["sec"] = [[1.0, -0.5, 0.0, -0.4, 0.0], [1.0, 0.2, 0.1, 0.3, 0.05]]   # two sections of 1/B^+
    assert _mac_lower_bound(ctrl)["all"] == base + 10
    del ctrl["rc"]["sec"]
    with pytest.raises(InputError, match="missing required field `sec`"):
        _mac_lower_bound(ctrl)


def test_record_types_cover_what_the_design_writes():
    """Every field design_range and build_firmware_model write has a typed place in the records."""
    assert set(suitefile.CONTROLLER_KEYS) <= set(records.Controller.__struct_fields__)
    assert {"rc", "ff", "sos", "name"} == set(records.FwController.__struct_fields__)

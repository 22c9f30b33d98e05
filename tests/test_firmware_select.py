"""Automatic controller selection (issue 17): the generated table and hc_select() against its Python
twin, and the auto mode in the generated firmware closed around a plant: switches follow the scale,
no chatter at a boundary, a manual choice overrides auto until auto_select, telemetry reports it."""
import shutil
import subprocess

import numpy as np
import pytest

from testsupport import fw_fixtures as fx
from generator.core import wire as pr
from generator.codegen import render as fw
from generator.codegen import selection
from generator.codegen.fwmodel import build_firmware_model

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

NAMES = ("A", "C", "F")
RANGES = {"A": [0.5], "C": [0.5, 1.0, 2.0], "F": [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]}


def _suite():
    s = fx.make_suite(NAMES)
    for n in NAMES:
        s["controllers"][n]["range_amplitudes_mm"] = RANGES[n]
    return s


def _model(validation=None, names=NAMES):
    s = _suite()
    return build_firmware_model(s, list(names), fx.cam_table(), suite_hash=s["content_hash"],
                                validation=validation)


def _valid(**col2):
    return {"controllers": {n: {"max_allowable_amplitude_mm": col2.get(n, 1.0), "steps": {}} for n in NAMES}}


def test_table_follows_ranges_and_validation():
    sel = _model()["selection"]
    assert [r["name"] for r in sel["table"]] == ["A", "C", "F"] and not sel["validated"]
    t = np.asarray(fx.cam_table())
    assert sel["cam_amp_m"] == pytest.approx((t.max() - t.min()) / 2)
    v = _valid(A=None)
    v["controllers"]["C"]["steps"] = {"4.0": {"unstable": True}}
    sel = _model(v)["selection"]
    assert [r["name"] for r in sel["table"]] == ["F"]
    assert [x["name"] for x in sel["excluded"]] == ["A", "C"]
    assert "Table I column 2: none" in sel["excluded"][0]["why"] and "unstable step at 4 mm" in sel["excluded"][1]["why"]


def test_python_rule():
    sel = _model()["selection"]
    amp, m, h = sel["cam_amp_m"], sel["margin"], sel["hysteresis"]
    up = {n: RANGES[n][-1] * 1e-3 / (amp * (1 + m)) for n in NAMES}      # boundary scales
    R = pr.SELECT_REASON
    assert selection.select(sel, 0, 0.5 * up["A"]) == (0, R["IN_RANGE"])
    assert selection.select(sel, 0, 1.01 * up["A"]) == (1, R["UP"])
    assert selection.select(sel, 1, 0.99 * up["A"]) == (1, R["HOLD"])     # inside the band: kept
    assert selection.select(sel, 1, (1 - h) * 0.99 * up["A"]) == (0, R["DOWN"])
    assert selection.select(sel, 2, 0.5 * up["A"]) == (0, R["DOWN"])
    assert selection.select(sel, 0, 1.5 * up["F"]) == (2, R["ABOVE_ALL"])
    assert selection.select(sel, 7, 0.5 * up["A"]) == (0, R["IN_RANGE"])  # not in the table: none


@pytest.fixture(scope="module")
def select_lib(tmp_path_factory):
    """hc_select.c of the host build on its own (double, as the Python twin)."""
    import cffi
    out = tmp_path_factory.mktemp("sel")
    fw.render(_model(), "host", out)
    so = out / "libsel.so"
    subprocess.run(["gcc", "-std=c99", "-O2", *fw.WARN, "-fPIC", "-shared", str(out / "hc_select.c"),
                    "-o", str(so)], check=True)
    ffi = cffi.FFI()
    ffi.cdef("uint32_t hc_select(uint32_t current, double scale, double cam_amp_m, double speed_ratio, "
             "uint32_t band, uint8_t *reason);")
    return ffi, ffi.dlopen(str(so))


def test_c_select_equals_python_twin(select_lib):
    ffi, lib = select_lib
    sel = _model()["selection"]
    why = ffi.new("uint8_t *")
    n = 0
    for cur in (0, 1, 2, 3):
        for scale in np.r_[np.linspace(-1.2, 1.2, 2401), 0.0]:
            got = lib.hc_select(cur, float(scale), sel["cam_amp_m"], 1.0, 0, why)
            assert (got, why[0]) == selection.select(sel, cur, float(scale)), (cur, scale)
            n += 1
    assert n == 4 * 2402


# --- auto mode in the firmware, closed around the linear plant ----------------------------------
@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return fw.build_host_library(_model(), tmp_path_factory.mktemp("fw-sel"))


def _run(lib, n, events):
    rec = fx.c_closed_loop(fw.HostFirmware(lib), n, events, extra={"reason": "select_reason", "auto": "auto_select"})
    return rec, rec["tx"]


_changes = fx.changes


def test_auto_mode_follows_the_scale_without_chatter(lib):
    sel = _model()["selection"]
    amp, m = sel["cam_amp_m"], sel["margin"]
    b_af = RANGES["A"][-1] * 1e-3 / (amp * (1 + m))        # A/C boundary (scale)
    b_cf = RANGES["C"][-1] * 1e-3 / (amp * (1 + m))        # C/F boundary
    ev = {0: pr.encode_auto_select(1), 2000: pr.encode_set_cam_scale(2, 0.05)}
    # then hover +-2 % around the C/F boundary (inside the 10 % band), every 200 ticks
    k, seq = 8000, 3
    ev[k] = pr.encode_set_cam_scale(seq, float(b_cf * 1.02))
    for j in range(12):
        k += 600
        seq += 1
        ev[k] = pr.encode_set_cam_scale(seq, float(b_cf * (0.98 if j % 2 == 0 else 1.02)))
    n_hover_end = k + 600
    ev[n_hover_end] = pr.encode_set_cam_scale(seq + 1, 0.05)
    # a manual choice overrides auto, then auto again
    ev[n_hover_end + 3000] = pr.encode_set_controller(seq + 2, 2)
    ev[n_hover_end + 4000] = pr.encode_auto_select(seq + 3)
    n = n_hover_end + 6000
    rec, tx = _run(lib, n, ev)
    c = rec["controller"]
    assert c[0] == 2                                       # auto from the first tick: F at full scale
    assert _changes(c[:8000]) == [2, 1, 0]                 # down through C to A, one switch each
    assert b_af < 0.2 and rec["scale"][7999] == pytest.approx(0.05, abs=1e-6)
    # rising past the C/F boundary: up to F (past C), then hovering inside the band: no switch
    hover = c[8000:n_hover_end]
    assert _changes(hover)[-1] == 2 and _changes(hover).count(2) == 1
    assert set(rec["reason"][8000 + 2000:n_hover_end].astype(int)) <= {pr.SELECT_REASON["HOLD"],
                                                                      pr.SELECT_REASON["IN_RANGE"]}
    # manual F at scale 0.05: stays F, reason MANUAL, auto off; auto again: back to A
    man = slice(n_hover_end + 3001, n_hover_end + 4000)
    assert np.all(rec["auto"][man] == 0) and np.all(rec["reason"][man] == pr.SELECT_REASON["MANUAL"])
    assert c[n_hover_end + 3999] == 2
    assert np.all(rec["auto"][n_hover_end + 4001:] == 1) and c[-1] == 0
    # telemetry: every sample's select field is the firmware's reason at that tick; ACKs applied
    frames = pr.FrameDecoder().feed(tx)
    got = {}
    for f in frames:
        if f.name == "telemetry":
            for j, r in enumerate(f.records):
                got[f.values["first_index"] + j * f.values["decimation"]] = r["select"]
    assert len(got) == n and all(got[i] == int(rec["reason"][i]) for i in range(n))
    acks = [f.values for f in frames if f.name == "ack" and f.values["cmd_id"] == pr.BY_NAME["auto_select"].id]
    assert [a["result"] for a in acks] == [pr.RESULT["ACCEPTED"]] * 2


def test_auto_select_deferred_while_holding(lib):
    rec, tx = _run(lib, 3000, {0: pr.encode_stop(1), 2900: pr.encode_auto_select(2)})
    acks = [f.values for f in pr.FrameDecoder().feed(tx) if f.name == "ack"]
    a = [x for x in acks if x["cmd_id"] == pr.BY_NAME["auto_select"].id]
    assert a and a[0]["result"] == pr.RESULT["DEFERRED"] and a[0]["reason"] == pr.REASON["NOT_TRACKING"]
    assert rec["auto"][-1] == 1 and rec["controller"][-1] == 0   # stored, nothing switched while holding

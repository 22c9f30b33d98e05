"""`hydracam verify` end to end on the demo suite, with a few rigs of the tolerance spec: the
verification file carries the campaign's shares (recomputed here from its Parquet rows), the six
corner rigs at both scales, and a verdict that follows its criteria; generate then accepts or
refuses the suite by it."""
import json

import pytest

from generator import cli
from sim.campaign import verify

pytestmark = pytest.mark.acceptance


@pytest.fixture(scope="module")
def verified(default_suite_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("verify")
    doc = verify.verify_suite(default_suite_file, samples=3, out_dir=out, workers=1, show_progress=False,
                              log=lambda *a: None)
    return doc, out


def test_shares_are_those_of_the_stored_rows(verified):
    import pyarrow.parquet as pq
    doc, out = verified
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 3 * 2 * 2
    for g in doc["groups"]:
        mine = [r for r in rows if r["controller"] == g["controller"] and r["scale"] == g["scale"]]
        assert g["n"] == len(mine) == 3
        assert g["stable_fraction"] == sum(r["status"] == "ok" for r in mine) / 3
        assert all(r["size_rms_um"] is not None and r["predicted_rms_um"] is not None for r in mine)
        assert len(g["worst"]) == 3


def test_corners_and_verdict(verified, default_suite_file, tmp_path):
    doc, _ = verified
    assert [(r["row"], r["scale"]) for r in doc["corners"]] == [(c[0], s) for c in verify.CORNERS for s in (1.0, 0.1)]
    assert doc["passed"] == all(x["holds"] for x in doc["criteria"])
    stored = json.loads(verify.verification_path(default_suite_file).read_text())
    assert stored["suite_hash"] == doc["suite_hash"] and stored["passed"] == doc["passed"]
    rc = cli.main(["generate", "--suite", str(default_suite_file), "--target", "host", "--controllers", "F",
                   "--out", str(tmp_path / "fw")])
    assert rc == (0 if doc["passed"] else 2)


@pytest.fixture(scope="module")
def banded_verified(default_suite, tmp_path_factory):
    """A two-band suite made of the store's default design (its A and F in each band: the
    machinery, not the physics) verified on 3 rigs of the drift spec: each rig runs its band's."""
    from generator.core.suitefile import write_suite
    from generator.design.bands import assemble
    out = tmp_path_factory.mktemp("verify-bands")
    one = {**default_suite, "controllers": {k: default_suite["controllers"][k] for k in ("A", "F")}}
    spec = {"path": out / "bands.toml", "ranges": ["A", "F"],
            "bands": [{"name": "cold", "ranges": {"oil_temp_c": [20.0, 40.0], "mass_kg": [8.0, 11.0]},
                       "frf": [out / "a.csv"], "designed_at": []},
                      {"name": "warm", "ranges": {"oil_temp_c": [40.0, 60.0], "mass_kg": [8.0, 11.0]},
                       "frf": [out / "b.csv"], "designed_at": []}]}
    write_suite(assemble(spec, [one, one]), out / "suite.json")
    doc = verify.verify_suite(out / "suite.json", samples=3, out_dir=out / "campaign", workers=1,
                              show_progress=False, log=lambda *a: None)
    return doc, out


def test_banded_verify_runs_each_rig_with_its_band(banded_verified):
    import pyarrow.parquet as pq

    from generator.core.suitefile import band_of, load_suite
    from sim.conditions import condition_model, sensed
    from sim.rigparams import load_rig
    doc, out = banded_verified
    assert doc["target"] == "generic-f32"
    suite = load_suite(out / "suite.json")
    model = condition_model(load_rig())
    rows = pq.read_table(out / "campaign" / "results.parquet").to_pylist()
    want = {}
    for r in rows:
        cond = sensed(model, {"hydraulics_beta": r["hydraulics_beta"], "actuator_mass": r["actuator_mass"]})
        want[r["case"]] = band_of(suite["bands"], cond)["name"]
        assert r["status"] != "no band"
    per = {b["band"]: b["n_cases"] for b in doc["bands"]}
    assert sum(per.values()) == len(rows) == 12
    assert per == {n: list(want.values()).count(n) for n in set(want.values())}
    for c in doc["corners"]:                    # the corner's condition picks its band
        beta = 0.8e9 * c["change"].get("hydraulics_beta", 1.0)
        assert c["band"] == ("cold" if beta > 0.8e9 else "warm" if beta < 0.8e9 else "cold")

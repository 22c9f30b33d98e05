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

"""Issue 25's six rig rows get the verdict their error deserves (sim.verdicts on the C engine).

F with all plug-ins on the demo suite of the default rig, one rig-file change at a time
(sim.campaign.verify.CORNERS), at full and 1/10 scale: a run is "ok" only when its error is
within sim.verdicts.ERROR_FACTOR of what eq. (21) predicts (noise floor ERROR_FLOOR_M) and no
limit cycle; a bounded run with millimetres of error is "failed" with the factor, never
"steady state"; every run keeps the size of its error.  The nominal row stays ok and within the
paper's full-scale figures."""
import pytest

from generator.core.paper import TABLE3
from sim import verdicts
from sim.campaign.verify import CORNERS
from sim.boards.emulator import run_case_c
from sim.rigparams import load_rig
from sim.experiments.tracking import TrackingCase

pytestmark = pytest.mark.acceptance


@pytest.fixture(scope="module")
def rows(default_suite):
    rig = load_rig()
    out = {}
    for label, _, change in CORNERS:
        params = rig.with_values(**{k: rig.values[k] * f for k, f in change.items()}) if change else rig
        for scale in (1.0, 0.1):
            out[label, scale] = run_case_c(default_suite, TrackingCase("F", scale), params)
    return out


@pytest.mark.parametrize("label", [c[0] for c in CORNERS])
@pytest.mark.parametrize("scale", (1.0, 0.1))
def test_the_verdict_matches_the_size_of_the_error(rows, label, scale):
    res = rows[label, scale]
    size = res["size"]
    assert size and size["size_rms_um"] > 0                          # every run keeps its size
    bound_um = verdicts.ERROR_FACTOR * max(res["predicted_rms_um"], verdicts.ERROR_FLOOR_M * 1e6)
    if not res["unstable"]:
        assert res["reason"] == "" and res["metrics"]["rms_um"] <= bound_um
    elif res["failed"]:
        assert res["reason"].startswith("failed: error ") and res["metrics"]["rms_um"] > bound_um
        assert verdicts.unstable_label(res["reason"]).startswith("failed")
    else:
        assert verdicts.unstable_label(res["reason"]).startswith("unstable (")
    if size["size_cycles"] == 5 and size["size_rms_um"] > bound_um * 1.01:
        assert res["unstable"], f"{label} x{scale:g}: {size['size_rms_um']:.0f} um RMS passed as steady state"


def test_the_nominal_rig_is_ok_within_the_paper(rows):
    paper = TABLE3[1.0]["F"]
    full, tenth = rows["none", 1.0], rows["none", 0.1]
    assert not full["unstable"] and not tenth["unstable"]
    assert full["metrics"]["max_um"] <= paper[0] and full["metrics"]["rms_um"] <= paper[2]

"""The rig's integrator in closed loop (issue 28): full-scale cam tracking with F on the float32
build, integrator scheme 2 (3 sub-steps raised by the stiffness bound) and scheme 1 against
scheme 2 at 40 sub-steps (the converged solution), the same suite, seed and noise realisation.

The suite, not the rig, made scheme 2's full-scale F error 15.7 um (docs/calibrate.md): with one
suite the three integrators give the same Table III figures.  The loop rejects plant errors (a
1 % heavier mass moves F's RMS by 2 % and the error trace by 0.35 um RMS, as scheme 2 does), so
what resolves the integrator itself is the open-loop test in tests/test_rig_integrator.py; this
checks that nothing the integrator does at full-scale flow (the stiffness bound's extra steps
synchronised with the cam) reaches the tracking figures.  One suite (the default's, from the
store), three runs of SETTLE + 5 cycles, about 5 s of CPU besides the suite."""
import numpy as np
import pytest

from sim.rigparams import load_rig

SETTLE = 60
RMS_TOL = 0.05
"""F's five-cycle RMS against the converged run's: measured -0.1 % (scheme 2) and +0.1 % (scheme 1)
on the default suite at 60 settle cycles; a 1 % heavier moving mass +2 %."""
TRACE_TOL_M = 1.0e-6
"""RMS of the difference of the error traces: measured 0.35 um (scheme 2), 0.23 um (scheme 1),
below one encoder count (0.6 um) apart at most two counts (1.2 um max)."""
SCHEMES = {
    "scheme 2": {"integrator_scheme": 2.0, "integrator_substeps": 3.0},
    "scheme 2, 40 sub-steps": {"integrator_scheme": 2.0, "integrator_substeps": 40.0},
    "scheme 1": {"integrator_scheme": 1.0, "integrator_substeps": 10.0},
}


@pytest.fixture(scope="module")
def runs(default_suite):
    from sim.boards.emulator import run_case_c
    from sim.experiments.tracking import TrackingCase
    case = TrackingCase("F", 1.0, ("fb", "rc", "ff"), seed=0, settle_cycles=SETTLE)
    out = {}
    for label, values in SCHEMES.items():
        res = run_case_c(default_suite, case, load_rig().with_values(**values), target="generic-f32")
        assert not res["unstable"], f"{label}: {res['reason']}"
        out[label] = res
    return out


@pytest.mark.parametrize("label", ["scheme 2", "scheme 1"])
def test_full_scale_tracking_error_is_the_converged_integrators(runs, label):
    ref, got = runs["scheme 2, 40 sub-steps"], runs[label]
    assert got["metrics"]["rms_um"] == pytest.approx(ref["metrics"]["rms_um"], rel=RMS_TOL)
    d = np.asarray(got["error_m"], float) - np.asarray(ref["error_m"], float)
    assert np.sqrt(np.mean(d ** 2)) < TRACE_TOL_M

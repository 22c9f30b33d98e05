"""Calibration round trips (issue 28): three rigs of our own (tests/rigs/, each physically argued
in its sources) are measured with seed 1, calibrated from the default rig with `--free auto`, and
the calibrated twin is checked on what it was not fitted on: the FRF family measured with seed 2,
and the parameters the data identify."""
import math
from pathlib import Path

import numpy as np
import pytest

from sim.analyzer import SweepSettings
from sim.calibrate import FREE_AUTO, calibrate, identifiable
from sim.measure import measure_rig
from sim.rigparams import load_rig

RIGS = Path(__file__).with_name("rigs")
AMPS = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
GRID = SweepSettings(n_freq=24)          # 1-500 Hz; the CLI's files have 64 points or more
_CACHE: dict[str, dict] = {}


def roundtrip(name: str) -> dict:
    if name not in _CACHE:
        truth = load_rig(RIGS / name)
        frf = measure_rig(truth, AMPS, GRID, seed=1, jobs=2, show_progress=False)
        cal = calibrate(frf, load_rig(), FREE_AUTO, n_starts=2, seed=0, workers=2, max_nfev=40, log=lambda m: None)
        check_truth = measure_rig(truth, AMPS, GRID, seed=2, jobs=2, show_progress=False)
        check_twin = measure_rig(cal.fitted, AMPS, GRID, seed=2, jobs=2, show_progress=False)
        _CACHE[name] = {"truth": truth, "cal": cal, "h_truth": check_truth, "h_twin": check_twin}
    return _CACHE[name]


@pytest.mark.acceptance
@pytest.mark.parametrize("name", ["heavy_warm.toml", "close_mounted.toml", "small_valve.toml"])
def test_twin_frf_matches_truth_with_another_seed(name):
    rt = roundtrip(name)
    f = rt["h_truth"].freqs_hz
    low = f < 200.0
    ratio = rt["h_twin"].response[:, low] / rt["h_truth"].response[:, low]
    worst_db = np.max(np.abs(20 * np.log10(np.abs(ratio))), axis=1)
    worst_deg = np.max(np.abs(np.degrees(np.angle(ratio))), axis=1)
    print(f"{name}: worst dB per amplitude {np.round(worst_db, 3)}, deg {np.round(worst_deg, 2)}")
    assert np.all(worst_db < 1.0) and np.all(worst_deg < 10.0)


@pytest.mark.acceptance
@pytest.mark.parametrize("name", ["heavy_warm.toml", "close_mounted.toml", "small_valve.toml"])
def test_identifiable_parameters_within_10_percent(name):
    rt = roundtrip(name)
    cal, truth = rt["cal"], rt["truth"]
    ok = identifiable(cal)
    errs = {k: cal.estimate[k] / truth.values[k] - 1.0 for k in ok}
    print(f"{name}: identifiable {ok}; errors {({k: round(v, 4) for k, v in errs.items()})}; "
          f"groups {[g['members'] for g in cal.groups]}")
    assert ok, "the data identify no parameter"
    assert all(abs(e) < 0.10 for e in errs.values())
    # the parameters the truth changed are found: identified within 10 %, or in a group whose
    # determined combination is within 10 %
    changed = [k for k in FREE_AUTO if truth.values[k] != load_rig().values[k]]
    for k in changed:
        if k in ok:
            continue
        g = next(g for g in cal.groups if k in g["members"])
        assert len(g["members"]) == 2, g
        (a, ca), (b, cb) = g["direction"].items()
        # along the group's direction (ca, cb) the data do not move: what they fix is the
        # combination w . ln(theta) with w = (cb, -ca), here within 10 % (relative, in log)
        est = cb * math.log(cal.estimate[a]) - ca * math.log(cal.estimate[b])
        tru = cb * math.log(truth.values[a]) - ca * math.log(truth.values[b])
        assert abs(est - tru) < 0.10 * math.hypot(ca, cb), (k, g)

"""Calibration round trips (issue 28): three rigs of our own (tests/rigs/, each physically argued
in its sources) are measured with seed 1, calibrated with `--free auto` from the default rig carrying
the truth's data-sheet entries (CATALOGUE: the valve's rated flow, as a user writes it into START.toml), and
the calibrated twin is checked on what it was not fitted on: the FRF family measured with seed 2,
and the parameters the data identify."""
import math
from pathlib import Path

import numpy as np
import pytest

from sim.analyzer import SweepSettings
from sim.experiments.calibrate import CATALOGUE, FREE_AUTO, calibrate, identifiable
from sim.measure import measure_rig
from sim.rigparams import load_rig

RIGS = Path(__file__).with_name("rigs")
AMPS = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
GRID = SweepSettings(n_freq=24)          # 1-500 Hz; the CLI's files have 64 points or more
_CACHE: dict[str, dict] = {}
# one xdist group per rig (tests/conftest.py): a rig's three tests share its round trip (_CACHE, made
# once per process), and the three rigs run on two workers side by side
RIG_PARAMS = [pytest.param(n, marks=pytest.mark.xdist_group(f"calibrate_roundtrip-{n}"))
              for n in ("heavy_warm.toml", "close_mounted.toml", "small_valve.toml")]


def roundtrip(name: str) -> dict:
    if name not in _CACHE:
        truth = load_rig(RIGS / name)
        frf = measure_rig(truth, AMPS, GRID, seed=1, jobs=2, show_progress=False)
        # one start, the default rig (the "calibrate from the default as the start"); the
        # seeded multi-start itself is tested in test_calibrate.py (a second start took this module
        # from 387 to 675 s of CPU; on small_valve it ended above the first: cost 21.715 vs 21.707)
        # the start: the default rig with the truth's data-sheet entries (the valve's rated flow),
        # what a user writes into START.toml; the rest is fitted
        start = load_rig().with_values(**{k: truth.values[k] for k in CATALOGUE})
        cal = calibrate(frf, start, FREE_AUTO, n_starts=1, seed=0, workers=1, max_nfev=40, log=lambda m: None)
        check_truth = measure_rig(truth, AMPS, GRID, seed=2, jobs=2, show_progress=False)
        check_twin = measure_rig(cal.fitted, AMPS, GRID, seed=2, jobs=2, show_progress=False)
        _CACHE[name] = {"truth": truth, "cal": cal, "h_truth": check_truth, "h_twin": check_twin}
    return _CACHE[name]


@pytest.mark.acceptance
@pytest.mark.parametrize("name", RIG_PARAMS)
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
@pytest.mark.parametrize("name", RIG_PARAMS)
def test_identifiable_parameters_within_10_percent(name):
    rt = roundtrip(name)
    cal, truth = rt["cal"], rt["truth"]
    ok = identifiable(cal)
    errs = {k: cal.estimate[k] / truth.values[k] - 1.0 for k in ok}
    print(f"{name}: identifiable {ok}; errors {({k: round(v, 4) for k, v in errs.items()})}; "
          f"groups {[g['members'] for g in cal.groups]}")
    assert ok, "the data identify no parameter"
    assert all(abs(e) < 0.10 for e in errs.values())
    # what the data determine is found: the log-error with the unseparable directions (the
    # Jacobian's near-null space, cal.groups' vectors) projected out is within 10 % everywhere,
    # so every changed parameter is either identified or moved along a direction the data
    # cannot see (e.g. beta and v_dead only through beta / V)
    d = np.array([math.log(cal.estimate[k] / truth.values[k]) for k in cal.names])
    vu = np.array([g["vector"] for g in cal.groups]).reshape(-1, len(cal.names))
    q, _ = np.linalg.qr(vu.T) if vu.size else (np.zeros((len(cal.names), 0)), None)
    d_seen = d - q @ (q.T @ d)
    print(f"{name}: log-error with the unseparable directions removed, max {np.max(np.abs(d_seen)):.4f}")
    assert np.max(np.abs(d_seen)) < 0.10

STEP_MM = (0.1, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)      # Table II's steps (and its 0.1 mm base)


def _closed_loop(suite, suite_file, rig_path) -> dict:
    """Table II's verdict per controller and step, and the full-scale Table III cells of A and F."""
    from sim.experiments.table3 import run_table3_cases, table3_cases
    from sim.experiments.validate import step_response
    rig = load_rig(rig_path)
    steps = {(n, a): step_response(rig, suite["controllers"][n]["kfb_sos"], a, seed=2).unstable
             for n in "ABCDEF" for a in STEP_MM}
    cases = [c for c in table3_cases(["A", "F"], (1.0,), 2) if c.plugins == ("fb", "rc", "ff")]
    rows = run_table3_cases(str(suite_file), cases, str(rig_path), None, "python", 2, show_progress=False)
    cells = {r["case"]["controller"]: r for r in rows}
    return {"steps": steps, "cells": cells}


CLOSED_LOOP_PARAMS = [
    # heavy_warm fails at full scale on truth and twin for a reason the suite does not change (12.1 kN
    # asked of an 11.2 kN stall force): asserted
    pytest.param("heavy_warm.toml", marks=pytest.mark.xdist_group("calibrate_roundtrip-heavy_warm.toml")),
    # re-measured on the merged suite (the fresh-clone run of 4ec1484, where it XPASSed): asserted
    pytest.param("close_mounted.toml", marks=pytest.mark.xdist_group("calibrate_roundtrip-close_mounted.toml")),
    # re-measured after main e5998bc: F RMS 5.10 vs 5.12 um, A/F 0.970 vs 0.976, 42 of 42 verdicts
    pytest.param("small_valve.toml", marks=pytest.mark.xdist_group("calibrate_roundtrip-small_valve.toml")),
]


@pytest.mark.acceptance
# measured 2026-12-18 on main 28a4a7c's default suite (valve_w_area from the truth's data sheet, the other 7 fitted): 42 of 42
# Table II verdicts agree on each rig; small_valve F RMS 4.69 (truth) vs 4.78 um (twin), A/F 0.835
# vs 0.743; heavy_warm and close_mounted: A and F fail at full scale on truth and twin alike
# (heavy_warm: 12 kg x 1005 m/s^2 = 12.1 kN over the 11.2 kN stall force A x p_supply)
@pytest.mark.parametrize("name", CLOSED_LOOP_PARAMS)
def test_twin_closed_loop_verdicts_agree(name, default_suite, default_suite_file, tmp_path):
    """What the twin was never fitted on: Table II stable/unstable for every controller and step,
    and the full-scale A/F and F RMS within 15 % (the default rig's suite as the probe, seed 2)."""
    from sim.experiments.calibrate import rig_toml, write_atomic
    rt = roundtrip(name)
    twin_path = tmp_path / "twin.toml"
    write_atomic(twin_path, rig_toml(rt["cal"], "frf.csv", "sha256 test", "test"))
    truth = _closed_loop(default_suite, default_suite_file, RIGS / name)
    twin = _closed_loop(default_suite, default_suite_file, twin_path)
    differ = [k for k in truth["steps"] if truth["steps"][k] != twin["steps"][k]]
    ct, cw = truth["cells"], twin["cells"]

    def rms(cell):
        return None if cell["unstable"] else cell["metrics"]["rms_um"]
    fig = {side: {n: rms(cells[n]) for n in "AF"} for side, cells in (("truth", ct), ("twin", cw))}
    why = {side: {n: cells[n].get("reason", "") for n in "AF" if cells[n]["unstable"]} for side, cells in (("truth", ct), ("twin", cw))}
    print(f"{name}: Table II verdicts differ at {differ} of {len(truth['steps'])}; "
          f"full-scale RMS (um, None = unstable) {fig}; unstable because {why}")
    assert differ == []
    # the full-scale verdicts agree (a twin that mispredicts instability is not done); where the
    # truth is stable the twin's F RMS is within 15 %, and A/F where A is stable on both
    f_t, f_w = fig["truth"]["F"], fig["twin"]["F"]
    a_t, a_w = fig["truth"]["A"], fig["twin"]["A"]
    assert (f_t is None) == (f_w is None) and (a_t is None) == (a_w is None)
    if f_t is not None:
        assert abs(f_w / f_t - 1) < 0.15
        if a_t is not None:
            assert abs((a_w / f_w) / (a_t / f_t) - 1) < 0.15

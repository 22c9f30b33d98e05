"""The rig's integrator (issue 28): scheme 2 (continuous-input RK4, stiffness-aware step count)
against its own converged solution, its stiffness bound where the fixed step would not hold, and
schema-1 rig files still loading with the integrator they were written for."""
import re

import numpy as np
import pytest

from sim.analyzer import SweepSettings, measure_amplitude
from sim.rig import Rig
from sim.rigparams import ADDED_DEFAULTS, DEFAULT_RIG, load_rig

TOLERANCE = 2.5e-3
"""Stated tolerance of scheme 2 with the default rig's 3 sub-steps: the FRF's largest relative
deviation from the converged (40 sub-step) solution, 1-500 Hz, noise and ripple off (measured
2.1e-3 at 0.5 mm, 1.6e-3 at 5 mm on the 64-point grid; scheme 1 with 10 sub-steps: 1.2e-3
against the same reference)."""


SCHEME2 = {"integrator_scheme": 2.0, "integrator_substeps": 3.0}


def _quiet(**changes):
    return load_rig().with_values(lvdt_noise_rms=0.0, hydraulics_ripple_rel=0.0, **{**SCHEME2, **changes})


@pytest.mark.parametrize("amp_mm", [0.5, 5.0])
def test_scheme2_frf_within_stated_tolerance_of_converged(amp_mm):
    st = SweepSettings(n_freq=24)
    rig = _quiet()
    _, h = measure_amplitude(rig, amp_mm, st, seed=0)
    _, h_ref = measure_amplitude(_quiet(integrator_substeps=40.0), amp_mm, st, seed=0)
    dev = np.max(np.abs(h / h_ref - 1.0))
    assert dev < TOLERANCE
    # and the integrator error is not nothing: 3 sub-steps are not the converged solution
    assert dev > 1e-6


def test_stiffness_bound_adds_steps_where_fixed_steps_would_not_hold():
    """A rig with a small dead volume and a large valve: the laminar-orifice pole near supply or
    tank pressure, beta/V Cd w x_s sqrt(2/rho)/sqrt(dp_l), is far beyond 3 fixed RK4 steps'
    stability; scheme 2 raises the step count there and stays on the converged solution."""
    stiff = dict(hydraulics_v_dead=3e-6, valve_w_area=0.12, valve_dp_laminar=5e4)
    u = np.r_[np.zeros(200), np.full(600, 8e-3), np.full(600, -8e-3)]   # wide-open spool runs
    runs = {}
    for n in (3.0, 40.0):
        rig = Rig(_quiet(integrator_substeps=n, **stiff), seed=0)
        runs[n] = rig.run(u)["position_m"]
        if n == 3.0:
            assert rig._r.stiff_periods > 0
    assert np.all(np.isfinite(runs[3.0]))
    assert np.max(np.abs(runs[3.0] - runs[40.0])) < 1e-3 * np.max(np.abs(runs[40.0]))


def test_same_seed_same_numbers_and_the_noise_realisation_of_scheme_1():
    u = 1e-3 * np.sin(2 * np.pi * 37.0 * 5e-4 * np.arange(4000))
    s2 = load_rig().with_values(**SCHEME2)
    a = Rig(s2, seed=3).run(u)["lvdt_m"]
    b = Rig(s2, seed=3).run(u)["lvdt_m"]
    c = Rig(s2, seed=4).run(u)["lvdt_m"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # the noise is drawn on scheme 1's grid: with the same seed the two schemes differ by the
    # integrator only (1e-6 m on this 1 mm run), another seed's noise differs by far more
    old = Rig(load_rig().with_values(integrator_scheme=1.0, integrator_substeps=10.0), seed=3).run(u)["lvdt_m"]
    assert np.max(np.abs(old - a)) < 0.2 * np.max(np.abs(c - a))


def _without(tmp_path, *keys):
    text = DEFAULT_RIG.read_text()
    for key in keys:
        text, n = re.subn(rf"^{key} = .*\n", "", text, count=1, flags=re.M)
        assert n == 1, key
    path = tmp_path / "old.toml"
    path.write_text(text)
    return path


def test_schema1_file_without_added_entries_gets_their_documented_defaults(tmp_path):
    """A file written before air_fraction, air_polytropic and scheme existed loads; it runs the
    integrator it was written for (scheme 1), exactly as with those entries spelt out at their
    defaults."""
    old = load_rig(_without(tmp_path, "air_fraction", "air_polytropic", "scheme"))
    assert set(old.defaulted) == {"hydraulics.air_fraction", "hydraulics.air_polytropic", "integrator.scheme"}
    for (section, key), (value, meaning) in ADDED_DEFAULTS.items():
        assert old.values[f"{section}_{key}"] == value and meaning
    assert old.values["integrator_scheme"] == 1
    explicit = load_rig().with_values(integrator_scheme=1.0, integrator_substeps=10.0)
    u = 1e-3 * np.sin(2 * np.pi * 10.0 * 5e-4 * np.arange(2000))
    assert np.array_equal(Rig(old, seed=0).run(u)["lvdt_m"], Rig(explicit, seed=0).run(u)["lvdt_m"])


def test_scheme_other_than_1_or_2_is_refused(tmp_path):
    from generator.core.errors import InputError
    text = DEFAULT_RIG.read_text().replace("scheme = { value = 1,", "scheme = { value = 1.5,")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=r"\[integrator\] scheme must be 1"):
        load_rig(path)


def test_scheme2_at_the_cams_full_scale_flow_is_the_converged_solution():
    """The full-scale cam (9.4 mm lift, 1.2 m/s at 600 r/min) as the analog loop's set-point, open
    loop, noise off, pump ripple on: beyond the 5 mm sweeps the FRF tolerance covers, and where the
    stiffness bound adds steps (chambers near supply or tank pressure).  Scheme 2's piston position
    stays within 0.3 um of the 40-sub-step solution (measured 0.073 um max; scheme 1 0.008 um); a
    1 % heavier moving mass moves it by 6.9 um, so this resolves the integrator, not only the plant."""
    from generator.core.cam import CamReference
    u = np.tile(np.asarray(CamReference(None, rpm=600.0, scale=1.0).samples), 6)
    pos = {}
    for n in (3.0, 40.0):
        rig = Rig(load_rig().with_values(lvdt_noise_rms=0.0, **{**SCHEME2, "integrator_substeps": n}), seed=0)
        pos[n] = rig.run(u)["position_m"]
        if n == 3.0:
            assert rig._r.stiff_periods > 0          # the bound did act during the cam
    assert np.ptp(pos[40.0]) > 9e-3                  # the piston did follow the whole lift
    assert np.max(np.abs(pos[3.0] - pos[40.0])) < 0.3e-6

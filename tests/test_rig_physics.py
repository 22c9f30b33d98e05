"""Physics of the rig model: equilibrium, analog loop gain, end stops, orifice law, noise, seeds."""
import math

import numpy as np
import pytest

from sim.rig import Rig
from sim.rigparams import load_rig


@pytest.fixture(scope="module")
def quiet():
    """The default rig with noise and pump ripple off, for deterministic physics checks."""
    return load_rig().with_values(lvdt_noise_rms=0.0, hydraulics_ripple_rel=0.0)


def test_equilibrium_at_null(quiet):
    rig = Rig(quiet)
    dx = np.empty(len(rig.state()))
    rig._lib.hc_rig_derivatives(rig._r, 0.0, rig._ffi.cast("double *", rig._ffi.from_buffer(dx)))
    assert np.max(np.abs(dx)) < 1e-6
    out = rig.run(np.zeros(2000))
    assert np.max(np.abs(out["position_m"])) < 1e-9


def test_chamber_pressures_at_null_are_mid_supply(quiet):
    rig = Rig(quiet)
    rig.run(np.zeros(200))
    o = rig.step(0.0)
    mid = 0.5 * (quiet.values["hydraulics_p_supply"] + quiet.values["hydraulics_p_tank"])
    assert o.p1_pa == pytest.approx(mid, rel=1e-6) and o.p2_pa == pytest.approx(mid, rel=1e-6)


@pytest.mark.parametrize("step_m", [1e-3, -2e-3])
def test_closed_analog_loop_has_unit_dc_gain(quiet, step_m):
    rig = Rig(quiet)
    out = rig.run(np.full(2000, step_m))  # 1 s: many loop time constants
    assert out["position_m"][-1] == pytest.approx(step_m, rel=0.01)
    assert out["lvdt_m"][-1] == pytest.approx(step_m, rel=0.01)


def test_end_stops_hold_the_piston(quiet):
    rig = Rig(quiet)
    out = rig.run(np.full(4000, 0.040))  # command beyond the +-25.4 mm stroke
    half = quiet.values["actuator_half_stroke"]
    assert rig.stop_hits > 0
    assert half < out["position_m"][-1] < half + 0.5e-3
    assert np.all(np.isfinite(out["position_m"]))
    out = rig.run(np.full(4000, -0.040))
    assert -half - 0.5e-3 < out["position_m"][-1] < -half


def _flows(params, xs, p1, p2, ps):
    rig = Rig(params)
    q1, q2 = rig._ffi.new("double *"), rig._ffi.new("double *")
    rig._lib.hc_rig_valve_flows(rig._p, xs, p1, p2, ps, q1, q2)
    return q1[0], q2[0]


def test_metering_flow_follows_the_square_root_law(quiet):
    """Without leakage, the flow into chamber 1 is Cd w x_e sqrt(2 (Ps - P1) / rho) exactly
    (up to the laminar regularisation, 0.3 % at 2 MPa)."""
    p = quiet.with_values(valve_x_leak=0.0)
    v = p.values
    xs, ps = 0.3e-3, 18.6e6
    xe = xs - v["valve_null_gain_deficit"] * v["valve_null_width"] * math.tanh(xs / v["valve_null_width"])
    for dp in (2e6, 8e6, 15e6):
        q1, _ = _flows(p, xs, ps - dp, 9e6, ps)
        expected = v["valve_c_d"] * v["valve_w_area"] * xe * math.sqrt(2 * dp / v["hydraulics_rho"])
        assert q1 == pytest.approx(expected, rel=0.004)
    q_a, _ = _flows(p, xs, ps - 2e6, 9e6, ps)
    q_b, _ = _flows(p, xs, ps - 8e6, 9e6, ps)
    assert q_b / q_a == pytest.approx(2.0, rel=0.005)


def test_rated_flow_matches_the_catalogue_class(quiet):
    """57 L/min (15 gpm class) at 7 MPa valve drop (3.5 MPa per edge) at the 0.4 mm rated stroke, +-10 %."""
    ps = 7e6 + quiet.values["hydraulics_p_tank"]
    # symmetric load-free flow: each chamber sits at half of the valve drop
    q1, q2 = _flows(quiet, 0.4e-3, ps - 3.5e6, quiet.values["hydraulics_p_tank"] + 3.5e6, ps)
    assert q1 * 60e3 == pytest.approx(57.0, rel=0.10)
    assert q2 == pytest.approx(-q1, rel=0.05)


def test_flow_reverses_with_spool(quiet):
    mid = 0.5 * (18.6e6 + quiet.values["hydraulics_p_tank"])
    q_pos, _ = _flows(quiet, 0.2e-3, mid, mid, 18.6e6)
    q_neg, _ = _flows(quiet, -0.2e-3, mid, mid, 18.6e6)
    assert q_pos > 0 > q_neg
    assert q_pos == pytest.approx(-q_neg, rel=1e-9)


def test_same_seed_same_numbers_other_seed_other_numbers():
    u = 1e-3 * np.sin(np.linspace(0, 20, 3000))
    a = Rig(seed=7).run(u)["encoder_m"]
    b = Rig(seed=7).run(u)["encoder_m"]
    c = Rig(seed=8).run(u)["encoder_m"]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_null_jitter_is_a_few_micrometres():
    """Actuator held at null: encoder varies by about 2-4 um rms (paper's 1/10-scale floor)."""
    out = Rig(seed=3).run(np.zeros(12000))
    rms_um = np.std(out["encoder_m"][2000:]) * 1e6
    assert 2.0 <= rms_um <= 4.0


def test_encoder_is_quantised_to_its_count():
    res = load_rig().values["encoder_resolution"]
    out = Rig(seed=1).run(np.full(400, 1e-3))
    counts = out["encoder_m"] / res
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(out["encoder_m"] - out["position_m"])) <= res / 2 + 1e-12


def test_supply_pressure_drop_slows_the_actuator(quiet):
    def rise(scale):
        rig = Rig(quiet)
        rig.supply_scale = scale
        pos = rig.run(np.full(200, 5e-3))["position_m"]
        return int(np.argmax(pos > 4e-3))
    assert rise(0.25) > rise(1.0)

"""The test engineer's verdicts (sim.verdicts): limit cycles, unsettled steps, saturation shares."""
import numpy as np
import pytest

from sim import steady, verdicts

DT = 5e-4
N = 200                                   # samples per cam cycle at 600 r/min


def _cam_error(cycles, rng, noise_m=3e-6):
    """A repeatable error at the cam's harmonics plus white measurement noise."""
    k = np.arange(cycles * N)
    rep = 4e-6 * np.sin(2 * np.pi * 3 * k / N) + 2e-6 * np.cos(2 * np.pi * 17 * k / N)
    return rep + noise_m * rng.standard_normal(k.size)


def test_synthetic_limit_cycle_in_tracking_is_unstable():
    rng = np.random.default_rng(1)
    e = _cam_error(5, rng)
    t = DT * np.arange(e.size)
    e += np.sqrt(2) * 500e-6 * np.sin(2 * np.pi * 144.0 * t)      # 500 um RMS, not a cam harmonic
    why = verdicts.tracking_limit_cycle(e, N, DT)
    assert why == "limit cycle at 144 Hz"
    assert verdicts.unstable_label(why) == "unstable (limit cycle at 144 Hz)"


def test_small_limit_cycle_above_the_floor_is_found_and_noise_is_not():
    rng = np.random.default_rng(2)
    e = _cam_error(5, rng)
    assert verdicts.tracking_limit_cycle(e, N, DT) == ""             # harmonics + noise: settled
    t = DT * np.arange(e.size)
    weak = e + np.sqrt(2) * 0.5 * verdicts.LIMIT_CYCLE_RMS_M * np.sin(2 * np.pi * 87.3 * t)
    assert verdicts.tracking_limit_cycle(weak, N, DT) == ""          # below the amplitude floor
    strong = e + np.sqrt(2) * 3 * verdicts.LIMIT_CYCLE_RMS_M * np.sin(2 * np.pi * 87.3 * t)
    why = verdicts.tracking_limit_cycle(strong, N, DT)
    assert why.startswith("limit cycle at ") and abs(float(why.split()[3]) - 87.3) <= 1.0   # 2 Hz bins


def test_large_error_at_the_cam_harmonics_is_not_a_limit_cycle():
    rng = np.random.default_rng(3)
    k = np.arange(5 * N)
    e = 300e-6 * np.sin(2 * np.pi * 14 * k / N) + 3e-6 * rng.standard_normal(k.size)
    assert verdicts.tracking_limit_cycle(e, N, DT) == ""


def test_decaying_transient_is_not_sustained():
    rng = np.random.default_rng(4)
    e = _cam_error(5, rng)
    t = DT * np.arange(e.size)
    e += 400e-6 * np.exp(-t / 0.05) * np.sin(2 * np.pi * 144.0 * t)
    assert verdicts.tracking_limit_cycle(e, N, DT) == ""


def test_settle_and_record_calls_a_recorded_limit_cycle_a_failure():
    rng = np.random.default_rng(5)
    state = {"k": 0}

    def run(k_cycles):
        m = k_cycles * N
        t = DT * (state["k"] + np.arange(m))
        state["k"] += m
        return 3e-6 * rng.standard_normal(m) + 100e-6 * np.sin(2 * np.pi * 144.0 * t), ""

    res = steady.settle_and_record(run, N, dt=DT)
    assert res.reason == "limit cycle at 144 Hz"
    state["k"] = 0
    assert steady.settle_and_record(run, N).reason == ""             # without dt: no verdict asked


def _step(amp_m, f_hz, zeta, n=600, noise_m=2e-6, seed=0, cycle_m=0.0, cycle_hz=150.0):
    rng = np.random.default_rng(seed)
    t = DT * np.arange(n)
    wn = 2 * np.pi * f_hz
    wd = wn * np.sqrt(1 - zeta ** 2)
    y = amp_m * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    return y + noise_m * rng.standard_normal(n) + cycle_m * np.sin(2 * np.pi * cycle_hz * t)


@pytest.mark.parametrize("amp_mm", [0.1, 1.0, 4.0])
def test_settled_step_is_not_unstable(amp_mm):
    y = _step(amp_mm * 1e-3, 30.0, 0.5)
    assert verdicts.step_verdict(y, amp_mm * 1e-3, DT) == ""


def test_step_with_a_sustained_oscillation_is_a_limit_cycle():
    y = _step(2e-3, 30.0, 0.5, cycle_m=200e-6, cycle_hz=144.0)
    assert verdicts.step_verdict(y, 2e-3, DT) == "limit cycle at 144 Hz"


def test_slow_step_is_not_settled():
    y = _step(2e-3, 1.0, 1.0 - 1e-9)                                  # a creep, not an oscillation
    why = verdicts.step_verdict(y, 2e-3, DT)
    assert why.startswith("not settled within +-100 um (5% of the step) 200 ms after it")


class _Counts:
    periods, load, cavitation, current, spool = 1000, 0, 5, 250, 9


def test_saturation_shares_and_warning():
    sat = verdicts.saturation_shares(_Counts())
    assert sat == {"load_pressure": 0.0, "cavitation": 0.005, "current": 0.25, "spool_stroke": 0.009,
                   "samples": 1000}
    assert verdicts.saturation_warning(sat, "F x1") == (
        "warning: F x1: the rig saturates (coil current at its limit 25.0% of the samples)")
    assert verdicts.saturation_warning({k: 0.0 for k in verdicts.SAT_KEYS}) == ""


def test_error_within_the_factor_of_the_prediction_is_not_failed():
    rng = np.random.default_rng(6)
    e = _cam_error(5, rng)                                      # ~4 um RMS: the nominal rig's size
    assert verdicts.excess_error(e, N, DT, predicted_rms_m=2e-6) == ""
    big = 30e-6 * np.sin(2 * np.pi * 2 * np.arange(5 * N) / N)  # 21 um RMS, prediction 20 um: 1.1x
    assert verdicts.excess_error(big, N, DT, predicted_rms_m=20e-6) == ""


def test_millimetres_of_error_on_the_cam_are_failed_with_the_factor():
    rng = np.random.default_rng(7)
    k = np.arange(5 * N)
    # a bounded error spread over many harmonics and noise, 475 um RMS (row "bulk modulus +20 %")
    e = sum(300e-6 * np.sin(2 * np.pi * h * k / N + h) for h in (3, 7, 11, 19, 23)) + 50e-6 * rng.standard_normal(k.size)
    rms = np.sqrt(np.mean(e ** 2))
    why = verdicts.excess_error(e, N, DT, predicted_rms_m=3e-6)
    factor = rms / verdicts.ERROR_FLOOR_M                      # prediction below the floor: the floor
    assert why.startswith(f"failed: error {rms * 1e6:.0f} um RMS, {factor:.0f}x the 10 um noise floor")
    assert "locked" not in why                                 # no single harmonic dominates
    assert verdicts.is_failed(why) and verdicts.unstable_label(why) == why
    assert not verdicts.is_failed("limit cycle at 188 Hz")


def test_an_oscillation_locked_to_the_cam_period_is_named():
    rng = np.random.default_rng(8)
    k = np.arange(5 * N)
    e = _cam_error(5, rng) + np.sqrt(2) * 1.0e-3 * np.sin(2 * np.pi * 19 * k / N)   # 1 mm RMS at 190 Hz
    assert verdicts.tracking_limit_cycle(e, N, DT) == ""      # the mean cycle removes it
    why = verdicts.excess_error(e, N, DT, predicted_rms_m=15e-6)
    assert why.startswith("failed: error 1000 um RMS, 67x the 15 um the nominal model predicts")
    assert why.endswith("oscillation locked to the cam's period at 190 Hz (harmonic 19)")


def test_the_factor_is_the_stated_one():
    k = np.arange(5 * N)
    unit = np.sqrt(2) * np.sin(2 * np.pi * 5 * k / N)          # RMS 1 m
    base = 20e-6
    edge = verdicts.ERROR_FACTOR * base
    assert verdicts.excess_error(0.99 * edge * unit, N, DT, base) == ""
    assert verdicts.excess_error(1.01 * edge * unit, N, DT, base).startswith("failed")


def test_settle_and_record_fails_a_bounded_run_far_beyond_the_prediction():
    k = np.arange(N)
    cycle = 2e-3 * np.sin(2 * np.pi * 20 * k / N)               # the same 1.4 mm RMS every cycle

    def run(k_cycles):
        return np.tile(cycle, k_cycles), ""

    st = steady.settle_and_record(run, N, dt=DT, predicted=(4e-6, np.zeros(N)))
    assert st.steady and verdicts.is_failed(st.reason) and "harmonic 20" in st.reason
    st = steady.settle_and_record(run, N, dt=DT)               # without a prediction: not judged
    assert st.reason == ""
    size = steady.error_size(st.error_m, N)
    assert size["size_cycles"] == 5 and size["size_rms_um"] == pytest.approx(2e3 / np.sqrt(2), rel=1e-9)

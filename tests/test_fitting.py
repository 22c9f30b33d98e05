import numpy as np
import pytest

from generator.design import fitting
from generator.design.fitting import LVDT_DEN, fit_nominal, fit_wr, freq_response, lvdt_response, sections_to_den

FREQS_HZ = np.logspace(0, np.log10(500), 64)
W = 2 * np.pi * FREQS_HZ


def _known_system():
    wn = 2 * np.pi * np.array([70.0, 130.0, 300.0, 900.0])
    zeta = np.array([0.7, 0.6, 0.12, 0.5])
    return wn, zeta, sections_to_den(wn, zeta)


def test_fit_recovers_known_eighth_order_system():
    wn, zeta, den = _known_system()
    h = freq_response([1.0], den, W)
    fit = fit_nominal(FREQS_HZ, h, np.zeros(W.size), seed=1)
    assert fit.rel_error.max() < 1e-3
    assert np.allclose(np.sort(fit.wn_rad_s), np.sort(wn), rtol=1e-3)
    assert np.all(np.roots(fit.den).real < 0)                  # stable
    assert np.polyval(fit.num, 0) / np.polyval(fit.den, 0) == pytest.approx(1.0)  # DC gain 1
    assert len(fit.den) == 9                                    # 8th order


def test_a_point_with_no_finite_nominal_does_not_set_the_weights():
    # one top frequency where the nominal is only a guess (M >= 1) and absurdly large: the
    # magnitude floor must come from where the data agree, or every other point loses its weight
    # (with the floor taken from max |P_o| the fit was off by 1e4 everywhere)
    _, _, den = _known_system()
    h = freq_response([1.0], den, W)
    m = np.zeros(W.size)
    h[-2], m[-2] = 1e6, 1.0
    fit = fit_nominal(FREQS_HZ, h, m, seed=1)
    assert fit.rel_error[FREQS_HZ < 200].max() < 0.05


def test_fit_recovers_the_null_dipole():
    # 8 poles, one of them real at 12 Hz just below a zero at 15 Hz (the spool null's lag-lead)
    wn = 2 * np.pi * np.array([12.0, 55.0, 180.0, 600.0])
    zeta = np.array([1.0 + 1e-3, 0.6, 0.08, 0.5])   # ~critically damped: poles at ~12 Hz
    den = sections_to_den(wn, zeta)
    num = [1 / (2 * np.pi * 15.0), 1.0]
    fit = fit_nominal(FREQS_HZ, freq_response(num, den, W), np.zeros(W.size), seed=0)
    assert fit.rel_error.max() < 5e-3
    assert fit.null_zero_rad_s == pytest.approx(2 * np.pi * 15.0, rel=0.02)
    assert fit.num[-1] == 1.0 and len(fit.den) == 9                      # DC gain 1, 8th order
    all_pole = fit_nominal(FREQS_HZ, freq_response(num, den, W), np.zeros(W.size), seed=0,
                           null_zero=False)
    assert not np.isfinite(all_pole.null_zero_rad_s) and all_pole.rel_error.max() > 10 * fit.rel_error.max()


def test_laser_model_undoes_lvdt():
    _, _, den = _known_system()
    fit = fit_nominal(FREQS_HZ, freq_response([1.0], den, W), seed=1)
    laser = freq_response(fit.laser_num, fit.laser_den, W)
    lvdt = freq_response(fit.num, fit.den, W)
    assert np.allclose(laser * lvdt_response(W), lvdt, rtol=1e-9)
    assert np.allclose(np.sort_complex(np.roots(fit.laser_num)), np.sort_complex(np.roots(LVDT_DEN)))
    assert not np.isfinite(fit.null_zero_rad_s)          # all-pole data: no null zero invented


def test_fit_is_stable_on_noisy_data():
    rng = np.random.default_rng(3)
    _, _, den = _known_system()
    h = freq_response([1.0], den, W) * (1 + 0.05 * (rng.normal(size=W.size) + 1j * rng.normal(size=W.size)))
    fit = fit_nominal(FREQS_HZ, h, np.full(W.size, 0.05), seed=0)
    assert np.all(np.roots(fit.den).real < 0)
    assert np.all(fit.zeta >= fitting.ZETA_MIN * (1 - 1e-9))
    assert np.median(fit.rel_error) < 0.1


def test_wr_bounds_m_everywhere_and_is_tight():
    # a bumpy uncertainty rising from 2 % to 80 %
    m = 0.02 + 0.8 * (FREQS_HZ / 500) ** 1.5 + 0.1 * np.exp(-((np.log(FREQS_HZ / 80)) / 0.15) ** 2)
    wr = fit_wr(FREQS_HZ, m)
    mag = np.abs(freq_response(wr.num, wr.den, W))
    assert np.all(mag >= m * (1 - 1e-12))
    assert np.median(20 * np.log10(mag / m)) < 3.0             # tight: median gap under 3 dB
    assert np.all(np.roots(wr.den).real < 0) and np.all(np.roots(wr.num).real < 0)
    assert len(wr.num) == 3 and len(wr.den) == 3 and wr.den[0] == 1.0


def test_plant_weighted_wr_is_tight_where_the_loop_has_gain():
    # M like a range of the default rig: fit error rising to 7 % by 15 Hz, 10-15 % to 200 Hz, then
    # the noise-dominated top band rising to 250 % at 500 Hz; a 60 Hz plant with a 170 Hz mode
    m = (0.02 + 0.055 * (FREQS_HZ / 15) ** 2 / (1 + (FREQS_HZ / 15) ** 2) + 0.03 * FREQS_HZ / 200
         + 2.4 * (FREQS_HZ / 500) ** 6)
    den = sections_to_den(2 * np.pi * np.array([50.0, 170.0, 300.0, 900.0]), [0.6, 0.07, 0.5, 0.5])
    plant = freq_response([1.0], den, W)
    band = (FREQS_HZ > 100) & (FREQS_HZ < 250)
    weighted, log_gap = fit_wr(FREQS_HZ, m, plant=plant), fit_wr(FREQS_HZ, m)
    for wr in (weighted, log_gap):
        assert np.all(np.abs(freq_response(wr.num, wr.den, W)) >= m * (1 - 1e-12))
    # the weighted fit spends its slack at 1-10 Hz, where it costs the design nothing (on this
    # case 14 -> 7 dB at 100-250 Hz, 0.5 -> 8 dB below 10 Hz)
    low = FREQS_HZ < 10
    assert np.median(weighted.slack_db[band]) < np.median(log_gap.slack_db[band]) - 5.0
    assert np.median(weighted.slack_db[low]) > np.median(log_gap.slack_db[low]) + 5.0
    with pytest.raises(ValueError):
        fit_wr(FREQS_HZ, m, plant=plant[:-1])


def test_wr_bounds_a_spike():
    m = np.full(FREQS_HZ.size, 0.05)
    m[40] = 0.6
    wr = fit_wr(FREQS_HZ, m)
    assert np.all(np.abs(freq_response(wr.num, wr.den, W)) >= m * (1 - 1e-12))


def test_bad_input_fails_loudly():
    with pytest.raises(ValueError):
        fit_nominal(FREQS_HZ[:5], np.ones(5))
    with pytest.raises(ValueError):
        fit_wr(FREQS_HZ, np.full(FREQS_HZ.size, np.nan))


def test_jacobian_points_are_the_residual_points_bit_for_bit():
    """The nominal fit's finite-difference Jacobian evaluates its perturbed points in one call
    (fitting._model_response_rows); each row must be the single-point model (a batch of that row
    alone) exactly, or the fit (and every design) would move with the batching.  400 rows x 72 points is above numpy's
    temporary-elision size, where an in-place loop rounded otherwise before the rows were written
    with named operands (the fit's batches are 9-10 rows)."""
    from generator.design.fitting import N_SECTIONS, _model_response, _model_response_rows
    rng = np.random.default_rng(5)
    s = 1j * np.r_[W, W[-1] * np.linspace(1.1, 2.5, 8)]
    for n_par in (2 * N_SECTIONS, 2 * N_SECTIONS + 1):
        xs = np.c_[rng.uniform(np.log(W[0] / 10), np.log(W[-1] * 20), (400, n_par))]
        xs[:, 1:2 * N_SECTIONS:2] = rng.uniform(np.log(0.05), np.log(50.0), (400, N_SECTIONS))
        rows = _model_response_rows(xs, s)
        assert all(np.array_equal(rows[i], _model_response(xs[i], s)) for i in range(len(xs)))

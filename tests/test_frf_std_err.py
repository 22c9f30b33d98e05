"""The analyzer's standard errors: measured from segment averages, carried by CSV and UFF files
(optional: files without them still load), and used by the design to ignore what the
measurement cannot resolve (generator.design.measured_error)."""
import numpy as np
import pytest

from generator.design import fitting
from generator.design.measured_error import K_RESOLVED, nominal_rel_std_err, resolved_uncertainty
from sim.analyzer import SweepSettings, measure_amplitude
from generator.core.errors import InputError
from generator.core.frf import CSV_HEADER, CSV_HEADER_SE, FrfSet, read_csv, write_csv
from sim.rigparams import load_rig
from generator.core.uff import read_frf, write_uff


def _sample(with_se=True):
    f = np.geomspace(1, 500, 8)
    amps = np.array([0.5, 1.0])
    h = np.array([1 / (1 + 1j * f / (50 * a)) for a in amps])
    se = np.abs(h) * np.array([np.linspace(0.01, 1.5, f.size), np.linspace(0.005, 0.1, f.size)])
    return FrfSet(amps, f, h, std_err=se if with_se else None)


def test_csv_and_uff_carry_the_standard_error(tmp_path):
    frf = _sample()
    write_csv(frf, tmp_path / "a.csv")
    assert (tmp_path / "a.csv").read_text().splitlines()[0] == ",".join(CSV_HEADER_SE)
    back = read_csv(tmp_path / "a.csv")
    assert np.allclose(back.std_err, frf.std_err, rtol=1e-5)
    write_uff(frf, tmp_path / "a.uff")
    uff = read_frf(tmp_path / "a.uff")
    assert np.allclose(uff.response, frf.response, rtol=1e-6)
    assert np.allclose(uff.std_err, frf.std_err, rtol=1e-6)


def test_files_without_standard_error_still_load(tmp_path):
    frf = _sample(with_se=False)
    write_csv(frf, tmp_path / "b.csv")
    assert (tmp_path / "b.csv").read_text().splitlines()[0] == ",".join(CSV_HEADER)
    assert read_csv(tmp_path / "b.csv").std_err is None
    write_uff(frf, tmp_path / "b.uff")
    assert read_frf(tmp_path / "b.uff").std_err is None
    assert nominal_rel_std_err(frf) is None


def test_negative_standard_error_is_refused(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text(",".join(CSV_HEADER_SE) + "\n0.5,1,1,0,0.01\n0.5,2,1,0,-0.01\n1,1,1,0,0\n1,2,1,0,0\n")
    with pytest.raises(InputError, match=r"row 3: std_err must be >= 0"):
        read_csv(p)


def test_analyzer_standard_error_grows_where_the_response_is_small():
    settings = SweepSettings(n_freq=6, f_min_hz=5.0, f_max_hz=480.0)
    f, h, se = measure_amplitude(load_rig(), 0.5, settings, seed=0, with_std_err=True)
    rel = se / np.abs(h)
    assert np.all(np.isfinite(rel)) and np.all(rel > 0)
    assert rel[0] < 0.01 < 0.3 < rel[-1]               # resolved at 5 Hz, noise-dominated at 480 Hz
    f2, h2 = measure_amplitude(load_rig(), 0.5, settings, seed=0)
    assert np.array_equal(h, h2)                        # the estimate itself is unchanged


def test_unresolved_deviations_do_not_set_the_bound():
    frf = _sample()
    p_fit = frf.response[1] * (1 + 0.02)                # a model 2 % off the 1 mm response
    m, resolved, edge = resolved_uncertainty(frf, p_fit)
    dev = np.abs(frf.response / p_fit - 1)
    noise = frf.std_err / np.abs(p_fit)
    for k in range(m.size):
        counted = [dev[i, k] for i in range(2) if dev[i, k] > K_RESOLVED * noise[i, k]]
        assert m[k] == pytest.approx(max(counted) if counted else 0.0)
        assert resolved[k] == bool(counted)
    assert not resolved.all() and resolved[0]
    # without standard errors every point counts (the former design)
    bare = _sample(with_se=False)
    m0, r0, e0 = resolved_uncertainty(bare, p_fit)
    assert r0.all() and np.allclose(m0, dev.max(axis=0)) and e0 == pytest.approx(m0[-1])


def test_nominal_fit_weight_falls_with_the_standard_error():
    p = np.ones(5, complex)
    m = np.full(5, 0.1)
    w0 = fitting._weights(p, m)
    w1 = fitting._weights(p, m, rel_se=np.array([0.0, 0.05, 0.1, 1.0, 2.0]))
    assert w1[0] == pytest.approx(w0[0]) and np.all(np.diff(w1) < 0)


def test_output_noise_separates_the_additive_part_from_what_follows_the_drive():
    """(se A)^2 = n^2 + c^2 A^2 over the sweeps: n^2 T / 2 is the non-repeating PSD the design ranks
    k_r with (generator.design.measured_error.output_noise)."""
    from generator.design.measured_error import ANALYZER_WINDOW_S, output_noise
    f = np.geomspace(1, 500, 16)
    amps = np.array([0.5, 1.0, 2.0, 3.0, 4.0, 5.0])
    n = 3e-7 * (1 + f / 100)                     # m, additive: the same in every sweep
    c = 2e-3 * np.ones(f.size)                   # follows the drive
    a_m = amps[:, None] * 1e-3
    se = np.sqrt(n ** 2 + (c * a_m) ** 2) / a_m
    frf = FrfSet(amps, f, np.ones((amps.size, f.size), complex), std_err=se)
    rec = output_noise(frf)
    t_w = np.maximum(ANALYZER_WINDOW_S, 2 / f)
    assert np.allclose(rec.psd_m2_hz, n ** 2 * t_w / 2, rtol=1e-6)
    one = output_noise(frf.select([2.0]))        # one sweep cannot tell them apart: all of it counts
    assert np.allclose(one.psd_m2_hz, (se[2] * 2e-3) ** 2 * t_w / 2, rtol=1e-12)
    assert output_noise(FrfSet(amps, f, frf.response)) is None

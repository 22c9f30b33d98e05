import time

import control
import numpy as np
import pytest

from generator.design.hinf import Ss, SynthesisError, T_S, check_well_posed, is_stable_z, mixsyn_bounded, nu_of_omega, perf_weight, tf_to_ss, w_to_z, z_to_w, zoh

ONE = Ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0]]))


def _sp_example():
    G = tf_to_ss([200.0], np.polymul([10, 1], np.polymul([0.05, 1], [0.05, 1])))
    M, wb, A = 1.5, 10.0, 1e-4
    return G, tf_to_ss([1 / M, wb], [1, wb * A])


def test_skogestad_postlethwaite_example_2_11():
    G, Wp = _sp_example()
    syn = mixsyn_bounded(G, Wp, None, ONE, timeout_s=20)
    assert syn.gamma == pytest.approx(1.37, abs=0.01)
    L = G.to_control() * syn.K.to_control()
    cl = control.feedback(L, 1)
    assert np.all(np.real(control.poles(cl)) < 0)
    gm, pm, _, wc = control.margin(L)[:4]
    assert pm == pytest.approx(71.2, abs=1.5)


def test_ill_posed_problem_times_out_instead_of_hanging():
    # strictly proper plant, no control weight: SB10AD hangs (python-control #973)
    G = tf_to_ss([1.0], [1.0, 1.0, 1e-4])
    W1 = tf_to_ss([1.0], [1.0, 1.0])
    W3 = tf_to_ss([1.0, 1.0], [0.01, 1.0])
    t0 = time.perf_counter()
    with pytest.raises(SynthesisError):
        mixsyn_bounded(G, W1, W3, regularise=False, timeout_s=2.0)
    assert time.perf_counter() - t0 < 6.0


def test_regularisation_is_explicit_for_rank_deficient_d12():
    G = tf_to_ss([1.0], [1.0, 1.0])                    # strictly proper: D12 = 0 without W2
    W1 = tf_to_ss([1.0], [1.0, 0.01])
    P = control.augw(G.to_control(), W1.to_control(), None, None)
    assert any("D12" in p for p in check_well_posed(P))
    syn = mixsyn_bounded(G, W1, None, timeout_s=20)
    assert syn.regularisation["control_weight_w2"] > 0


def test_w_plane_maps_are_exact():
    Gs = tf_to_ss([1.0, 2.0], [1.0, 3.0, 5.0, 7.0])
    Gz = zoh(Gs)
    Gw = z_to_w(Gz)
    om = np.array([1.0, 30.0, 300.0, 3000.0, 6000.0])
    z = np.exp(1j * om * T_S)
    assert np.allclose(Gw.freqresp(1j * nu_of_omega(om)), Gz.freqresp(z), rtol=1e-10)
    assert np.allclose(w_to_z(Gw).freqresp(z), Gz.freqresp(z), rtol=1e-10)
    # biproper in w with the RHP zero at 2/T from the strictly proper ZOH plant
    assert Gw.freqresp(np.array([2 / T_S]))[0] == pytest.approx(0, abs=1e-9)


def test_stability_check_detects_unstable_loop():
    Gz = zoh(tf_to_ss([1.0], [1e-3, 1.0]))
    small = Ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[0.5]]), T_S)
    big = Ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[100.0]]), T_S)
    assert is_stable_z(Gz, small)[0]
    assert not is_stable_z(Gz, big)[0]


def test_performance_weight_eq15():
    Wp = perf_weight(0.1)
    assert Wp.freqresp(np.array([0.0]))[0].real == pytest.approx(3200.0)
    assert abs(Wp.freqresp(np.array([0.1j]))[0]) == pytest.approx(3200 / np.sqrt(2))


def test_freqresp_is_the_per_point_solve_to_the_bit():
    """Ss.freqresp solves every point's (x I - A) v = B in one batched call: the numbers must be
    those of one LAPACK solve per point (what it did before), bit for bit, or every design moves."""
    rng = np.random.default_rng(7)
    for n in (1, 2, 5, 8, 13, 21):
        A, B, C, D = rng.normal(size=(n, n)), rng.normal(size=(n, 1)), rng.normal(size=(1, n)), rng.normal(size=(1, 1))
        x = np.r_[1j * np.geomspace(1.0, 1e4, 60), np.exp(1j * np.linspace(0.0, np.pi, 60))]
        sys_ = Ss(A, B, C, D, None)
        per_point = np.array([(C @ np.linalg.solve(xk * np.eye(n) - A, B))[0, 0] + D[0, 0] for xk in x])
        got = sys_.freqresp(x)
        assert got.shape == x.shape
        assert np.array_equal(got.view(np.uint64), per_point.view(np.uint64)), n
    assert np.all(Ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[2.5]]), None).freqresp([1j, 2j]) == 2.5)

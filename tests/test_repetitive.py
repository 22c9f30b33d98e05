"""Repetitive controller: eq. (17) FIR, M_cl formula, Q choice (18), convergence, eq. (21) zeros."""
import numpy as np
import pytest
from scipy.signal import lfilter

from generator.design import repetitive as rp
from generator.reference.blocks import RepetitiveController

# A simple stable closed loop: T_o = z^-1 (0.3 + 0.2 z^-1) / (1 - 0.5 z^-1), unit DC gain.
B_CL, A_CL, D = [0.3, 0.2], [1.0, -0.5], 1


def test_fir_matches_eq17_by_hand():
    # M = z^1 (1 - 0.5 z^-1)(1 + 0.5 z) / 1.5^2 = (0.5 z^2 + 0.75 z - 0.5) / 2.25
    des = rp.design([1.0, 0.5], [1.0, -0.5], d=1, n=20)
    assert des.b_norm == pytest.approx(2.25)
    assert des.m_lead == 2
    assert np.allclose(des.m_taps, np.array([0.5, 0.75, -0.5]) / 2.25)
    w = np.linspace(0, np.pi, 7)
    z = np.exp(1j * w)
    assert np.allclose(des.m(w), (0.5 * z ** 2 + 0.75 * z - 0.5) / 2.25)
    # M T_o is real, = |B_cl|^2 / b in [0, 1]
    mt = des.m(w) * des.t_o(w)
    assert np.allclose(mt.imag, 0, atol=1e-12)
    assert np.allclose(mt.real, np.abs(1 + 0.5 / z) ** 2 / 2.25)


def test_design_validation():
    with pytest.raises(ValueError, match="exceed the advance"):
        rp.design(B_CL, A_CL, D, n=2)
    with pytest.raises(ValueError, match="stable"):
        rp.design(B_CL, [1.0, -1.2], D, n=50)
    with pytest.raises(ValueError, match="symmetric"):
        rp.design(B_CL, A_CL, D, n=50, q_taps=[0.2, 0.8])
    with pytest.raises(ValueError, match="k_r"):
        rp.design(B_CL, A_CL, D, n=50, k_r=2.0)


def test_closed_loop_bound_is_the_worst_case():
    rng = np.random.default_rng(0)
    w = np.linspace(0.01, np.pi, 25)
    des = rp.design(B_CL, A_CL, D, n=50)
    t = des.t_o(w)
    s = 1 - t
    wr = 0.4 * (w / np.pi) * np.exp(1j * rng.uniform(0, 2 * np.pi, w.size))    # any phase: only |W| matters
    bound = rp.closed_loop_bound(np.abs(wr), s, t)
    delta = np.exp(1j * np.linspace(0, 2 * np.pi, 721))[:, None]             # |Delta| = 1 is worst
    tt = t * (1 + delta * wr) / (1 + delta * wr * t)
    worst = np.abs(tt / t - 1).max(axis=0)
    assert np.allclose(worst, bound, rtol=1e-4)
    assert np.isinf(rp.closed_loop_bound([2.0], [0.5], [0.9])[0])              # |W T_o| >= 1


def test_choose_q_mildest():
    w = np.linspace(0, np.pi, 513)
    assert rp.choose_q(w, np.full(w.size, 0.9)).name == "Q=1"
    mcl = 0.2 + 1.0 * (w / np.pi) ** 2                   # exceeds 1 near Nyquist
    pick = rp.choose_q(w, mcl)
    names = [n for n, _ in rp.Q_CANDIDATES]
    assert pick.name == "sharp-450Hz"                        # widest learning band that passes
    assert np.all(np.abs(rp.q_response(pick.taps, w)) < 1 / mcl)
    assert np.any(1.0 >= 1 / mcl)                           # Q = 1 really fails
    harder = 0.2 + 3.0 * (w / np.pi) ** 2
    pick = rp.choose_q(w, harder)
    # every milder candidate violates (18) somewhere; the pick does not
    for name, taps in rp.Q_CANDIDATES[:names.index(pick.name)]:
        assert np.any(np.abs(rp.q_response(taps, w)) >= 1 / harder), name
    assert np.all(np.abs(rp.q_response(pick.taps, w)) < 1 / harder)
    des = rp.design(B_CL, A_CL, D, n=50, q_taps=pick.taps)
    assert rp.robust_rc_level(w, des, 0.2 + 3.0 * (w / np.pi) ** 2) < 1     # (18) implies small gain
    assert rp.robust_rc_level(w, rp.design(B_CL, A_CL, D, n=50), 0.2 + 3.0 * (w / np.pi) ** 2) > 1
    with pytest.raises(ValueError, match="no Q candidate"):
        rp.choose_q(w, np.full(w.size, 1.1))              # every Q has Q(0) = 1
    with pytest.raises(ValueError, match="Nyquist"):
        rp.choose_q(w[:100], mcl[:100])


def test_measured_level_is_the_exact_per_plant_small_gain():
    w = np.linspace(0.01, np.pi, 101)
    des = rp.design(B_CL, A_CL, D, n=50, q_taps=(0.25, 0.5, 0.25))
    t = des.t_o(w)
    # no deviation: |Q (1 - M T_o)|
    assert rp.robust_rc_level_measured(w, des, np.zeros((1, w.size))) == pytest.approx(
        np.max(np.abs(des.q(w) * (1 - des.m(w) * t))))
    # one plant by hand at one frequency: T_i from P_i = P_o (1 + delta)
    dl = np.full((1, 1), 0.3 - 0.4j)
    t1 = t[50:51] * (1.3 - 0.4j) / (1 + (0.3 - 0.4j) * t[50:51])
    assert rp.robust_rc_level_measured(w[50:51], des, dl) == pytest.approx(
        abs(des.q(w[50:51])[0] * (1 - des.m(w[50:51])[0] * t1[0])))


def test_measured_level_never_exceeds_the_disc_bound():
    rng = np.random.default_rng(3)
    w = np.linspace(0.01, np.pi, 201)
    des = rp.design(B_CL, A_CL, D, n=50)
    t = des.t_o(w)
    m = 0.3 + 0.5 * (w / np.pi)                              # |delta_i| <= m: inside the disc
    dl = m * rng.uniform(0, 1, (6, w.size)) * np.exp(1j * rng.uniform(0, 2 * np.pi, (6, w.size)))
    disc = rp.robust_rc_level(w, des, rp.closed_loop_bound(m, 1 - t, t))
    assert rp.robust_rc_level_measured(w, des, dl) <= disc + 1e-12
    # a plant whose closed loop is -T_o (delta = -2 / (1 + T_o)) makes the memory loop grow:
    # |Q (1 + M T_o)| > 1 wherever M T_o > 0
    bad = (-2 / (1 + t))[None, :]
    mt = (des.m(w) * t).real
    assert rp.robust_rc_level_measured(w, des, bad) == pytest.approx(np.max(1 + mt))
    assert np.max(1 + mt) > 1.5


def simulate(des, dist, n_samples):
    """e = S_o d - T_o u_rc with u_rc added to the error at the feedback input."""
    ctrl = RepetitiveController(des)
    b = np.r_[np.zeros(des.d), des.b_cl]
    a = des.a_cl
    sd = lfilter(_s_num(b, a), a, dist[:n_samples])      # S_o = (A - z^-d B) / A
    u = np.zeros(n_samples)
    y = np.zeros(n_samples)                                  # T_o u_rc
    e = np.zeros(n_samples)
    for k in range(n_samples):
        acc = sum(b[i] * u[k - i] for i in range(1, b.size) if k - i >= 0)   # b[0] = 0 since d >= 1
        acc -= sum(a[j] * y[k - j] for j in range(1, a.size) if k - j >= 0)
        y[k] = acc
        e[k] = sd[k] - y[k]
        u[k] = ctrl.step(e[k])
    return e


def _s_num(b, a):
    m = max(a.size, b.size)
    return np.r_[a, np.zeros(m - a.size)] - np.r_[b, np.zeros(m - b.size)]


def periodic_disturbance(n, cycles, seed=3):
    rng = np.random.default_rng(seed)
    k = np.arange(n * cycles)
    return sum(rng.normal() * np.sin(2 * np.pi * h * k / n + rng.uniform(0, 6.3)) for h in (1, 2, 3, 5, 8))


def test_loop_converges_on_periodic_disturbance():
    n, cycles = 50, 40
    des = rp.design(B_CL, A_CL, D, n=n)
    e = simulate(des, periodic_disturbance(n, cycles), n * cycles).reshape(cycles, n)
    rms = np.sqrt((e ** 2).mean(axis=1))
    assert rms[-1] < 2e-5 * rms[0]
    assert np.all(np.diff(rms) < 0)                         # decays cycle after cycle
    # the disturbance harmonics themselves are gone; what is left is the switch-on transient near
    # Nyquist, where M T_o = |B_cl|^2 / b is small and learning is slow (|1 - M T_o| = 0.96 a cycle)
    spec = np.abs(np.fft.rfft(e[-1])) / n
    assert spec[[1, 2, 3, 5, 8]].max() < 1e-7 * rms[0]
    # with a low-pass Q the harmonics are only attenuated: residual small but not zero
    desq = rp.design(B_CL, A_CL, D, n=n, q_taps=(0.25, 0.5, 0.25))
    eq = simulate(desq, periodic_disturbance(n, cycles), n * cycles).reshape(cycles, n)
    rq = np.sqrt((eq ** 2).mean(axis=1))
    assert 1e-6 * rq[0] < rq[-1] < 0.5 * rq[0]


def test_s_nom_zero_at_harmonics_and_matches_simulation():
    n = 50
    des = rp.design(B_CL, A_CL, D, n=n)
    harm = 2 * np.pi * np.arange(0, n // 2 + 1) / n
    assert np.abs(rp.s_nom(harm, des)).max() < 1e-9
    between = harm[:-1] + np.pi / n
    assert np.abs(rp.s_nom(between, des)).min() > 0.05
    # steady-state gain of the simulated loop at a between-harmonics frequency equals |S_nom|
    w0 = 2 * np.pi * 3.5 / n
    k = np.arange(n * 60)
    e = simulate(des, np.cos(w0 * k), k.size)
    tail = e[-4 * n:]
    amp = np.sqrt(2 * np.mean(tail ** 2))
    assert amp == pytest.approx(abs(rp.s_nom(np.array([w0]), des)[0]), rel=2e-2)


def test_controller_state_and_buffer():
    des = rp.design(B_CL, A_CL, D, n=10, q_taps=(0.1, 0.8, 0.1))
    c = RepetitiveController(des)
    assert c.size >= des.n
    out = c.run(np.r_[1.0, np.zeros(39)])                  # impulse response of K_rep
    # K_rep impulse: nothing before N - lead, then M Q taps around N, repeating every N
    assert np.allclose(out[: des.n - des.lead], 0)
    g = np.convolve(des.m_taps, des.q_taps)
    assert np.allclose(out[des.n - des.lead: des.n - des.lead + g.size], g)
    c.reset()
    assert np.allclose(c.run(np.zeros(20)), 0)


# --- the learning-gain rule (generator.design.plugins: k_r of least predicted error) -------------

def test_worst_phase_gain_is_the_closed_form():
    """The memory's gain on non-repeating error at its worst phase: (1 + Q) / (1 + Q (1 - k_r)) for
    real Q and M T_o = k_r, 2 / (2 - k_r) at Q = 1; its mean power over phase is
    1 + |b - Q|^2 / (1 - |b|^2), b = Q (1 - k_r), also 2 / (2 - k_r) at Q = 1."""
    from generator.design import plugins
    q = np.array([1.0, 0.9, 0.5, 0.0])
    for k in (0.5, 0.35, 0.25):
        g = plugins.worst_phase_gain(q, np.full(q.size, k))
        assert np.allclose(g, (1 + q) / (1 + q * (1 - k)), rtol=1e-12)
        assert g[0] == pytest.approx(2 / (2 - k), rel=1e-12)
        e = np.exp(1j * plugins._PHASES)
        b = 1 - k
        assert np.mean(np.abs(1 - e) ** 2 / np.abs(1 - b * e) ** 2) == pytest.approx(2 / (2 - k), rel=1e-9)
    # complex M T_o (a phase error of the loop): the worst phase is no longer pi, the grid finds it
    mt = np.array([0.5 * np.exp(0.6j)])
    phi = np.linspace(0, 2 * np.pi, 20001)
    brute = np.max(np.abs(1 - np.exp(1j * phi)) / np.abs(1 - (1 - mt[0]) * np.exp(1j * phi)))
    assert plugins.worst_phase_gain(np.array([1.0]), mt)[0] == pytest.approx(brute, rel=1e-3)


def _loop_with_narrow_q(k_r):
    # T_o of the module's loop; Q sharp-100Hz cuts inside the cam's harmonics (10 Hz apart at 600 r/min)
    taps = dict(rp.Q_CANDIDATES)["sharp-100Hz"]
    return rp.design(B_CL, A_CL, D, n=200, q_taps=taps, k_r=k_r)


def test_predicted_error_trades_the_cams_residual_against_the_noise():
    """With Q below the cam's upper harmonics, a smaller k_r leaves more of the cam unlearned (the
    repeatable part grows) and amplifies less non-repeating error; the rule picks by the sum."""
    from generator.design import plugins, zpetc
    ff = zpetc.design([0.2, 0.3], [1.0, -0.5], 1)      # P_o with a zero at -1.5: ZPETC leaves a gain error
    f = np.geomspace(1, 500, 64)
    quiet = plugins.NoiseRecord(f, np.full(f.size, 1e-20))
    loud = plugins.NoiseRecord(f, np.full(f.size, 1e-10))
    amp = 4.7e-3
    rows = {k: (plugins.predicted_error_rms(_loop_with_narrow_q(k), ff, quiet, amp),
                plugins.predicted_error_rms(_loop_with_narrow_q(k), ff, loud, amp))
            for k in plugins.K_R_CANDIDATES}
    reps = [rows[k][0][1] for k in plugins.K_R_CANDIDATES]            # largest k_r first
    nrs = [rows[k][1][2] for k in plugins.K_R_CANDIDATES]
    assert reps[0] < reps[1] < reps[2]
    assert nrs[0] > nrs[1] > nrs[2]
    for a, b in rows.values():
        assert a[1] == b[1]                                           # the cam's part ignores the noise
        assert b[0] == pytest.approx(np.hypot(b[1], b[2]), rel=1e-12)
    best_quiet = min(plugins.K_R_CANDIDATES, key=lambda k: rows[k][0][0])
    best_loud = min(plugins.K_R_CANDIDATES, key=lambda k: rows[k][1][0])
    assert (best_quiet, best_loud) == (max(plugins.K_R_CANDIDATES), min(plugins.K_R_CANDIDATES))


def test_choose_robust_q_ranks_the_robustly_stable_gains():
    from generator.design import plugins
    omega = np.linspace(0, np.pi, 512)
    m_cl = np.zeros(omega.size)                    # no uncertainty: every candidate is robustly stable
    des, name, level, ranking = plugins.choose_robust_q(B_CL, A_CL, D, 200, 1.0, omega, m_cl, 5e-4)
    assert des.k_r == max(plugins.K_R_CANDIDATES) and ranking == ()    # the former rule: the largest
    pref = {0.5: 3.0, 0.35: 1.0, 0.25: 2.0}
    des, name, level, ranking = plugins.choose_robust_q(B_CL, A_CL, D, 200, 1.0, omega, m_cl, 5e-4,
                                                        rank=lambda d: (pref[d.k_r], 0.0, pref[d.k_r]))
    assert des.k_r == 0.35 and name.endswith("k_r 0.35")
    assert [r[0] for r in ranking] == list(plugins.K_R_CANDIDATES) and all(r[1] < 1 for r in ranking)
    des, *_ = plugins.choose_robust_q(B_CL, A_CL, D, 200, 1.0, omega, m_cl, 5e-4, rank=lambda d: (1.0, 0, 1.0))
    assert des.k_r == 0.5                          # a tie keeps the larger gain (faster learning)


def _dipole_loop(r):
    """T_o = z^-1 g (1 - r z^-1)(1 + 0.7 z^-1) / ((1 - (r - 2e-4) z^-1)(1 - 0.5 z^-1)), unit DC gain:
    a slow pole-zero dipole near z = 1, as K_fb's near-cancelling pair puts one in range F's T_o."""
    a = np.convolve([1.0, -(r - 2e-4)], [1.0, -0.5])
    b = np.convolve([1.0, -r], [1.0, 0.7])          # -0.7: near -1, stays in B^-
    return b * (np.sum(a) / np.sum(b)), a


@pytest.mark.parametrize("r", [0.985, 0.989, 0.991, 0.993, 0.998])
def test_split_cancels_a_slow_dipole_zero_on_both_sides_of_the_radius_rule(r):
    """The split is continuous in the dipole's place: its zero is cancelled below and above
    SPLIT_MAX_RADIUS (0.99), so M T_o at the cam's fundamental (N = 200) stays at k_r.  Before
    SPLIT_SLOW_REAL_MAX a zero at 0.9929 (range F on the rig measured with integrator scheme 2) was
    left in B^-: M T_o there fell to 1.8e-3 k_r and the memory did not learn the cam's low harmonics."""
    b, a = _dipole_loop(r)
    des = rp.design(b, a, 1, 200, k_r=0.5, split=True)
    assert des.b_plus.size == 2 and des.b_plus[1] == pytest.approx(-r)       # 1/B^+ too slow to fold
    w1 = np.array([2 * np.pi / 200])
    assert (des.m(w1) * des.t_o(w1))[0] == pytest.approx(0.5, abs=1e-3)
    # the firmware's realisation (sections, float32 coefficients) is the design's M
    real = rp.realise(des)
    grid = np.linspace(0.0, np.pi, 1025)
    assert np.max(np.abs(rp.realisation_error(des, real, grid, np.float32))) < 1e-4


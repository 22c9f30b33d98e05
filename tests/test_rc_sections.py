"""The repetitive plug-in's 1/B^+ as DF2T sections (generator.design.repetitive.realise): why a
direct-form recursion fails in float32, and that the sections reproduce the design."""
import numpy as np
import pytest

from generator.design import repetitive as rp
from generator.design.zpoly import poly_response

GRID = np.linspace(0.0, np.pi, 2049)


def _dipole_design():
    """T_o = z^-1 B_cl / A_cl with the slow pole-zero dipoles a near-integral controller leaves
    (the default suite's F: zeros 0.9872, 0.9622, 0.9291, 0.910 +- 0.123j next to poles 0.9872,
    0.9617, 0.9324, 0.913 +- 0.122j), plus a fast part; unit DC gain."""
    zeros = np.array([0.9871948, 0.9622163, 0.9290709, 0.9099078 + 0.122972j, 0.9099078 - 0.122972j, -0.3])
    poles = np.array([0.9872138, 0.9616684, 0.9324371, 0.9134234 + 0.121937j, 0.9134234 - 0.121937j,
                      0.5, 0.3 + 0.4j, 0.3 - 0.4j])
    b = np.real(np.poly(zeros))
    a = np.real(np.poly(poles))
    b = b * a.sum() / b.sum()
    return rp.design(b, a, 1, 200, q_taps=rp.Q_CANDIDATES[-1][1], k_r=0.5, split=True)


def test_slow_dipoles_stay_a_recursion_and_become_sections():
    des = _dipole_design()
    assert des.b_plus.size > 1                              # too slow to fold within FOLD_MAX_TAPS
    real = rp.realise(des)
    assert len(real.sections) == 3                           # 5 zeros of B^+: 3 sections
    assert np.all(real.sections[:, 0] == 1.0)                # monic: the gain stays in the FIR
    # double: the sections are the design (to the roots' accuracy)
    assert np.max(np.abs(rp.realisation_error(des, real, GRID))) < rp.REALISATION_TOL


def test_float32_rounding_breaks_the_direct_form_not_the_sections():
    """The mechanism of issue 26: F(z^-1) / B^+(z^-1) as one FIR over one recursion nearly cancels
    at DC, so float32 coefficients alone move (M Q) T_o there by a sizeable fraction of its 0.5; as
    dipole sections of gain ~1 they move it by rounding-sized amounts."""
    des = _dipole_design()
    real = rp.realise(des)
    direct = np.max(np.abs(rp.direct_form_error(des, GRID, np.float32)))
    sections = np.max(np.abs(rp.realisation_error(des, real, GRID, np.float32)))
    assert direct > 5e-3                                     # 1.2e-2 here; 0.77 on the default suite's F
    assert sections < 3e-4                                   # 3.3e-5 here
    assert direct > 30 * sections
    # and at DC the memory loop 1 + Q (M T_o - 1) z^-N keeps its margin: |1 - M T_o| = 1 - k_r
    mt = real.mq_response(np.array([0.0]), np.float32) * des.t_o(np.array([0.0]))
    assert abs(1 - mt[0]) == pytest.approx(1 - des.k_r, abs=1e-3)


def test_python_twin_runs_the_sections_in_df2t_order():
    """RepetitiveController's impulse response is K_rep's: M Q z^-N s with s = Q z^-N s + e."""
    from generator.reference.blocks import RepetitiveController
    des = _dipole_design()
    ctrl = RepetitiveController(des)
    e = np.zeros(3 * des.n)
    e[0] = 1.0
    u = ctrl.run(e)
    # the first period's output is M Q applied to the impulse, delayed by N (memory still empty of v)
    real = rp.realise(des)
    x = np.zeros(u.size)
    g = real.g_taps
    for i, gi in enumerate(g):
        k = des.n - real.g_lead + i
        if 0 <= k < x.size:
            x[k] += gi
    from scipy.signal import sosfilt
    sos = np.c_[real.sections[:, :3], np.ones(len(real.sections)), real.sections[:, 3:]]
    first = sosfilt(sos, x)[:2 * des.n - real.g_lead - real.q_lead]   # until Q z^-N s returns
    assert np.max(np.abs(u[:first.size] - first)) < 1e-12 * np.max(np.abs(first))
    assert np.max(np.abs(first)) > 1e-3


def test_realisation_refuses_what_it_cannot_reproduce(monkeypatch):
    des = _dipole_design()
    monkeypatch.setattr(rp, "REALISATION_TOL", 1e-30)
    with pytest.raises(ValueError, match="do not reproduce"):
        rp.realise(des)


def test_folded_designs_keep_one_fir():
    b = np.array([1.0, -0.5])
    a = np.real(np.poly([0.4, 0.2 + 0.3j, 0.2 - 0.3j]))
    des = rp.design(b * a.sum() / b.sum(), a, 1, 200, split=True)
    real = rp.realise(des)
    assert real.sections.shape == (0, 5)
    assert np.allclose(real.g_taps, np.convolve(des.m_taps, des.q_taps))
    assert np.allclose(poly_response(real.g_taps, GRID, real.g_lead), des.m(GRID) * des.q(GRID))

"""Plug-in repetitive controller of eqs. (16)-(18), (21) (Tsao & Tomizuka; paper Sec. V).

Polynomials are coefficient arrays in ascending powers of z^-1: A_cl = [1, a1, ...] means
A_cl(z^-1) = 1 + a1 z^-1 + ... (the paper writes 1 - a1 z^-1 - ...; only the sign convention
differs).  The closed loop is T_o(z^-1) = z^-d B_cl(z^-1) / A_cl(z^-1).

Design (B_cl^- = B_cl, B_cl^+ = 1, so M is an FIR):
    M(z^-1) = k_r z^d A_cl(z^-1) B_cl(z) / b,   b = (sum |b_i|)^2
    K_rep   = M Q z^-N / (1 - Q z^-N)
The z^d, implicit in eq. (17) as printed, is Tsao & Tomizuka's: with it M T_o = k_r B_cl(z^-1) B_cl(z) / b
is real and in [0, k_r], so the repetitive loop 1 + Q (M T_o - 1) z^-N is stable for |Q| <= 1 and
0 < k_r < 2.  M and Q together advance by L = d + m + q samples; the memory z^-N pays for it
(causal as long as N > L).

The plug-in output u_rc is added to the tracking error e = r - y at the feedback controller's
input, giving S = S_o (1 - Q z^-N) / (1 + Q (M T_o - 1) z^-N) (eq. 21 with K_ff = 0).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import binom

from generator.core.timebase import SAMPLE_RATE_HZ

from .zpoly import poly_response, split_zeros

# Split design: 1/B^+ is folded into M as its impulse response, truncated where the remaining
# tail holds less than FOLD_TOL of its l1 norm, so K_rep stays an FIR (float32-friendly, one
# shared realisation in Python and C); acceptable zeros (radius < 0.95) decay within ~200 taps.
FOLD_TOL = 1e-4
FOLD_MAX_TAPS = 400
# Zeros of B_cl inside this radius are cancelled (B^+).  Slow ones (a controller zero near z = 1,
# from the near-integral action of W_p) must be: left in B^-, |B^-(1)|^2 / b is ~1e-4 and the memory
# loop would learn the cam's low harmonics a hundred times more slowly than its upper ones.  When
# 1/B^+ does not decay within FOLD_MAX_TAPS it stays a recursion, realised as sections (realise).
SPLIT_MAX_RADIUS = 0.99
# Real zeros in (0, SPLIT_SLOW_REAL_MAX) are cancelled too, whatever SPLIT_MAX_RADIUS says: a slow
# real zero of B_cl is the zero of T_o's slow pole-zero dipole (K_fb's near-cancelling pair near
# z = 1: in a loop that tracks, T_o(1) = 1, a slow zero comes with a slow pole beside it), and its
# inverse is a first-order recursion on that dipole.  With the radius rule alone the split flipped
# where that zero crossed 0.99: range F's dipole zero was at 0.9877 on the default rig's FRF and at
# 0.9929 on the same rig measured with integrator scheme 2 (a 1e-3 change of the FRF; design of
# 395ecdc); left in B^-, M T_o at the cam's fundamental fell from k_r to 1.8e-3 k_r (2nd harmonic
# 6.9e-3, 3rd 1.5e-2), the memory did not learn the cam's low harmonics and F's full-scale error
# grew from 3.8 to 15.7 um RMS (docs/calibrate.md).  1 - 1e-4 keeps float32 rounding of the
# section's pole (6e-8) below 6e-4 of its DC gain.
SPLIT_SLOW_REAL_MAX = 0.9999

# Sharp zero-phase low-passes: 41-tap Hamming-windowed sinc (unit DC gain).  Unlike the binomial
# family they keep |Q| within 1 % of 1 up to near their cut-off, so the cam's upper harmonics are
# still learned, and fall steeply beyond it where the loop's uncertainty is large.
SHARP_Q_TAPS = 41
SHARP_Q_CUTOFFS_HZ = (450.0, 400.0, 350.0, 300.0, 250.0, 200.0, 150.0, 100.0)
Q_MAX_GAIN = 1.01      # windowed-sinc passband ripple; the robust-stability level accounts for |Q|


def _sharp_q(cutoff_hz: float, fs_hz: float = SAMPLE_RATE_HZ, taps: int = SHARP_Q_TAPS) -> tuple:
    from scipy.signal import firwin
    return tuple(firwin(taps, cutoff_hz, fs=fs_hz, window="hamming"))


def _learning_band(taps, n_grid: int = 4097) -> float:
    """Highest frequency (rad/sample) below which |Q| stays >= 0.95: the candidates' sort key."""
    w = np.linspace(0.0, np.pi, n_grid)
    q = np.abs(q_response(taps, w))
    below = np.flatnonzero(q < 0.95)
    return float(w[below[0]]) if below.size else float(np.pi)


def _candidates() -> tuple:
    base = [
        ("Q=1", (1.0,)),
        ("[0.05 0.9 0.05]", (0.05, 0.9, 0.05)),
        ("[0.1 0.8 0.1]", (0.1, 0.8, 0.1)),
        ("[0.25 0.5 0.25]", (0.25, 0.5, 0.25)),
        *((f"binomial-{k}", tuple(binom(k - 1, np.arange(k)) / 2.0 ** (k - 1))) for k in (5, 7, 9, 11, 13, 15, 17)),
        *((f"sharp-{c:g}Hz", _sharp_q(c)) for c in SHARP_Q_CUTOFFS_HZ),
    ]
    return tuple(sorted(base, key=lambda c: -_learning_band(c[1])))   # mildest (widest band) first


def q_response(q_taps, omega) -> np.ndarray:
    """Real response of a symmetric (zero-phase) filter centred on its middle tap."""
    q = np.asarray(q_taps, float)
    return poly_response(q, omega, lead=(q.size - 1) // 2).real


# Zero-phase low-pass candidates, mildest (widest learning band) first.
Q_CANDIDATES = _candidates()


def closed_loop_bound(m_ol, s_o, t_o) -> np.ndarray:
    """M_cl(w) = |W S_o| / (1 - |W T_o|) with |W| = m_ol: the closed-loop multiplicative bound.

    For P = (1 + Delta W) P_o, |Delta| <= 1: T = T_o (1 + Delta W) / (1 + Delta W T_o), so
    T / T_o - 1 = Delta W S_o / (1 + Delta W T_o), whose worst case is |W S_o| / (1 - |W T_o|).
    Valid only where |W T_o| < 1 (feedback robustly stable); elsewhere it is +inf.
    """
    m = np.abs(np.asarray(m_ol, float))
    s, t = np.abs(np.asarray(s_o)), np.abs(np.asarray(t_o))
    den = 1.0 - m * t
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, m * s / np.where(den > 0, den, 1.0), np.inf)


@dataclass(frozen=True)
class QChoice:
    name: str
    taps: tuple
    margin: float          # min over the grid of 1 / M_cl - |Q| (> 0 means (18) holds)


def choose_q(omega, m_cl, candidates=Q_CANDIDATES) -> QChoice:
    """Mildest candidate with |Q(w)| < 1 / M_cl(w) on the whole grid (condition 18); grid should reach Nyquist."""
    w = np.asarray(omega, float)
    mcl = np.asarray(m_cl, float)
    if w.shape != mcl.shape or w.size == 0:
        raise ValueError("omega and m_cl must be equal-length, non-empty arrays")
    if w.max() < np.pi * (1 - 1e-9):
        raise ValueError(f"frequency grid must reach Nyquist (pi rad/sample), stops at {w.max():.4g}")
    with np.errstate(divide="ignore"):
        inv = np.where(mcl > 0, 1.0 / mcl, np.inf)
    worst = None
    for name, taps in candidates:
        margin = float(np.min(inv - np.abs(q_response(taps, w))))
        if margin > 0:
            return QChoice(name, tuple(taps), margin)
        worst = (name, margin)
    i = int(np.argmin(inv))
    raise ValueError(f"no Q candidate satisfies |Q| < 1/M_cl (even {worst[0]} misses by {-worst[1]:.3g}); "
                     f"M_cl peaks at {mcl[i]:.3g} at {w[i]:.3g} rad/sample")


def robust_rc_level(omega, des: "RepetitiveDesign", m_cl) -> float:
    """max_w |Q| (|1 - M T_o| + |M T_o| M_cl): the repetitive loop is robustly stable if < 1.

    With T = T_o (1 + Delta W_cl), |Delta| <= 1, the characteristic 1 + Q (M T - 1) z^-N has no
    roots outside the circle if |Q (1 - M T)| < 1 (small gain); this is its worst case.  Since
    0 <= M T_o <= 1, (18) implies it; it is the sharper check an integrator can use.
    """
    return float(np.max(robust_rc_profile(omega, des, m_cl)))


def robust_rc_profile(omega, des: "RepetitiveDesign", m_cl) -> np.ndarray:
    """|Q| (|1 - M T_o| + |M T_o| M_cl) at each frequency (robust_rc_level is its maximum)."""
    w = np.asarray(omega, float)
    mt = des.m(w) * des.t_o(w)
    return np.abs(des.q(w)) * (np.abs(1 - mt) + np.abs(mt) * np.asarray(m_cl, float))


def robust_rc_level_measured(omega, des: "RepetitiveDesign", deltas) -> float:
    """max over w and measured plants i of |Q (1 - M T_i)|, T_i the closed loop with P_i.

    P_i = P_o (1 + delta_i) gives T_i = T_o (1 + delta_i) / (1 + delta_i T_o) exactly; the memory
    loop 1 + Q (M T_i - 1) z^-N is stable for every N when this is < 1 (small gain).  It is (18)
    with M_cl(w) = max_i |T_i / T_o - 1| (the measured closed-loop deviation) instead of the disc
    bound |W S_o| / (1 - |W T_o|), which assumes every phase of delta and, where the swept-sine
    responses differ by 0.5-0.8 at 200-300 Hz, forbids learning what the cam needs there.
    """
    return float(np.max(robust_rc_profile_measured(omega, des, deltas)))


def robust_rc_profile_measured(omega, des: "RepetitiveDesign", deltas) -> np.ndarray:
    """max over the measured plants of |Q (1 - M T_i)| at each frequency."""
    w = np.asarray(omega, float)
    dl = np.atleast_2d(np.asarray(deltas, complex))
    t = des.t_o(w)
    t_i = t * (1 + dl) / (1 + dl * t)
    return np.max(np.abs(des.q(w) * (1 - des.m(w) * t_i)), axis=0)


@dataclass(frozen=True)
class RepetitiveDesign:
    """K_rep of eq. (17) for T_o = z^-d B_cl / A_cl: M as FIR taps m_taps[i] on z^-(i - m_lead)."""

    n: int
    d: int
    b_cl: np.ndarray
    a_cl: np.ndarray
    q_taps: np.ndarray
    k_r: float
    m_taps: np.ndarray
    m_lead: int            # M(z^-1) = sum_i m_taps[i] z^-(i - m_lead) / B_plus(z^-1); m_lead = d + deg B_minus
    b_norm: float          # b: (sum |b_i|)^2 (paper) or max |B_minus|^2 (split design)
    b_plus: np.ndarray = field(default_factory=lambda: np.array([1.0]))  # cancelled zeros, monic, z^-1

    @property
    def q_half(self) -> int:
        return (self.q_taps.size - 1) // 2

    @property
    def lead(self) -> int:
        """Total advance of M Q that the N-step memory must cover."""
        return self.m_lead + self.q_half

    def t_o(self, omega) -> np.ndarray:
        return poly_response(np.r_[np.zeros(self.d), self.b_cl], omega) / poly_response(self.a_cl, omega)

    def m(self, omega) -> np.ndarray:
        return poly_response(self.m_taps, omega, self.m_lead) / poly_response(self.b_plus, omega)

    def q(self, omega) -> np.ndarray:
        return q_response(self.q_taps, omega)


def fold_inverse(b_plus, tol: float = FOLD_TOL, max_taps: int = FOLD_MAX_TAPS) -> np.ndarray:
    """Impulse response of 1/B^+(z^-1) (B^+ monic, zeros inside the circle), truncated where the
    tail's l1 norm falls below tol of the whole; fails loudly if that needs more than max_taps."""
    from scipy.signal import lfilter
    h = lfilter([1.0], np.asarray(b_plus, float), np.r_[1.0, np.zeros(4 * max_taps)])
    tail = np.cumsum(np.abs(h[::-1]))[::-1]
    keep = int(np.argmax(tail < tol * tail[0]))
    if keep == 0 or keep > max_taps:
        raise ValueError(f"1/B^+ needs {keep or 'over ' + str(4 * max_taps)} taps to reach {tol:g}; "
                         "its zeros are too close to the unit circle to cancel")
    return h[:keep]


def design(b_cl, a_cl, d: int, n: int, q_taps=(1.0,), k_r: float = 1.0,
           split: bool = False, max_radius: float = SPLIT_MAX_RADIUS, min_dist_minus1: float = 0.5,
           slow_real_max: float | None = SPLIT_SLOW_REAL_MAX) -> RepetitiveDesign:
    """Repetitive controller for T_o = z^-d B_cl / A_cl, N samples a period.

    split=False is the paper's choice: B_cl^- = B_cl, B_cl^+ = 1, b = (sum |b_i|)^2, M an FIR.
    split=True is the general form of eq. (17): the acceptable zeros of B_cl (inside max_radius and
    farther than min_dist_minus1 from -1, the ZPETC criterion, and the slow real ones below
    slow_real_max, see SPLIT_SLOW_REAL_MAX) go to B_cl^+ and are cancelled, and
    b = max_w |B_cl^-|^2 (Tomizuka's prototype bound), so M T_o = |B^-|^2 / b peaks at exactly 1.
    It matters when B_cl carries slow or lightly damped zeros (a controller that cancels plant
    poles puts them there): then |B_cl|^2 / (sum |b_i|)^2 is tiny where the cam's harmonics are
    and the FIR form would hardly learn.  1/B^+ is folded into M (fold_inverse), so the design is
    still an FIR (b_plus of the result is [1]) unless its impulse response is too long to fold;
    then 1/B^+ stays a recursion on the past outputs.
    """
    b = np.atleast_1d(np.asarray(b_cl, float))
    a = np.atleast_1d(np.asarray(a_cl, float))
    q = np.atleast_1d(np.asarray(q_taps, float))
    if b.size == 0 or b[0] == 0:
        raise ValueError("B_cl must start with b0 != 0 (put pure delays in d)")
    if a.size == 0 or a[0] == 0:
        raise ValueError("A_cl must start with a non-zero coefficient")
    if a[0] != 1.0:
        b, a = b / a[0], a / a[0]
    if int(d) != d or d < 0:
        raise ValueError(f"delay d must be a non-negative integer, got {d}")
    if q.size % 2 != 1 or not np.allclose(q, q[::-1]):
        raise ValueError(f"Q must be symmetric with an odd number of taps (zero phase), got {q}")
    if abs(q.sum() - 1) > 1e-9 or np.any(np.abs(q_response(q, np.linspace(0, np.pi, 257))) > Q_MAX_GAIN):
        raise ValueError(f"Q must have unit DC gain and |Q| <= {Q_MAX_GAIN}, got {q}")
    if not 0 < k_r < 2:
        raise ValueError(f"repetitive gain k_r must be in (0, 2), got {k_r}")
    if np.any(np.abs(np.roots(a)) >= 1) if a.size > 1 else False:
        raise ValueError("T_o must be stable: A_cl has roots on or outside the unit circle")
    b_plus = np.array([1.0])
    b_minus = b
    if split:
        b_a, b_u = split_zeros(b, max_radius, min_dist_minus1, slow_real_max)
        b_plus = b_a / b_a[0]                       # monic: the gain stays with B^-
        b_minus = b_u * b_a[0]
        grid = np.linspace(0.0, np.pi, 4097)
        bn = float(np.max(np.abs(poly_response(b_minus, grid))) ** 2)
    else:
        bn = float(np.sum(np.abs(b)) ** 2)
    # A_cl(z^-1) B^-(z): B^-(z) = sum b_i z^{+i}; with reversed taps it is a z^-1 polynomial led by m.
    taps = k_r * np.convolve(b_minus[::-1], a) / bn
    if b_plus.size > 1:
        try:
            taps = np.convolve(taps, fold_inverse(b_plus))
            b_plus = np.array([1.0])
        except ValueError:
            pass                                    # too slow to fold: keep the recursion
    d, n = int(d), int(n)
    lead = d + b_minus.size - 1
    design_ = RepetitiveDesign(n, d, b, a, q, float(k_r), taps, lead, bn, b_plus)
    if n <= design_.lead:
        raise ValueError(f"period N={n} must exceed the advance d + m + q = {design_.lead}")
    return design_


def s_nom(omega, des: RepetitiveDesign, s_o=None, po_kff=None) -> np.ndarray:
    """Eq. (21): S_nom = S_o (1 - P_o K_ff) (1 - Q z^-N) / (1 + Q (M T_o - 1) z^-N).

    s_o defaults to 1 - T_o; po_kff (the response of P_o K_ff) defaults to 0 (no feedforward).
    """
    w = np.asarray(omega, float)
    t = des.t_o(w)
    s = 1 - t if s_o is None else np.asarray(s_o)
    ff = 0 if po_kff is None else np.asarray(po_kff)
    q = des.q(w)
    zn = np.exp(-1j * w * des.n)
    return s * (1 - ff) * (1 - q * zn) / (1 + q * (des.m(w) * t - 1) * zn)


# --- realisation: what the firmware and its Python twin compute ----------------------------------
# A split design whose 1/B^+ is too slow to fold (D-F on the default rig: B^+ has five zeros in
# 0.80-0.99, B^+(1) ~ 5e-7) keeps M = z^m F(z^-1) / B^+(z^-1), where F's zeros (those of A_cl)
# sit next to B^+'s: T_o's slow pole-zero dipoles.  Written as one FIR over one direct-form
# recursion the two nearly cancel (F(1) ~ 3e-7 against sum |F| ~ 300), and float32 coefficient
# rounding alone moves M T_o at DC from 0.5 to 0.9-2.2, so the memory loop 1 + Q (M T_o - 1) z^-N
# is unstable at the cam's low harmonics.  Realised instead as the remaining FIR followed by one
# DF2T section per B^+ zero pair, each paired with its nearest zeros of F (zpk2sos 'nearest'),
# every section is a dipole of gain ~1 and float32 rounding moves M T_o by < 1e-4.
REALISATION_TOL = 1e-5     # max |(M_sections - M) Q T_o| on the grid (double), else ValueError: an order
# below what the float32 build that ships moves M T_o by (< 1e-4, above) and far below every range's
# robust-stability margin (1 - level >= 2e-3 on the suites designed so far); 1e-6 refused controller C
# of the rig study's rig 16 at 5.1e-6 (np.roots on M's taps), a realisation 20x closer than float32's


@dataclass(frozen=True)
class RcRealisation:
    """K_rep as the firmware runs it: u_rc = sections(sum_i g[i] s[k - N + g_lead - i]), the
    memory s = v + e with v = sum_i q[i] s[k - N + q_lead - i]; sections rows [b0, b1, b2, a1, a2]
    (scipy signs, a0 = 1), DF2T, applied in order; none when 1/B^+ is folded into M (b_plus = [1])."""

    g_taps: np.ndarray
    g_lead: int
    q_taps: np.ndarray
    q_lead: int
    sections: np.ndarray     # (n_sections, 5)

    @property
    def tail(self) -> int:
        return max(self.g_taps.size - 1 - self.g_lead, self.q_taps.size - 1 - self.q_lead, 0)

    def mq_response(self, omega, dtype=float) -> np.ndarray:
        """M Q (e^{j omega}) of this realisation with its coefficients rounded to dtype (float32:
        what the f32 build holds)."""
        def c(x):
            return np.asarray(np.asarray(x, float).astype(dtype), float)
        w = np.asarray(omega, float)
        h = poly_response(c(self.g_taps), w, self.g_lead)
        for s in self.sections:
            s = c(s)
            h = h * poly_response(s[:3], w) / poly_response(np.r_[1.0, s[3:]], w)
        return h


def _split_fir_and_sections(m_taps, b_plus) -> tuple[np.ndarray, np.ndarray]:
    """F(z^-1) / B^+(z^-1) -> (FIR of the zeros left unpaired, DF2T sections with b0 = 1)."""
    from scipy.signal import zpk2sos
    m = np.trim_zeros(np.asarray(m_taps, float), "b")
    zeros = np.roots(m)
    poles = np.roots(np.asarray(b_plus, float))
    sos = zpk2sos(zeros, poles, 1.0, pairing="nearest")
    fir, rows = np.array([1.0]), []
    for r in sos:
        if r[4] == 0.0 and r[5] == 0.0:                 # poles at the origin: a pure FIR section
            fir = np.convolve(fir, np.trim_zeros(r[:3], "b"))
        else:
            fir = fir * r[0]                            # monic sections, the gain in the FIR
            rows.append([1.0, r[1] / r[0], r[2] / r[0], r[4], r[5]])
    fir = fir * m[0] / fir[0]                           # F = m0 prod (1 - z_i z^-1)
    return fir, np.array(rows, float).reshape(-1, 5)


def realise(des: RepetitiveDesign) -> RcRealisation:
    """The firmware's realisation of K_rep (RcRealisation), checked against the design in double.

    Raises ValueError if the sections do not reproduce M within REALISATION_TOL (as M T_o)."""
    q = np.asarray(des.q_taps, float)
    if des.b_plus.size <= 1:
        return RcRealisation(np.convolve(des.m_taps, q), des.lead, q, des.q_half, np.zeros((0, 5)))
    fir, rows = _split_fir_and_sections(des.m_taps, des.b_plus)
    real = RcRealisation(np.convolve(fir, q), des.lead, q, des.q_half, rows)
    grid = np.linspace(0.0, np.pi, 2049)
    dev = float(np.max(np.abs(realisation_error(des, real, grid))))
    if not dev < REALISATION_TOL:
        raise ValueError(f"the repetitive M's sections do not reproduce it (|d(M Q) T_o| {dev:.3g} > {REALISATION_TOL:g})")
    return real


def realisation_error(des: RepetitiveDesign, real: RcRealisation, omega, dtype=float) -> np.ndarray:
    """(M Q)_realised - (M Q)_design, times T_o: the error the memory loop 1 + Q (M T_o - 1) z^-N
    sees, with the realisation's coefficients rounded to dtype."""
    w = np.asarray(omega, float)
    return (real.mq_response(w, dtype) - des.m(w) * des.q(w)) * des.t_o(w)


def direct_form_error(des: RepetitiveDesign, omega, dtype=np.float32) -> np.ndarray:
    """The same for the direct form (one FIR M * Q over one recursion 1/B^+, the realisation up to
    schema 1 of the firmware model): what float32 coefficient rounding did to it."""
    def c(x):
        return np.asarray(np.asarray(x, float).astype(dtype), float)
    w = np.asarray(omega, float)
    mq = poly_response(c(np.convolve(des.m_taps, des.q_taps)), w, des.lead) / poly_response(c(des.b_plus), w)
    return (mq - des.m(w) * des.q(w)) * des.t_o(w)


def design_from_json(j: dict) -> RepetitiveDesign:
    """The RepetitiveDesign of a suite's plug-in record (PluginDesign.to_json()['rc'])."""
    return RepetitiveDesign(int(j["n"]), int(j["d"]), np.asarray(j["b_cl"], float), np.asarray(j["a_cl"], float),
                            np.asarray(j["q_taps"], float), float(j["k_r"]), np.asarray(j["m_taps"], float),
                            int(j["m_lead"]), float(j["b_norm"]), np.asarray(j.get("b_plus", [1.0]), float))

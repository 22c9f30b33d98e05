"""Transfer-function fits of the nominal response (8th-order plant) and of the uncertainty (W_r).

Plant structure (why all-pole, DC gain 1): the measured response x_amLVDT/v_3m is the servo
amplifier's closed proportional loop  G L / (1 + G L)  with forward path G = K / (s D_spool D_hyd)
(integrator of the actuator, 2nd-order spool, 2nd-order hydraulic resonance; the ~1 kHz coil lag
is left out to keep the paper's 8th order) and L = G_LVDT of eq. (1), which has no finite zeros.
The closed loop therefore has 5 + 3 = 8 poles, no finite zeros and, the loop being type 1, DC gain
exactly 1.  We fit  P(s) = 1 / prod_k (s^2/wn_k^2 + 2 zeta_k s/wn_k + 1),  k = 1..4, with wn, zeta
parametrised by their logarithms: every parameter value is a stable model (zeta >= 1 sections
hold two real poles), so stability needs no constraint.  The model to the laser output is
P / G_LVDT: 8 poles, the 3 LVDT poles as zeros, relative degree 5.

Fit criterion: complex log error log(P/P_o) (real part = log-magnitude error, imaginary part =
phase error, principal branch so no phase unwrapping of noisy data is needed), weighted by
1/(M + 0.05) (where the data already disagree, model error matters less) and by min(1, |P_o|/(0.05
max|P_o|)) (near-zero, noise-dominated high-frequency points are down-weighted: there the loop has
no gain and W_r may be large).  Dampings are bounded below by ZETA_MIN: the data (1-500 Hz) cannot
justify an undamped mode, and the fitter otherwise parks one just above the band to chase noise;
for the same reason a penalty keeps |P| from rising above its band-edge value between 1.1 and 2.5
times the top frequency (the loop's modes are observed in the band; the LVDT is well damped).
Local minima are handled by a seeded multi-start.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize

LVDT_NUM = np.array([2.82e11])
LVDT_DEN = np.array([1.0, 1.40e4, 8.95e7, 2.82e11])
"""Eq. (1): LVDT dynamics, descending powers of s."""

N_SECTIONS = 4  # 8th order
ZETA_MIN = 0.05


def freq_response(num, den, w_rad_s) -> np.ndarray:
    """num/den (descending powers of s) at s = j w."""
    s = 1j * np.asarray(w_rad_s, float)
    return np.polyval(num, s) / np.polyval(den, s)


def lvdt_response(w_rad_s) -> np.ndarray:
    return freq_response(LVDT_NUM, LVDT_DEN, w_rad_s)


def _sections_response(x, s):
    wn, z = np.exp(x[0::2]), np.exp(x[1::2])
    d = np.ones_like(s)
    for k in range(wn.size):
        d = d * ((s / wn[k]) ** 2 + 2 * z[k] * s / wn[k] + 1)
    return 1.0 / d


def sections_to_den(wn, zeta) -> np.ndarray:
    """Denominator (descending s, constant term 1) of prod (s^2/wn^2 + 2 zeta s/wn + 1)."""
    den = np.array([1.0])
    for a, b in zip(wn, zeta):
        den = np.polymul(den, [1 / a**2, 2 * b / a, 1.0])
    return den


@dataclass(frozen=True)
class PlantFit:
    """Fitted 8th-order model: to the LVDT output (num/den) and to the laser output."""

    wn_rad_s: np.ndarray
    zeta: np.ndarray
    num: np.ndarray          # LVDT-output model, descending s
    den: np.ndarray
    laser_num: np.ndarray    # laser-output model = model / G_LVDT
    laser_den: np.ndarray
    rel_error: np.ndarray    # |P_fit/P_o - 1| on the data grid
    cost: float

    def poles(self) -> np.ndarray:
        return np.roots(self.den)


def plant_to_laser(num, den) -> tuple[np.ndarray, np.ndarray]:
    """Post-multiply by 1/G_LVDT: the model from v_3m to the laser-measured x_am."""
    lnum = np.polymul(num, LVDT_DEN) / LVDT_NUM[0]
    return lnum, np.asarray(den, float)


def _weights(p_o, m):
    mag = np.abs(p_o)
    floor = np.minimum(1.0, mag / (0.05 * mag.max()))
    return floor / (np.asarray(m, float) + 0.05)


def _starts(w_lo, w_hi, n_starts, rng):
    """Deterministic physically-motivated starts plus seeded random ones."""
    starts = []
    for f_cl in (50.0, 70.0, 90.0):          # closed-loop modes, Hz
        fr = np.array([f_cl, 2.0 * f_cl, 300.0, 900.0]) * 2 * np.pi
        starts.append(np.ravel(np.c_[np.log(fr), np.log([0.7, 0.7, 0.1, 0.6])]))
    for _ in range(n_starts):
        fr = np.exp(rng.uniform(np.log(w_lo), np.log(w_hi), N_SECTIONS))
        z = np.exp(rng.uniform(np.log(0.05), np.log(1.5), N_SECTIONS))
        starts.append(np.ravel(np.c_[np.log(fr), np.log(z)]))
    return starts


def fit_nominal(freqs_hz, p_o, m=None, *, n_starts: int = 12, seed: int = 0) -> PlantFit:
    """Least-squares fit of the stable all-pole 8th-order, DC-gain-1 model to P_o (see module doc).

    m: uncertainty M(w) of the range (weights the fit); None means zeros."""
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    p_o = np.asarray(p_o, complex)
    if w.size < 2 * N_SECTIONS + 1 or p_o.shape != w.shape:
        raise ValueError(f"need >= {2 * N_SECTIONS + 1} frequency points matching p_o")
    if not (np.all(np.isfinite(p_o)) and np.all(p_o != 0)):
        raise ValueError("nominal response must be finite and non-zero")
    m = np.zeros(w.size) if m is None else np.asarray(m, float)
    s = 1j * w
    wt = _weights(p_o, m)

    s_ext = 1j * w[-1] * np.linspace(1.1, 2.5, 8)

    def residual(x):
        r = np.log(_sections_response(x, s) / p_o)
        # No unobserved resonance: beyond the band the model must not rise above its edge value.
        rise = np.log(np.abs(_sections_response(x, s_ext))) - np.log(np.abs(_sections_response(x, s[-1:])))
        return np.r_[r.real * wt, r.imag * wt, 10.0 * np.maximum(rise, 0.0)]

    rng = np.random.default_rng(seed)
    best = None
    bounds = (np.tile([np.log(w[0] / 10), np.log(ZETA_MIN)], N_SECTIONS),
              np.tile([np.log(w[-1] * 20), np.log(50.0)], N_SECTIONS))
    for x0 in _starts(w[0] * 5, w[-1] * 3, n_starts, rng):
        x0 = np.clip(x0, bounds[0] + 1e-6, bounds[1] - 1e-6)
        sol = least_squares(residual, x0, bounds=bounds, method="trf", max_nfev=400)
        if best is None or sol.cost < best.cost:
            best = sol
    x = best.x
    order = np.argsort(x[0::2])
    wn, zeta = np.exp(x[0::2])[order], np.exp(x[1::2])[order]
    den = sections_to_den(wn, zeta)
    num = np.array([1.0])
    fit = freq_response(num, den, w)
    if not np.all(np.isfinite(fit)):
        raise ArithmeticError("plant fit produced a non-finite response")
    lnum, lden = plant_to_laser(num, den)
    return PlantFit(wn, zeta, num, den, lnum, lden, np.abs(fit / p_o - 1), float(best.cost))


# ---------------------------------------------------------------------------- W_r, eq. (5)

@dataclass(frozen=True)
class WrFit:
    """W_r(s) = (n0 s^2 + n1 s + n2)/(s^2 + d1 s + d2): stable, minimum phase, |W_r| >= M."""

    num: np.ndarray   # [n0, n1, n2]
    den: np.ndarray   # [1, d1, d2]
    slack_db: np.ndarray  # 20 log10(|W_r|/M) at the data points (>= 0)


def _wr_coeffs(x):
    n0, wz, zz, wp, zp = np.exp(x)
    return np.array([n0, n0 * 2 * zz * wz, n0 * wz**2]), np.array([1.0, 2 * zp * wp, wp**2])


_WR_LO = np.log([1e-8, 1e-2, 1e-3, 1e-2, 1e-3])
_WR_HI = np.log([1e4, 1e7, 1e3, 1e7, 1e3])


def _wr_logmag(x, w):
    n0, wz, zz, wp, zp = np.exp(np.clip(x, _WR_LO, _WR_HI))
    w2 = w * w
    return (np.log(n0) + 0.5 * np.log((wz**2 - w2) ** 2 + (2 * zz * wz) ** 2 * w2)
            - 0.5 * np.log((wp**2 - w2) ** 2 + (2 * zp * wp) ** 2 * w2))


M_FLOOR = 1e-4
"""M values below this are raised to it (log objective); W_r >= 1e-4 is never limiting."""


def fit_wr(freqs_hz, m, seed: int = 0) -> WrFit:
    """Tightest W_r of eq. (5) bounding M at every data point.

    Minimises sum_k log(|W_r(jw_k)|/M_k) (the integral of the log-gap over log-spaced points)
    subject to |W_r(jw_k)| >= M_k.  For given zero/pole frequencies and dampings the smallest
    feasible gain n0 is known in closed form (the largest M_k/|H(jw_k)|), so the problem reduces
    exactly to four parameters, searched globally by seeded differential evolution (a local
    method from a few starts can stall at its bounds).  Parametrised by logs of the natural
    frequencies and dampings, W_r is always stable and minimum phase.  Assumption: beyond the
    measured band the uncertainty stays at least at its band-edge level, so 8 points up to 20x
    the top frequency carry M = M(last) in both objective and constraint (this also keeps W_r's
    unobserved asymptote n0 sensible)."""
    from scipy.optimize import differential_evolution

    w_data = 2 * np.pi * np.asarray(freqs_hz, float)
    m_data = np.maximum(np.asarray(m, float), M_FLOOR)
    if m_data.shape != w_data.shape or not np.all(np.isfinite(m_data)):
        raise ValueError("M must be finite and on the frequency grid")
    w_ext = w_data[-1] * np.logspace(0, np.log10(20), 9)[1:]
    w = np.r_[w_data, w_ext]
    logm = np.log(np.r_[m_data, np.full(w_ext.size, m_data[-1])])

    def shape(y):  # log|H(jw)| of the unit-gain shape, y = log [wz, zz, wp, zp]
        return _wr_logmag(np.r_[0.0, y], w)

    def objective(y):
        lh = shape(y)
        return float(np.sum(lh + np.max(logm - lh) - logm))

    w_lo, w_hi = np.log(w_data[0] / 10), np.log(w_data[-1] * 100)
    bounds = [(w_lo, w_hi), (np.log(0.05), np.log(20.0)), (w_lo, w_hi), (np.log(0.05), np.log(20.0))]
    sol = differential_evolution(objective, bounds, seed=seed, tol=1e-10, maxiter=400, popsize=20,
                                 polish=True, updating="immediate")
    y = np.clip(sol.x, [b[0] for b in bounds], [b[1] for b in bounds])
    lh = shape(y)
    x = np.r_[np.max(logm - lh) + 1e-9, y]  # log-gain margin: |W_r| >= M (1 + 1e-9)
    num, den = _wr_coeffs(x)
    mag = np.abs(freq_response(num, den, w_data))
    if np.any(mag < m_data):
        raise ArithmeticError("W_r fit does not bound M")
    return WrFit(num, den, 20 * np.log10(mag / m_data))

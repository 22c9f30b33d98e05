"""Transfer-function fits of the nominal response (8th-order plant) and of the uncertainty (W_r).

Plant structure: the measured response x_amLVDT/v_3m is the servo amplifier's closed proportional
loop  G L / (1 + G L)  with L = G_LVDT of eq. (1) (three poles, no finite zeros) and forward path

    G = K (s/z_n + 1) / (s (s/p_n + 1) (s/w_sp + 1) D_hyd(s)),   p_n < z_n:

the actuator's integrator, the two-stage valve's spool position loop (first order; its pilot and
torque-motor stages, like the ~1 kHz coil lag, lie beyond the 500 Hz band), the 2nd-order
hydraulic resonance D_hyd, and a lag-lead pair for the spool's null.  A valve whose flow gain is
lower within the null (an overlapped or worn spool, ISO 10770-1) does not act as one gain on a sine:
the actuator integrates the flow, so at low frequency the opening the loop needs is small and sits
in the null, and the describing-function loop gain rises with frequency.  The measured responses
show it: the crossover of the equivalent first-order loop, Re(j w / (1/P - 1)), rises from 19 to
27 Hz between 1 and 20 Hz at 0.5 mm (26 to 35 Hz at 5 mm), which no constant-gain loop gives.
The closed loop therefore has 1 + 1 + 1 + 2 + 3 = 8 poles, one real zero at -z_n (a dipole with
the slow pole) and, the loop being type 1, DC gain exactly 1.  We fit

    P(s) = (s/z_n + 1) / prod_k (s^2/wn_k^2 + 2 zeta_k s/wn_k + 1),  k = 1..4,

with z_n, wn, zeta parametrised by their logarithms: every parameter value is a stable, minimum
phase model (zeta >= 1 sections hold two real poles), so stability needs no constraint.  A zero
the data do not support goes to the top of its range (20x the band), where the model is all-pole
in the band; the all-pole fit itself stays a candidate.  On the default rig the zero lands at
10-21 Hz with a pole just below it, and the fit cost falls 17-29 % in every range.  The model to
the laser output is P / G_LVDT: 8 poles, the null zero and the 3 LVDT poles as zeros, relative
degree 4.

Fit criterion: complex log error log(P/P_o) (real part = log-magnitude error, imaginary part =
phase error, principal branch so no phase unwrapping of noisy data is needed), weighted by
1/(M + 0.05) (where the data already disagree, model error matters less) and by min(1, |P_o|/(0.05
max|P_o|)) (near-zero, noise-dominated high-frequency points are down-weighted: there the loop has
no gain and W_r may be large).  Dampings are bounded below by ZETA_MIN: the data (1-500 Hz) cannot
justify an undamped mode, and the fitter otherwise parks one just above the band to chase noise;
for the same reason a penalty keeps |P| from rising above its band-edge value between 1.1 and 2.5
times the top frequency (the loop's modes are observed in the band; the LVDT is well damped).
Local minima are handled by a seeded multi-start: all-pole starts first, then the best all-pole
fits with the null zero started across the band.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

LVDT_NUM = np.array([2.82e11])
LVDT_DEN = np.array([1.0, 1.40e4, 8.95e7, 2.82e11])
"""Eq. (1): LVDT dynamics, descending powers of s."""

N_SECTIONS = 4  # 8th order
ZETA_MIN = 0.05
NULL_ZERO_STARTS_HZ = (8.0, 15.0, 30.0, 60.0, 150.0)
"""Starts of the null zero z_n (Hz), each from the best all-pole fits."""
NULL_ZERO_REFINED = 3
"""How many of the best all-pole fits get the null zero."""


def freq_response(num, den, w_rad_s) -> np.ndarray:
    """num/den (descending powers of s) at s = j w."""
    s = 1j * np.asarray(w_rad_s, float)
    return np.polyval(num, s) / np.polyval(den, s)


def lvdt_response(w_rad_s) -> np.ndarray:
    return freq_response(LVDT_NUM, LVDT_DEN, w_rad_s)


def _model_response(x, s):
    """All-pole sections, times the null zero (s/z_n + 1) when x carries log z_n after them."""
    return _model_response_rows(np.asarray(x)[None, :], s)[0]


def _model_response_rows(xs, s):
    """The model (_model_response) at every row x of xs in one evaluation (the points of a
    finite-difference Jacobian), each row bit for bit what a batch of that row alone gives
    (tests/test_fitting.py checks it): the exponentials are taken row by row on the same slices,
    and every operand is a named array, because numpy reuses a large temporary in place (its
    temporary elision, above 256 KiB) and the in-place loop rounded otherwise on this machine
    (400 rows x 72 points differed in the last bit, 200 rows did not)."""
    wn = np.array([np.exp(x[0:2 * N_SECTIONS:2]) for x in xs])
    z = np.array([np.exp(x[1:2 * N_SECTIONS:2]) for x in xs])
    d = np.ones((xs.shape[0], s.size), dtype=s.dtype)
    for k in range(N_SECTIONS):
        w_k, z_k2 = wn[:, k:k + 1], 2 * z[:, k:k + 1]
        q = s / w_k
        q2 = q ** 2
        zs = z_k2 * s
        lin = zs / w_k
        quad = q2 + lin
        term = quad + 1
        d = d * term
    p = 1.0 / d
    if xs.shape[1] > 2 * N_SECTIONS:
        qz = s / np.array([[np.exp(x[2 * N_SECTIONS])] for x in xs])
        zero = qz + 1.0
        p = p * zero
    return p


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
    null_zero_rad_s: float   # z_n (inf: the all-pole candidate fitted better)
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


def _weights(p_o, m, rel_se=None):
    """Fit weights (module doc); the magnitude floor is relative to the largest |P_o| where the
    data agree (M < 1), so a nominal that is only a guess (M >= 1) cannot set the scale.  rel_se,
    the measurement's relative standard error (generator.measured_error), adds to M: a point the
    analyzer cannot resolve weighs as little as one where the data disagree."""
    mag = np.abs(p_o)
    m = np.asarray(m, float)
    ref = mag[m < 1.0].max() if np.any(m < 1.0) else mag.max()
    floor = np.minimum(1.0, mag / (0.05 * ref))
    r = 0.0 if rel_se is None else np.asarray(rel_se, float)
    return floor / (m + 0.05 + r)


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


def fit_nominal(freqs_hz, p_o, m=None, *, n_starts: int = 12, seed: int = 0,
                null_zero: bool = True, rel_se=None) -> PlantFit:
    """Least-squares fit of the stable 8-pole, one-zero, DC-gain-1 model to P_o (see module doc).

    m: uncertainty M(w) of the range (weights the fit); None means zeros.  null_zero=False fits
    the all-pole model only (for comparison)."""
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    p_o = np.asarray(p_o, complex)
    if w.size < 2 * N_SECTIONS + 2 or p_o.shape != w.shape:
        raise ValueError(f"need >= {2 * N_SECTIONS + 2} frequency points matching p_o")
    if not (np.all(np.isfinite(p_o)) and np.all(p_o != 0)):
        raise ValueError("nominal response must be finite and non-zero")
    m = np.zeros(w.size) if m is None else np.asarray(m, float)
    s = 1j * w
    wt = _weights(p_o, m, rel_se)

    s_ext = 1j * w[-1] * np.linspace(1.1, 2.5, 8)
    s_all, n = np.concatenate((s, s_ext)), s.size

    def residual_of(p_all):
        r = np.log(p_all[:n] / p_o)
        # No unobserved resonance: beyond the band the model must not rise above its edge value.
        rise = np.log(np.abs(p_all[n:])) - np.log(np.abs(p_all[n - 1:n]))
        return np.concatenate((r.real * wt, r.imag * wt, 10.0 * np.maximum(rise, 0.0)))   # not np.r_: 7 % of a design

    def residual(x):
        # the model at the band's points and beyond it in one call (elementwise arithmetic: each
        # point's value is the one a call on that point alone gives), then the logarithms on the
        # same slices as three calls had them; the model evaluation was a quarter of a design
        return residual_of(_model_response(x, s_all))

    def jacobian_points(_fun, points):
        # least_squares' map for its forward-difference Jacobian (its own steps): the model at all
        # n + 1 perturbed points in one evaluation, each row bit for bit residual(x); the
        # column-by-column calls were two thirds of the nominal fit
        return [residual_of(p) for p in _model_response_rows(np.array(list(points)), s_all)]

    def solve(x0, lo, hi):
        x0 = np.clip(x0, lo + 1e-6, hi - 1e-6)
        return least_squares(residual, x0, bounds=(lo, hi), method="trf", max_nfev=400, workers=jacobian_points)

    rng = np.random.default_rng(seed)
    lo = np.tile([np.log(w[0] / 10), np.log(ZETA_MIN)], N_SECTIONS)
    hi = np.tile([np.log(w[-1] * 20), np.log(50.0)], N_SECTIONS)
    all_pole = sorted((solve(x0, lo, hi) for x0 in _starts(w[0] * 5, w[-1] * 3, n_starts, rng)),
                      key=lambda sol: sol.cost)
    best = all_pole[0]
    lo_z, hi_z = np.r_[lo, np.log(w[0])], np.r_[hi, np.log(w[-1] * 20)]
    for base in all_pole[:NULL_ZERO_REFINED if null_zero else 0]:
        for f_z in NULL_ZERO_STARTS_HZ:
            sol = solve(np.r_[base.x, np.log(2 * np.pi * f_z)], lo_z, hi_z)
            if sol.cost < best.cost:
                best = sol
    x = best.x
    order = np.argsort(x[0:2 * N_SECTIONS:2])
    wn = np.exp(x[0:2 * N_SECTIONS:2])[order]
    zeta = np.exp(x[1:2 * N_SECTIONS:2])[order]
    z_n = float(np.exp(x[2 * N_SECTIONS])) if x.size > 2 * N_SECTIONS else np.inf
    den = sections_to_den(wn, zeta)
    num = np.array([1.0 / z_n, 1.0]) if np.isfinite(z_n) else np.array([1.0])
    fit = freq_response(num, den, w)
    if not np.all(np.isfinite(fit)):
        raise ArithmeticError("plant fit produced a non-finite response")
    lnum, lden = plant_to_laser(num, den)
    return PlantFit(wn, zeta, z_n, num, den, lnum, lden, np.abs(fit / p_o - 1), float(best.cost))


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


def fit_wr(freqs_hz, m, seed: int = 0, plant=None, edge_m: float | None = None) -> WrFit:
    """Tightest W_r of eq. (5) bounding M at every data point.

    Subject to |W_r(jw_k)| >= M_k, minimises the overstatement of the model error:
      - plant given (|P_o| at the data points, the nominal model's response): in plant-output
        units, sum_k |P_o(jw_k)| (|W_r(jw_k)| - M_k), since the bound claims |P - P_o| <= |W_r P_o|.
        The design is judged where the loop has gain (up to and through the hydraulic mode, where
        condition (8) binds), and that is where this objective wants W_r tight.  The log-gap
        integral instead gives the 1-10 Hz decade, where |T_o| = 1 and a few percent of model
        error never limits the design, as much say as the resonance: on the default rig it then
        trades 10 dB of slack at 100-200 Hz for tightness at 1 Hz in two ranges of six, and those
        ranges lose 14-24 % of their break frequency.
      - no plant: the log-gap integral sum_k log(|W_r(jw_k)| / M_k) over the log-spaced points.
    For given zero/pole frequencies and dampings the smallest feasible gain n0 is known in closed
    form (the largest M_k/|H(jw_k)|), so the problem reduces exactly to four parameters, searched
    globally by seeded differential evolution (a local method from a few starts can stall at its
    bounds).  Parametrised by logs of the natural frequencies and dampings, W_r is always stable
    and minimum phase.  Assumption: beyond the measured band the uncertainty stays at least at its
    band-edge level, so 8 points up to 20x the top frequency carry M = M(last) in both objective
    and constraint (this also keeps W_r's unobserved asymptote n0 sensible); there the plant
    weight is |P_o| at the band edge falling as 1/w^2 (no more loop gain than the data show).
    Below the band (8 points down to a twentieth of the lowest frequency) the objective charges
    any rise of W_r above M at the lowest point: the data cannot pin W_r's slow pole, and a W_r
    rising to 2.7 at DC (seen on the seed-1 FRF of A, where the standard errors leave no high
    point to set W_r) made condition (8) infeasible at every break frequency.
    edge_m replaces M(last) as that band-edge level (generator.measured_error: the largest
    resolved M of the top octave)."""
    from scipy.optimize import differential_evolution

    w_data = 2 * np.pi * np.asarray(freqs_hz, float)
    m_data = np.maximum(np.asarray(m, float), M_FLOOR)
    if m_data.shape != w_data.shape or not np.all(np.isfinite(m_data)):
        raise ValueError("M must be finite and on the frequency grid")
    w_ext = w_data[-1] * np.logspace(0, np.log10(20), 9)[1:]
    w = np.r_[w_data, w_ext]
    edge = m_data[-1] if edge_m is None else max(float(edge_m), M_FLOOR)
    logm = np.log(np.r_[m_data, np.full(w_ext.size, edge)])
    # below the band, down to a twentieth of the lowest frequency: no more model error than at
    # the lowest point (the loop's DC gain is measured), in the objective only (no constraint)
    w_low = w_data[0] * np.logspace(-np.log10(20), 0, 9)[:-1]
    log_low = np.full(w_low.size, np.log(m_data[0]))

    w_both, n_w = np.concatenate((w, w_low)), w.size

    def shape(y):  # log|H(jw)| of the unit-gain shape, y = log [wz, zz, wp, zp]
        return _wr_logmag(np.concatenate(([0.0], y)), w)

    def shapes(y):  # the same on w and on w_low, in one call (a third of a W_r fit was call overhead)
        lh = _wr_logmag(np.concatenate(([0.0], y)), w_both)
        return lh[:n_w], lh[n_w:]

    if plant is None:
        def objective(y):
            lh, lh_low = shapes(y)
            g = np.max(logm - lh)
            return float(np.sum(lh + g - logm) + np.sum(np.maximum(lh_low + g - log_low, 0.0)))
    else:
        p_mag = np.abs(np.asarray(plant, complex))
        if p_mag.shape != w_data.shape or not np.all(np.isfinite(p_mag)):
            raise ValueError("plant must be finite and on the frequency grid")
        weight = np.r_[p_mag, p_mag[-1] * (w_data[-1] / w_ext) ** 2]
        m_lin = np.exp(logm)

        def objective(y):
            lh, lh_low = shapes(y)
            g = np.max(logm - lh)
            rise = np.maximum(np.exp(lh_low + g) - m_lin[0], 0.0)
            return float(np.sum(weight * (np.exp(lh + g) - m_lin)) + p_mag[0] * np.sum(rise))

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

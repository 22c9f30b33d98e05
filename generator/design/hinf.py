"""w-plane mixed-sensitivity H-infinity design (eqs. 8, 13-15), bounded in time.

Pipeline per range: laser-output plant P_o(s) -> ZOH at T -> P_o(z) -> inverse Tustin
z = (1 + Tw/2)/(1 - Tw/2) -> P_o(w) (exact, biproper, RHP zero at w = 2/T);  W_r(w) takes W_r(s)'s
coefficients (the paper's direct mapping);  W_p(w) = K_wp/(tau w + 1).  mixsyn(P_o, W_p, W_r) is
solved by slycot (SB10AD via control.hinfsyn) in a worker process that is killed after a
timeout, after the well-posedness checks SB10AD needs (D12 full column rank, D21 full row rank,
no generalised-plant poles on the imaginary axis) have been made or explicitly regularised.
The w-plane controller maps to K(z) exactly by Tustin, w = (2/T)(z - 1)/(z + 1).

Why one module of more than 400 lines: the bounded synthesis, the w-plane maps, the robust-
performance check, the dipole cancellation and reduction and the bisection to the limit share
one state-space type and one set of weights; split, each part would import all the others
(python-control keeps its synthesis in one robust.py for the same reason).
"""
from __future__ import annotations

import multiprocessing as mp
import sys
import time
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.signal import cont2discrete
from generator.core.errors import NumericalError
from generator.core.timebase import TICK_S

T_S = TICK_S
K_WP = 3200.0


class SynthesisError(NumericalError):
    """The H-infinity problem is ill-posed, failed in SLICOT, or exceeded its time budget."""


@dataclass(frozen=True)
class Ss:
    """Plain state-space matrices (picklable, no python-control object across processes)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None   # None: continuous (s or w)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def to_control(self):
        if self.dt is None:
            return control.ss(self.A, self.B, self.C, self.D)
        return control.ss(self.A, self.B, self.C, self.D, self.dt)

    @staticmethod
    def of(sys) -> "Ss":
        sys = control.ss(sys)
        dt = None if sys.dt in (0, None) or sys.dt is False else float(sys.dt)
        return Ss(np.asarray(sys.A, float), np.asarray(sys.B, float),
                  np.asarray(sys.C, float), np.asarray(sys.D, float), dt)

    def freqresp(self, x: np.ndarray) -> np.ndarray:
        """SISO response at complex points x (s or w or z values)."""
        x = np.atleast_1d(np.asarray(x, complex))
        n = self.order
        out = np.empty(x.size, complex)
        if n == 0:
            out[:] = self.D[0, 0]
            return out
        # Diagonalise-free evaluation via Hessenberg form is overkill here: n <= ~20.  One batched
        # solve (LAPACK gesv on each point's matrix, as a call per point did: the same numbers to
        # the bit, tests/test_hinf.py) instead of a Python loop of solves: this loop was a quarter
        # of a range's design time.
        eye = np.eye(n)
        sol = np.linalg.solve(x[:, None, None] * eye - self.A, np.broadcast_to(self.B, (x.size, n, 1)))
        for k in range(x.size):     # the 1 x n product stays per point: a batched matmul may sum in
            out[k] = (self.C @ sol[k])[0, 0] + self.D[0, 0]     # another order (last bits)
        return out


# ------------------------------------------------------------------ transforms

def tf_to_ss(num, den) -> Ss:
    return Ss.of(control.tf(np.asarray(num, float), np.asarray(den, float)))


def zoh(plant: Ss, T: float = T_S) -> Ss:
    """Exact zero-order-hold equivalent."""
    Ad, Bd, Cd, Dd, _ = cont2discrete((plant.A, plant.B, plant.C, plant.D), T, method="zoh")
    return Ss(Ad, Bd, Cd, Dd, T)


def z_to_w(sysd: Ss) -> Ss:
    """Exact inverse Tustin: the w-plane system with G_w(w) = G_z((1 + aw)/(1 - aw)), a = T/2.

    Inverts scipy's bilinear formulas; needs no eigenvalue of A_d at z = -1."""
    T = sysd.dt
    if T is None:
        raise ValueError("z_to_w needs a discrete system")
    a = T / 2
    n = sysd.order
    E = sysd.A + np.eye(n)
    if np.linalg.cond(E) > 1e12:
        raise SynthesisError("discrete plant has a pole at z = -1: no w-plane equivalent")
    Ei = np.linalg.inv(E)
    Aw = Ei @ (sysd.A - np.eye(n)) / a
    Bw = (2 / T) * Ei @ sysd.B
    Cw = 2 * sysd.C @ Ei
    Dw = sysd.D - 0.5 * Cw @ sysd.B
    return Ss(Aw, Bw, Cw, Dw, None)


def w_to_z(sysw: Ss, T: float = T_S) -> Ss:
    """Exact Tustin map of a w-plane system to z: w = (2/T)(z - 1)/(z + 1) (no prewarping)."""
    Ad, Bd, Cd, Dd, _ = cont2discrete((sysw.A, sysw.B, sysw.C, sysw.D), T, method="bilinear")
    return Ss(Ad, Bd, Cd, Dd, T)


def nu_of_omega(omega, T: float = T_S):
    """w-plane frequency nu = (2/T) tan(omega T/2) of the physical frequency omega (rad/s)."""
    return (2 / T) * np.tan(np.asarray(omega, float) * T / 2)


def omega_of_nu(nu, T: float = T_S):
    return (2 / T) * np.arctan(np.asarray(nu, float) * T / 2)


def perf_weight(break_rad_s: float, k_wp: float = K_WP) -> Ss:
    """W_p(w) = K_wp / (tau w + 1), tau = 1/break (eq. 15)."""
    return tf_to_ss([k_wp], [1.0 / break_rad_s, 1.0])


# ------------------------------------------------------------------ synthesis

@dataclass(frozen=True)
class Synthesis:
    K: Ss                    # w-plane controller
    gamma: float             # optimal mixed-sensitivity norm (13); K achieves < (1 + GAMMA_BACKOFF) gamma
    regularisation: dict = field(default_factory=dict)
    elapsed_s: float = 0.0


def _generalised_plant(G: Ss, W1: Ss, W3: Ss | None, W2: Ss | None):
    g, w1 = G.to_control(), W1.to_control()
    w3 = None if W3 is None else W3.to_control()
    w2 = None if W2 is None else W2.to_control()
    with warnings.catch_warnings():
        # python-control 0.10.2's augw builds the plant with its own deprecated connect(): not
        # ours to change, and 55 identical FutureWarnings a design bury the log
        warnings.filterwarnings("ignore", message=r"connect\(\) is deprecated", category=FutureWarning)
        return control.augw(g, w1, w2, w3)


def check_well_posed(P, nmeas: int = 1, ncon: int = 1, tol: float = 1e-9) -> list[str]:
    """Problems SB10AD would choke on (empty list: well posed).

    D12 full column rank, D21 full row rank (relative to the size of D), no poles of P on the
    imaginary axis (they cannot be stabilised by the weights' structure and make SB10AD fail)."""
    D = np.asarray(P.D, float)
    A = np.asarray(P.A, float)
    p2, m2 = nmeas, ncon
    D12 = D[:-p2, -m2:]
    D21 = D[-p2:, :-m2]
    scale = max(1.0, np.abs(D).max())
    problems = []
    s12 = np.linalg.svd(D12, compute_uv=False)
    if s12.size < m2 or s12.min() <= tol * scale:
        problems.append(f"D12 rank deficient (sigma_min {s12.min() if s12.size else 0:.3g})")
    s21 = np.linalg.svd(D21, compute_uv=False)
    if s21.size < p2 or s21.min() <= tol * scale:
        problems.append(f"D21 rank deficient (sigma_min {s21.min() if s21.size else 0:.3g})")
    if A.size:
        ev = np.linalg.eigvals(A)
        on_axis = np.abs(ev.real) <= 1e-9 * np.maximum(1.0, np.abs(ev))
        if np.any(on_axis):
            problems.append(f"{int(on_axis.sum())} pole(s) on the imaginary axis")
    return problems


def _shift_axis_poles(S: Ss, shift: float) -> tuple[Ss, int]:
    """Move poles on the imaginary axis (e.g. an integrator) to Re = -shift (modal shift)."""
    ev, V = np.linalg.eig(S.A)
    on = np.abs(ev.real) <= 1e-9 * np.maximum(1.0, np.abs(ev))
    if not np.any(on):
        return S, 0
    ev2 = np.where(on, ev - shift, ev)
    A2 = np.real(V @ np.diag(ev2) @ np.linalg.inv(V))
    return Ss(A2, S.B, S.C, S.D, S.dt), int(on.sum())


GAMMA_BACKOFF = 0.002
"""The controller kept is SB10AD's central controller at (1 + GAMMA_BACKOFF) times the optimal gamma,
not the one at the optimum's estimate (within sqrt(eps) of it).  At the optimum the Riccati
solutions are singular, so the near-optimal controller is ill-conditioned in the data: an FRF
multiplied by 1 + 1e-9 x noise gave K_fb 0.2-0.3 % apart and condition (8) peaks differing in the
3rd digit (D 0.99887 against 0.99603).  0.2 % above the optimum the central controller is a
continuous function of the plant and the weights (docs/numerics.md, tests/test_continuity.py); on
the default FRF the bisection's verdicts and so Table I are those of the optimal controller
(1 % costs D-F one bisection bracket, 1.1-1.6 % of 1/tau)."""


def _worker(conn, A, B, C, D, nmeas, ncon, backoff=0.0):
    try:
        P = control.ss(A, B, C, D)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            K, _, gam, _ = control.hinfsyn(P, nmeas, ncon)
            if backoff > 0:
                from slycot import sb10ad
                n, m, p_ = np.size(A, 0), np.size(B, 1), np.size(C, 0)
                out = sb10ad(n, m, p_, ncon, nmeas, (1.0 + backoff) * gam, A, B, C, D, job=4)
                K = control.ss(out[1], out[2], out[3], out[4])
        notes = [f"{w.category.__name__}: {' '.join(str(w.message).split())}" for w in caught]
        conn.send(("ok", np.asarray(K.A), np.asarray(K.B), np.asarray(K.C), np.asarray(K.D),
                   float(gam), notes))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent as one line
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _context():
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


def hinfsyn_bounded(P, nmeas: int = 1, ncon: int = 1, timeout_s: float = 30.0,
                    backoff: float = GAMMA_BACKOFF):
    """control.hinfsyn(P) in a worker process; killed and SynthesisError after timeout_s.

    Returns (K, gamma_opt): K the central controller at (1 + backoff) gamma_opt (GAMMA_BACKOFF)."""
    ctx = _context()
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_worker, daemon=True,
                       args=(child, np.asarray(P.A), np.asarray(P.B), np.asarray(P.C),
                             np.asarray(P.D), nmeas, ncon, float(backoff)))
    proc.start()
    child.close()
    try:
        if not parent.poll(timeout_s):
            raise SynthesisError(f"H-infinity synthesis exceeded {timeout_s:g} s and was killed")
        try:
            msg = parent.recv()
        except EOFError:
            raise SynthesisError("H-infinity worker died without a result") from None
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(5)
        parent.close()
    if msg[0] != "ok":
        raise SynthesisError(f"H-infinity synthesis failed: {msg[1]}")
    _, A, B, C, D, gam, notes = msg
    for note in notes:                       # Slycot's warnings: one line each
        print(f"hinfsyn: {note}", file=sys.stderr, flush=True)
    return Ss(A, B, C, D, None), gam


def mixsyn_bounded(G: Ss, W1: Ss, W3: Ss | None, W2: Ss | None = None, *, timeout_s: float = 30.0,
                   regularise: bool = True, w2_eps: float = 1e-3,
                   axis_shift: float = 1e-6, gamma_backoff: float = GAMMA_BACKOFF) -> Synthesis:
    """min_K || [W1 S; W2 K S; W3 T] ||_inf with checks, explicit regularisation and a timeout.

    regularise=True: D12 rank deficiency -> add W2 = w2_eps (constant control weight);
    plant poles on the imaginary axis -> shifted to Re = -axis_shift.  Each change is reported in
    Synthesis.regularisation.  regularise=False passes the problem to SLICOT unchanged (used to
    test the timeout on ill-posed problems)."""
    t0 = time.perf_counter()
    reg: dict = {}
    if regularise:
        G2, n_shift = _shift_axis_poles(G, axis_shift)
        if n_shift:
            reg["axis_pole_shift"] = {"count": n_shift, "shift": axis_shift}
            G = G2
    P = _generalised_plant(G, W1, W3, W2)
    problems = check_well_posed(P)
    if problems and not regularise:
        reg["unregularised_problems"] = problems
    if problems and regularise:
        if any(p.startswith("D12") for p in problems) and W2 is None:
            W2 = Ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[w2_eps]]))
            reg["control_weight_w2"] = w2_eps
            P = _generalised_plant(G, W1, W3, W2)
        problems = check_well_posed(P)
        if problems:
            raise SynthesisError("ill-posed H-infinity problem after regularisation: "
                                 + "; ".join(problems))
    K, gam = hinfsyn_bounded(P, 1, 1, timeout_s, gamma_backoff)
    if not np.isfinite(gam) or K.order and not np.all(np.isfinite(K.A)):
        raise SynthesisError("H-infinity synthesis returned non-finite results")
    return Synthesis(K, gam, reg, time.perf_counter() - t0)


# ------------------------------------------------------------------ analysis

def loop_responses(G: Ss, K: Ss, x: np.ndarray):
    """S and T of the negative-feedback loop at points x (same plane for G and K)."""
    L = G.freqresp(x) * K.freqresp(x)
    S = 1.0 / (1.0 + L)
    return S, L * S


def rp_curve(G: Ss, K: Ss, Wp: Ss, Wr: Ss, nu: np.ndarray) -> np.ndarray:
    """|W_p S_o| + |W_r T_o| (condition 8) at w-plane frequencies nu (rad/s)."""
    x = 1j * np.asarray(nu, float)
    S, T = loop_responses(G, K, x)
    return np.abs(Wp.freqresp(x) * S) + np.abs(Wr.freqresp(x) * T)


def default_nu_grid(T: float = T_S, n: int = 1500) -> np.ndarray:
    """Dense w-plane grid: physical 1e-4 rad/s up to 0.9999 of Nyquist (nu ~ 2.5e7)."""
    omega = np.logspace(-4, np.log10(0.9999 * np.pi / T), n)
    return nu_of_omega(omega, T)


def rp_peak(G: Ss, K: Ss, Wp: Ss, Wr: Ss, nu: np.ndarray | None = None) -> tuple[float, float]:
    """sup over nu of condition (8) and the physical frequency (rad/s) of the peak.

    Dense log grid over the whole physical band, then a local refinement around the maximum."""
    nu = default_nu_grid() if nu is None else nu
    v = rp_curve(G, K, Wp, Wr, nu)
    k = int(np.argmax(v))
    lo, hi = nu[max(k - 1, 0)], nu[min(k + 1, nu.size - 1)]
    fine = np.geomspace(lo, hi, 60)
    vf = rp_curve(G, K, Wp, Wr, fine)
    j = int(np.argmax(vf))
    if vf[j] > v[k]:
        return float(vf[j]), float(omega_of_nu(fine[j]))
    return float(v[k]), float(omega_of_nu(nu[k]))


def closed_loop_poles_z(Gz: Ss, Kz: Ss) -> np.ndarray:
    """Poles of the discrete negative-feedback loop of Gz and Kz (both with the same dt)."""
    cl = control.feedback(Gz.to_control() * Kz.to_control(), 1)
    return np.asarray(control.poles(cl))


def is_stable_z(Gz: Ss, Kz: Ss, margin: float = 1e-9) -> tuple[bool, float]:
    p = closed_loop_poles_z(Gz, Kz)
    r = float(np.max(np.abs(p))) if p.size else 0.0
    return r < 1 - margin, r


# ------------------------------------------------------------------ limit design (Table I)

@dataclass(frozen=True)
class Attempt:
    """One synthesis at one break frequency: what condition (8) and stability gave."""

    break_rad_s: float
    ok: bool
    rp_peak: float
    rp_peak_omega: float
    gamma: float
    stable: bool
    reason: str = ""


@dataclass(frozen=True)
class LimitDesign:
    break_rad_s: float        # largest 1/tau found with condition (8) met
    synthesis: Synthesis      # full-order w-plane controller at that break frequency
    K_w: Ss                   # controller kept (possibly reduced), w-plane
    K_z: Ss                   # the same, exactly mapped to z
    rp_peak: float            # condition (8) of the kept controller
    rp_peak_omega: float      # physical rad/s of the peak
    order_full: int
    order_kept: int
    reduction: str
    cl_spectral_radius: float
    attempts: tuple[Attempt, ...]
    elapsed_s: float


def mixed_norm(G: Ss, K: Ss, Wp: Ss, Wr: Ss, nu=None) -> float:
    """Achieved value of (13) on the dense grid (checks what SLICOT claims)."""
    nu = default_nu_grid() if nu is None else nu
    x = 1j * nu
    S, T = loop_responses(G, K, x)
    return float(np.max(np.hypot(np.abs(Wp.freqresp(x) * S), np.abs(Wr.freqresp(x) * T))))


K_WU = 0.03
"""Control-effort weight W_u on K S in every synthesis (min || [W_p S; W_u K S; W_r T] ||).

Not in the paper's eq. (13), and needed on this plant: near Nyquist |P_o| is about 1e-4, so
|W_r T_o| does not restrain K and the unweighted optimum has |K| of 80-90 dB there; on the rig
that gain turns the encoder's 3 um noise into a command that saturates at the DAC limit.
W_u = 0.03 caps |K S| near 33 (30 dB) where it binds and costs nothing where |K S| ~ 1/|P_o| ~ 1.
It also makes D12 full rank, so no other regularisation is needed.  The break-frequency limit is
still judged by the paper's condition (8), which does not contain W_u."""

RETRY_W2 = (0.5 * K_WU, 2 * K_WU)
"""Control weights tried, in turn, when SB10AD returns a controller that misses its own gamma
or does not stabilise (seen occasionally near the limit: the gamma iteration is ill-conditioned
there)."""


def _evaluate(Gw: Ss, Gz: Ss, Wr: Ss, b: float, timeout_s: float):
    Wp = perf_weight(b)
    syn, note = None, ""
    for w2 in (K_WU,) + RETRY_W2:
        W2 = Ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[w2]]))
        try:
            cand = mixsyn_bounded(Gw, Wp, Wr, W2, timeout_s=timeout_s)
        except SynthesisError as exc:
            note = str(exc)
            continue
        achieved = mixed_norm(Gw, cand.K, Wp, Wr)
        if achieved <= 1.01 * (1 + GAMMA_BACKOFF) * cand.gamma + 1e-9 and is_stable_z(Gz, w_to_z(cand.K))[0]:
            cand = Synthesis(cand.K, cand.gamma,
                             {**cand.regularisation, "control_weight_w2": w2,
                              **({"retried_with_w2": w2} if w2 != K_WU else {})},
                             cand.elapsed_s)
            syn = cand
            break
        note = f"SLICOT controller missed its gamma ({achieved:.4g} > {cand.gamma:.4g}) or unstable"
    if syn is None:
        return Attempt(b, False, np.inf, np.nan, np.nan, False, note), None
    pk, om = rp_peak(Gw, syn.K, Wp, Wr)
    stable, _ = is_stable_z(Gz, w_to_z(syn.K))
    ok = bool(stable and pk < 1.0)
    reason = "" if ok else ("closed loop unstable" if not stable else f"condition (8) peak {pk:.4f}")
    return Attempt(b, ok, pk, om, syn.gamma, stable, reason), syn


DIPOLE_REL_TOL = 0.15


def cancel_dipoles(K: Ss, rel_tol: float = DIPOLE_REL_TOL) -> tuple[Ss, int]:
    """K with its nearly cancelling real pole-zero pairs removed (w-plane).

    Why: the synthesis leaves slow dipoles next to the integrator-like pole of W_p (1/tau is
    0.1 rad/s); balanced truncation keeps them, and a closed-loop zero that close to z = 1 makes
    the repetitive plug-in learn the cam's low harmonics at a crawl.  A pair (z, p) is removed if
    |z - p| < rel_tol |p|; the high-frequency gain is unchanged.  Returns (K', pairs removed);
    the caller keeps K' only if condition (8) and stability still hold."""
    sys = K.to_control()
    zeros = list(np.atleast_1d(control.zeros(sys)))
    poles = list(np.atleast_1d(control.poles(sys)))
    removed = 0
    for p in sorted((x for x in poles if abs(x.imag) < 1e-9 and x.real < 0), key=lambda x: -x.real):
        real_z = [z for z in zeros if abs(z.imag) < 1e-9 and np.isfinite(z)]
        if not real_z:
            break
        z = min(real_z, key=lambda x: abs(x - p))
        if abs(z - p) < rel_tol * abs(p):
            zeros.remove(z)
            poles.remove(p)
            removed += 1
    if not removed:
        return K, 0
    tf = control.tf(sys)
    num0, den0 = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    k = float(num0[np.flatnonzero(np.abs(num0) > 1e-14 * np.max(np.abs(num0)))[0]] / den0[0])
    num = np.real(k * np.poly(zeros)) if zeros else np.array([k])
    den = np.real(np.poly(poles))
    return tf_to_ss(num, den), removed


def reduce_controller(Gw: Ss, Gz: Ss, K: Ss, Wp: Ss, Wr: Ss, limit: float = 1.0):
    """Lowest-order balanced truncation of K that keeps condition (8) < limit and stability.

    Returns (K_kept, rp_peak, omega, description); K itself if no reduction qualifies."""
    pk0, om0 = rp_peak(Gw, K, Wp, Wr)
    n = K.order
    try:
        kc = control.minreal(K.to_control(), tol=1e-9, verbose=False)
        cands = [(Ss.of(kc), "minreal (cancelling pole-zero pairs)")] if kc.nstates < n else []
    except Exception:  # noqa: BLE001 - reduction is optional; full order is always valid
        cands = []
    bases = [(K, "")]
    Kd, n_dip = cancel_dipoles(K)
    if n_dip:
        cands.append((Kd, f"{n_dip} near pole-zero pair(s) cancelled"))
        bases.append((Kd, f"{n_dip} near pole-zero pair(s) cancelled, then "))
    for base, prefix in bases:
        for r in range(1, base.order):
            try:
                cands.append((Ss.of(control.balred(base.to_control(), r, method="truncate")),
                              f"{prefix}balanced truncation {base.order} -> {r}"))
            except Exception:  # noqa: BLE001
                continue
    for Kr, how in sorted(cands, key=lambda c: c[0].order):
        pk, om = rp_peak(Gw, Kr, Wp, Wr)
        if pk < limit and is_stable_z(Gz, w_to_z(Kr))[0]:
            return Kr, pk, om, f"{how}; condition (8) {pk0:.4f} -> {pk:.4f}"
    return K, pk0, om0, "none (no reduced order kept condition (8) and stability)"


def design_limit(Gs: Ss, Wr_num, Wr_den, *, b_start: float = 0.1, rel_tol: float = 0.01,
                 b_min: float = 1e-4, b_max: float = 1e3, timeout_s: float = 30.0,
                 log=None) -> LimitDesign:
    """Largest break frequency 1/tau of W_p (eq. 15) meeting condition (8), by bracketing and
    log-bisection; assumes feasibility is monotone in 1/tau (a larger weight is never easier).

    Gs: laser-output continuous plant; W_r mapped to the w-plane with unchanged coefficients."""
    t0 = time.perf_counter()
    Gz = zoh(Gs)
    Gw = z_to_w(Gz)
    Wr = tf_to_ss(Wr_num, Wr_den)
    attempts: list[Attempt] = []
    best: tuple[float, Synthesis] | None = None

    def run(b):
        nonlocal best
        att, syn = _evaluate(Gw, Gz, Wr, b, timeout_s)
        attempts.append(att)
        if log:
            log(f"1/tau = {b:.5g} rad/s: " + ("ok" if att.ok else "fails") +
                f" (rp {att.rp_peak:.4f}{', ' + att.reason if att.reason and not att.ok else ''})")
        if att.ok and (best is None or b > best[0]):
            best = (b, syn)
        return att.ok

    lo = hi = None
    b = b_start
    if run(b):
        lo = b
        while hi is None:
            b *= 2
            if b > b_max:
                raise SynthesisError(f"condition (8) still met at 1/tau = {b_max:g} rad/s")
            if run(b):
                lo = b
            else:
                hi = b
    else:
        hi = b
        while lo is None:
            b /= 2
            if b < b_min:
                raise SynthesisError(f"no break frequency >= {b_min:g} rad/s meets condition (8)")
            if run(b):
                lo = b
            else:
                hi = b
    while hi / lo > 1 + rel_tol:
        mid = np.sqrt(lo * hi)
        if run(mid):
            lo = mid
        else:
            hi = mid
    b_lim, syn = best
    Wp = perf_weight(b_lim)
    K_kept, pk, om, how = reduce_controller(Gw, Gz, syn.K, Wp, Wr)
    K_z = w_to_z(K_kept)
    stable, radius = is_stable_z(Gz, K_z)
    if not stable or not pk < 1.0:
        raise SynthesisError(f"kept controller fails its checks (stable {stable}, rp {pk:.4f})")
    return LimitDesign(b_lim, syn, K_kept, K_z, pk, om, syn.K.order, K_kept.order, how, radius,
                       tuple(attempts), time.perf_counter() - t0)


def condition_11(Gz: Ss, Kz: Ss, break_rad_s: float, freqs_hz, deviation) -> tuple[float, float]:
    """sup over the measured frequencies of |W_p S| (condition 11) for one measured response.

    Approximation (documented): the sampled-data loop sees the ZOH equivalent of the measured
    plant, taken as (1 + M_i(jw)) P_o,zoh(e^{jwT}) with the measured multiplicative deviation
    1 + M_i = P_i / P_fit (both including the LVDT, so it cancels) and the exact ZOH of the
    fitted model; aliasing of the deviation itself is neglected.  Returns (peak, freq_hz)."""
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    z = np.exp(1j * w * Gz.dt)
    L = np.asarray(deviation, complex) * Gz.freqresp(z) * Kz.freqresp(z)
    v = np.abs(perf_weight(break_rad_s).freqresp(1j * nu_of_omega(w, Gz.dt)) / (1 + L))
    k = int(np.argmax(v))
    return float(v[k]), float(freqs_hz[k])

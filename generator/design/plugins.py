"""Plug-in design for one controller of the suite: repetitive (eqs. 16-18) and ZPETC (19-20).

Inputs are what the suite holds: K_fb(z) and the nominal ZOH plant P_o(z) (descending powers of
z), and the uncertainty weight W_r(s).  The repetitive controller is designed on the nominal closed
loop T_o = P_o K_fb / (1 + P_o K_fb) in the general form of eq. (17) (acceptable zeros of B_cl
cancelled, see repetitive.design(split=True)); Q is the mildest zero-phase low-pass, with the
largest learning gain k_r, that keeps the repetitive loop robustly stable: against each measured
plant of the range (and the small-signal plant below the smallest sweep) inside the measured band,
and against the closed-loop bound M_cl that W_r implies beyond it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.core.errors import NumericalError

from . import repetitive, zpetc
from .zpoly import desc_to_asc

N_GRID = 2048


class PluginDesignError(NumericalError, ValueError):
    """No plug-in can be designed for this feedback loop: one line, exit status 1 (a ValueError,
    as python-control's synthesis errors are, so callers that catch ValueError still do)."""


def closed_loop(p_num, p_den, k_num, k_den):
    """T_o = P K / (1 + P K) as descending-z (num, den)."""
    n = np.polymul(p_num, k_num)
    d = np.polyadd(np.polymul(p_den, k_den), n)
    return n, d


def freq_response_z(num, den, omega):
    z = np.exp(1j * np.asarray(omega))
    return np.polyval(num, z) / np.polyval(den, z)


@dataclass(frozen=True)
class PluginDesign:
    rc: repetitive.RepetitiveDesign
    q_name: str
    q_margin: float
    ff: zpetc.ZpetcDesign
    m_cl_peak: float
    # the learning-gain rule's figures: per robustly stable k_r of the chosen Q, the predicted
    # (total, repeatable, non-repeating) RMS error in m (predicted_error_rms); () under the old rule
    k_r_ranking: tuple = ()

    def to_json(self) -> dict:
        return {
            "rc": {"n": self.rc.n, "d": self.rc.d, "k_r": self.rc.k_r,
                   "q_taps": self.rc.q_taps.tolist(), "q_name": self.q_name, "q_margin": self.q_margin,
                   "m_taps": self.rc.m_taps.tolist(), "m_lead": self.rc.m_lead,
                   "b_plus": self.rc.b_plus.tolist(), "b_norm": self.rc.b_norm,
                   "b_cl": self.rc.b_cl.tolist(), "a_cl": self.rc.a_cl.tolist(),
                   "m_cl_peak": self.m_cl_peak,
                   **({"k_r_rule": {"rule": "least predicted error", "candidates": [
                       {"k_r": g, "level": lv, "predicted_rms_m": tot, "repeatable_rms_m": rep,
                        "non_repeating_rms_m": nr} for g, lv, tot, rep, nr in self.k_r_ranking]}}
                      if self.k_r_ranking else {})},
            "ff": {"d": self.ff.d, "num": self.ff.num.tolist(), "preview": self.ff.preview,
                   "b_a": self.ff.b_a.tolist(), "b_u": self.ff.b_u.tolist(),
                   "a": self.ff.a.tolist(), "b": self.ff.b.tolist()},
        }


def open_loop_bound(omega, wr_num, wr_den, dt: float, m_freqs_hz=None, m_values=None) -> np.ndarray:
    """|M(theta)| on the discrete grid (rad/sample) for the closed-loop bound of condition (18).

    Inside the measured band: the range's uncertainty M(w) itself (eq. 18 asks for M_cl "from the
    open-loop bound M(w)"), interpolated in log frequency at the physical frequency theta / T.
    Beyond it (500 Hz to Nyquist, no data): the design's weight W_r, mapped directly s -> w as in
    the design (Sec. III), i.e. |W_r(j nu)| at nu = (2/T) tan(theta / 2); there the suite's
    certificate |W_r T_o| < 1 keeps M_cl finite.  W_r is a second-order envelope and overstates M
    by 2-3x between 100 and 500 Hz, which would forbid learning the cam's upper harmonics for no
    measured reason.
    """
    nu = 2.0 / dt * np.tan(np.minimum(omega, np.pi * (1 - 1e-9)) / 2.0)
    bound = np.abs(np.polyval(wr_num, 1j * nu) / np.polyval(wr_den, 1j * nu))
    if m_freqs_hz is not None and m_values is not None:
        f = np.asarray(m_freqs_hz, float)
        w_hz = omega / (2 * np.pi * dt)
        inside = w_hz <= f[-1]
        bound[inside] = np.interp(np.log(np.maximum(w_hz[inside], f[0])), np.log(f),
                                  np.asarray(m_values, float))
    return bound


def measured_deviation_on_grid(omega, dt: float, freqs_hz, deltas):
    """delta_i = P_i / P_o - 1 of each measured response, interpolated (real and imaginary parts,
    log frequency) onto the grid omega (rad/sample); NaN outside the measured band."""
    f = np.asarray(freqs_hz, float)
    d = np.atleast_2d(np.asarray(deltas, complex))
    if d.shape[1] != f.size:
        raise ValueError(f"deviations have {d.shape[1]} frequencies, the grid {f.size}")
    w_hz = np.asarray(omega, float) / (2 * np.pi * dt)
    out = np.full((d.shape[0], w_hz.size), np.nan + 0j)
    inside = (w_hz >= f[0]) & (w_hz <= f[-1])
    lw = np.log(w_hz[inside])
    for i, row in enumerate(d):
        out[i, inside] = np.interp(lw, np.log(f), row.real) + 1j * np.interp(lw, np.log(f), row.imag)
    return out


def design_plugins(p_num, p_den, k_num, k_den, wr_num, wr_den, dt: float, n_per_rev: int,
                   k_r: float = 1.0, m_freqs_hz=None, m_values=None, deltas=None,
                   noise: "NoiseRecord | None" = None, cam_amp_m: float | None = None,
                   k_r_rule: str = "predicted") -> PluginDesign:
    """Repetitive and feedforward plug-ins for one feedback design.

    deltas (one row per measured response of the range, P_i / P_o - 1 at m_freqs_hz): when given,
    Q is checked against each measured plant inside the measured band (robust_rc_level_measured)
    and against the W_r bound only beyond it; without them, against the bound everywhere.

    noise (the non-repeating output error the sweeps measured, measured_error.output_noise) and
    cam_amp_m (the largest cam half-lift the range serves): with both and k_r_rule "predicted",
    the learning gain is the robustly stable candidate with the least predicted error
    (predicted_error_rms); otherwise, or with k_r_rule "largest", the largest robustly stable one.
    """
    t_num, t_den = closed_loop(p_num, p_den, k_num, k_den)
    if np.any(np.abs(np.roots(t_den)) >= 1.0):
        raise PluginDesignError("K_fb does not stabilise the nominal plant: no plug-in can be designed")
    d, b_cl, a_cl = desc_to_asc(t_num, t_den)
    omega = np.linspace(0.0, np.pi, N_GRID)
    t_o = freq_response_z(t_num, t_den, omega)
    s_o = 1.0 - t_o
    w_r = open_loop_bound(omega, wr_num, wr_den, dt, m_freqs_hz, m_values)
    m_cl = repetitive.closed_loop_bound(w_r, s_o, t_o)
    dev = None
    if deltas is not None:
        if m_freqs_hz is None:
            raise ValueError("measured deviations need their frequencies (m_freqs_hz)")
        dev = measured_deviation_on_grid(omega, dt, m_freqs_hz, deltas)
    if k_r_rule not in K_R_RULES:
        raise ValueError(f"k_r rule {k_r_rule!r}: expected one of {', '.join(K_R_RULES)}")
    ff = zpetc.from_discrete_tf(p_num, p_den, slow_real_max=ZPETC_SLOW_REAL_MAX)
    rank = None
    if k_r_rule == "predicted" and noise is not None and cam_amp_m is not None:
        def rank(des):
            return predicted_error_rms(des, ff, noise, cam_amp_m, dt)
    rc, q_name, level, ranked = choose_robust_q(b_cl, a_cl, d, n_per_rev, k_r, omega, m_cl, dt, dev, rank=rank)
    return PluginDesign(rc, q_name, 1.0 - level, ff, float(np.max(m_cl[np.isfinite(m_cl)])), ranked)


def plugins_for_n(entry: dict, n_per_rev) -> dict:
    """The one rule for a controller's plug-ins at N samples a revolution, used by `generate`,
    the emulator and the reference controllers alike: the suite's stored design, with its period
    set to N; only an entry without stored plug-ins has them designed now (design_plugins, from
    the nominal ZOH plant, K_fb, W_r and, when the entry has it, the range's M(w)).  Returned in
    the suite's JSON form.  N may be fractional (a master speed whose revolution is not a whole
    number of ticks: the memory interpolates, RepetitiveController).

    Why the stored design serves every N: M, Q and k_r of eq. (17) do not depend on N, and the
    suite chose Q against each *measured* plant (robust_rc_level_measured, which needs the FRF
    the suite does not keep).  Its small-gain level max_w |Q (1 - M T_i)| < 1 bounds the memory
    loop 1 + Q (M T - 1) z^-N for every N at once (the delay has unit gain), so the condition
    (18) checked at N = 200 holds at any master speed with N > lead (docs/camming.md).  A design
    made afresh at another N without the measured plants falls back to the W_r disc bound and
    picks a much milder Q (sharp-200Hz for F instead of sharp-450Hz): the cam's harmonics above
    200 Hz were no longer learned, which made F five times worse at 500 r/min than at 600.

    An entry designed now has no FRF, hence no measured noise: its k_r is the largest robustly
    stable one (the former rule).  Raises KeyError when the entry has neither plug-ins nor the
    records to design them."""
    stored = entry.get("plugins")
    if isinstance(stored, dict) and isinstance(stored.get("rc"), dict):
        if stored["rc"].get("n") == n_per_rev:
            return stored
        lead = int(stored["rc"]["m_lead"]) + (len(stored["rc"]["q_taps"]) - 1) // 2
        if not n_per_rev > lead:
            raise PluginDesignError(f"period N={n_per_rev:g} samples must exceed the repetitive "
                                    f"plug-in's advance d + m + q = {lead} (master too fast)")
        n_out = int(n_per_rev) if float(n_per_rev).is_integer() else float(n_per_rev)
        return {**stored, "rc": {**stored["rc"], "n": n_out}}
    pz = entry["nominal_plant"]["discrete"]
    k = entry["kfb_z"]
    wr = entry["wr"]
    unc = entry.get("uncertainty") or {}
    des = design_plugins(pz["num"], pz["den"], k["num"], k["den"], wr["num"], wr["den"], k["dt"], int(n_per_rev),
                         m_freqs_hz=unc.get("freqs_hz") or None, m_values=unc.get("m_fit") or None)
    return des.to_json()


# Slow real plant zeros (the spool null's zero of fitting.fit_nominal: s = -2 pi 10-20 Hz, z =
# 0.94-0.97) are cancelled by the feedforward, not mirrored: the inverse is a first-order recursion
# with the same time constant, and mirroring one at z = 0.96 would make the ZPETC gain error
# |B^u|^2 / B^u(1)^2 reach (1.96 / 0.04)^2 = 2400 at Nyquist.
ZPETC_SLOW_REAL_MAX = 0.99

# Learning gains tried for each Q.  The paper's M (b = (sum |b_i|)^2) is k_r = 1; we start at 0.5.
# At steady state the repeatable error is learned whatever k_r where Q = 1 (tracking runs until
# steady state, sim.steady), but the memory loop also amplifies the non-repeating error (pump
# ripple, noise): with M T_o = k_r its power gain is 2 / (2 - k_r), 3 dB at k_r = 1, 1.2 dB at 0.5
# and 0.58 dB at 0.25, at the price of a learning time that grows as 1 / k_r.  Which robustly
# stable gain is used is the rule below (predicted_error_rms: the least predicted error at steady
# state, from the sweeps' measured non-repeating error and the cam); k_r_rule "largest" is the
# former rule, the largest robustly stable gain.  A smaller k_r also shrinks |M T_o| where the
# loop's uncertainty is large, so a wider-band Q can stay robustly stable.
K_R_CANDIDATES = (0.5, 0.35, 0.25)


def _level_profile(omega, des, m_cl, dev) -> np.ndarray:
    """Robust-stability level of one candidate at each frequency: per measured plant where
    measured, the W_r bound elsewhere."""
    lv = repetitive.robust_rc_profile(omega, des, m_cl)
    if dev is not None:
        inside = np.all(np.isfinite(dev), axis=0)
        lv[inside] = repetitive.robust_rc_profile_measured(np.asarray(omega)[inside], des, dev[:, inside])
    return lv


def choose_robust_q(b_cl, a_cl, d, n, k_r, omega, m_cl, dt, dev=None, rank=None):
    """Mildest zero-phase Q for which the repetitive loop is robustly stable, and its learning gain.

    The criterion is max |Q| (|1 - M T_o| + |M T_o| M_cl) < 1 (repetitive.robust_rc_level): the
    small-gain condition of which the paper's (18), Q < 1 / M_cl, is the special case M T_o = 1.
    It matters where B_cl rolls off: there M T_o is small and the memory loop cannot be destabilised
    by the feedback loop's uncertainty, so learning may go on above the frequency where M_cl > 1.
    With measured deviations (dev), M_cl inside the measured band is each measured plant's own
    closed-loop deviation, not the worst phase of the disc |Delta| <= M (see
    repetitive.robust_rc_level_measured); beyond the band only the W_r bound is known.

    Q is the first candidate for which some k_r of K_R_CANDIDATES passes (the same Q whatever the
    gain rule).  Without rank, its largest passing k_r; with rank (design -> (total, repeatable,
    non-repeating) predicted RMS error), the passing k_r of least predicted total (the first, i.e.
    the largest, on a tie).  Returns (design, Q name, level, ranking): ranking is one
    (k_r, level, total, repeatable, non-repeating) per passing k_r under rank, else ().
    """
    best = None
    gains = [g for g in K_R_CANDIDATES if g <= k_r] or [k_r]
    for name, taps in repetitive.Q_CANDIDATES:
        passing = []
        for g in gains:
            des = repetitive.design(b_cl, a_cl, d, n, q_taps=taps, k_r=g, split=True)
            profile = _level_profile(omega, des, m_cl, dev)
            level = float(np.max(profile))
            if level < 1.0:
                passing.append((g, des, level))
                if rank is None:
                    break
        if passing:
            ranking = ()
            if rank is not None:
                ranking = tuple((g, lv, *map(float, rank(des))) for g, des, lv in passing)
                i = min(range(len(passing)), key=lambda j: ranking[j][2])
            else:
                i = 0
            g, des, level = passing[i]
            return des, name if g == 1.0 else f"{name}, k_r {g:g}", level, ranking
        if best is None or level < best[1]:
            best = (name, level, profile)
    f_hz = np.asarray(omega, float)[int(np.argmax(best[2]))] / (2 * np.pi * dt)
    raise PluginDesignError(f"no zero-phase Q makes the repetitive loop robustly stable (best {best[0]}: "
                     f"level {best[1]:.3g} at {f_hz:.0f} Hz, needs < 1); the feedback design leaves "
                     "too little margin")


# --- the learning-gain rule ------------------------------------------------------------------------
# What a smaller k_r buys and costs, at steady state (Table III's figures are taken there, sim.steady):
#   * the cam's repeatable error left after learning, harmonic k of the cam at w_k = 2 pi k / N:
#     eq. (21) with z^-N = 1, S_o (1 - P_o K_ff) (1 - Q) / (1 + Q (M T_o - 1)): where Q < 1 inside
#     the cam's harmonics, (1 - Q) / (1 - Q + Q k_r) grows as k_r falls;
#   * the non-repeating error (the pump's ripple, the LVDT noise: what the sweeps' standard errors
#     measure, measured_error.output_noise) through the memory loop: S_o (1 - Q z^-N) / (1 + Q (M T_o
#     - 1) z^-N) at frequencies that are not harmonics.  Its gain over S_o depends on the phase of
#     z^-N there, i.e. on where a line falls between two cam harmonics, which moves with the speed
#     (the 225 Hz ripple is the cam's 22.5th harmonic, the worst phase, only at 600 r/min); taken at
#     its worst phase, the gain max_phi |1 - Q e^(i phi)| / |1 - Q (1 - M T_o) e^(i phi)| =
#     (1 + Q) / (1 + Q (1 - k_r)) for real Q and M T_o = k_r: 2 / (2 - k_r) at Q = 1, so at every
#     master speed the error is no larger than predicted.  (The mean over phase, the gain of
#     broadband noise, is the same 2 / (2 - k_r) in power at Q = 1.)
# Assumed: the output error adds at the LVDT as the sweeps measured it (open loop, pump and LVDT
# together) and passes the feedback as S_o; the noise beyond the sweeps' last frequency (500 Hz to
# Nyquist) is not counted; the cam is the paper-class lobe (generator.core.cam.synth_cam) scaled to
# the range's largest amplitude, at master speeds spread over the suite's speed range (the mean
# square over them).  Not counted: the learning time, which grows as 1 / k_r (tracking runs until
# steady state), and the plant's deviation from P_o in the repeatable term (the measured plants
# enter only the stability check above).
K_R_RULES = ("predicted", "largest")
RANK_SPEEDS = 14                       # master speeds over master.SPEED_RANGE_RPM (50 r/min apart)
_PHASES = np.linspace(0.0, 2 * np.pi, 256, endpoint=False)


@dataclass(frozen=True)
class NoiseRecord:
    """The non-repeating output error the sweeps measured: one-sided PSD (m^2/Hz) at freqs_hz."""

    freqs_hz: np.ndarray
    psd_m2_hz: np.ndarray


def _cam_harmonics(amp_m: float, n: int = 200) -> np.ndarray:
    """Amplitudes (m) of the cam's harmonics 1..n/2 - 1, the lobe scaled to half-lift amp_m."""
    from generator.core.cam import synth_cam
    x = synth_cam(n)
    c = np.fft.rfft(x) / n
    half = 0.5 * (x.max() - x.min())
    return 2 * np.abs(c[1:n // 2]) * (amp_m / half)


def worst_phase_gain(q, mt) -> np.ndarray:
    """max over phi of |1 - q e^(i phi)| / |1 - q (1 - mt) e^(i phi)| (the memory's gain on
    non-repeating error at its worst phase), per frequency."""
    e = np.exp(1j * _PHASES)[None, :]
    q = np.asarray(q)[:, None]
    b = q * (1 - np.asarray(mt)[:, None])
    return np.max(np.abs(1 - q * e) / np.abs(1 - b * e), axis=1)


def predicted_error_rms(des: repetitive.RepetitiveDesign, ff: zpetc.ZpetcDesign, noise: NoiseRecord,
                        cam_amp_m: float, dt: float = 5e-4) -> tuple[float, float, float]:
    """(total, repeatable, non-repeating) RMS error (m) predicted at steady state for one
    candidate (see the comment above): the mean square over RANK_SPEEDS master speeds."""
    from generator.core.master import SPEED_RANGE_RPM
    amps = _cam_harmonics(cam_amp_m)
    k = np.arange(1, amps.size + 1)
    rep = []
    for rpm in np.linspace(*SPEED_RANGE_RPM, RANK_SPEEDS):
        n = 60.0 / (rpm * dt)
        w = 2 * np.pi * k / n
        ok = w < np.pi
        w, a = w[ok], amps[ok]
        t = des.t_o(w)
        q = des.q(w)
        r = (1 - t) * (1 - ff.tracking_response(w)) * (1 - q) / (1 + q * (des.m(w) * t - 1))
        rep.append(float(np.sum(np.abs(a * r) ** 2) / 2))
    ms_rep = float(np.mean(rep))
    f = np.asarray(noise.freqs_hz, float)
    w = 2 * np.pi * f * dt
    t = des.t_o(w)
    g = worst_phase_gain(des.q(w), des.m(w) * t)
    ms_nr = float(np.trapezoid(np.asarray(noise.psd_m2_hz) * np.abs(1 - t) ** 2 * g ** 2, f))
    return np.sqrt(ms_rep + ms_nr), np.sqrt(ms_rep), np.sqrt(ms_nr)


def s_nom_response(design: PluginDesign, p_num, p_den, k_num, k_den, omega, use_rc=True, use_ff=True):
    """Eq. (21) on a grid: the nominal error transfer of every plug-in combination."""
    t_num, t_den = closed_loop(p_num, p_den, k_num, k_den)
    s_o = 1.0 - freq_response_z(t_num, t_den, omega)
    po_kff = design.ff.tracking_response(omega) if use_ff else None
    if not use_rc:
        return s_o * (1 - (po_kff if po_kff is not None else 0))
    return repetitive.s_nom(omega, design.rc, s_o=s_o, po_kff=po_kff)

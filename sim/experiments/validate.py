"""Closed-loop validation on the rig (paper Sec. IV): step responses and measured sensitivity.

Table II: RMS difference between the normalised step response at each reference amplitude and
the one at the smallest amplitude (0.1 mm), with a verdict of "unstable" when the loop diverges,
hits an end stop, or does not settle (a limit cycle; sim.verdicts.step_verdict).

Figs. 5-6 / Table I column 2: the sensitivity S = e / r measured by swept sine on the reference at
increasing amplitudes (0.15 mm up); the largest amplitude for which ||W_p S|| < 1 (condition 11)
holds at every measured frequency.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from sim.analyzer import fundamental
from generator.reference.blocks import ReferenceController, SosFilter
from sim.experiments.closedloop import run_loop
from sim.rig import Rig
from sim.rigparams import RigParams
from sim.verdicts import step_verdict

STEP_AMPLITUDES_MM = (0.1, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
SENSITIVITY_AMPLITUDES_MM = (0.15, 0.25, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)


@dataclass
class StepResult:
    amplitude_mm: float
    normalised: np.ndarray     # y / A over the window (NaN-padded after a divergence)
    unstable: bool
    reason: str = ""
    saturation: dict | None = None   # share of samples with the rig saturated (sim.verdicts)


def step_response(params: RigParams, sos, amplitude_mm: float, seed: int = 0,
                  duration_s: float = 0.3, lead_s: float = 0.01) -> StepResult:
    """Closed-loop step of the reference by amplitude_mm from rest at null."""
    rig = Rig(params, seed)
    n = int(round(duration_s / rig.dt))
    n0 = int(round(lead_s / rig.dt))
    amp = amplitude_mm * 1e-3
    ref = np.r_[np.zeros(n0), np.full(n, amp)]
    ctrl = ReferenceController(SosFilter(sos))
    rec = run_loop(rig, ctrl, ref, divergence_m=max(5 * amp, 2e-3))
    y = np.full(n, np.nan)
    got = rec.position_m[n0:]
    y[:got.size] = got / amp
    sat = rig.saturation()
    if rec.unstable:
        return StepResult(amplitude_mm, y, True, rec.reason, sat)
    # a test engineer's verdict: settled within a band and a time, no sustained oscillation
    why = step_verdict(got, amp, rig.dt)
    return StepResult(amplitude_mm, y, bool(why), why, sat)


def step_rms_differences(results: list[StepResult], dt: float, window_s: float = 0.1) -> dict[float, float | None]:
    """Table II rows from step responses sorted by amplitude: RMS difference of each normalised
    response to the first (smallest) one over the first window_s (None = unstable)."""
    base = results[0]
    n = int(round(window_s / dt))
    return {r.amplitude_mm: None if base.unstable or r.unstable else float(
        np.sqrt(np.mean((r.normalised[:n] - base.normalised[:n]) ** 2))) for r in results[1:]}


def step_table(params: RigParams, sos, amplitudes_mm=STEP_AMPLITUDES_MM, seed: int = 0,
               window_s: float = 0.1) -> dict[float, float | None]:
    """Table II row set for one controller (steps at every amplitude, then the RMS differences)."""
    results = [step_response(params, sos, a, seed) for a in sorted(amplitudes_mm)]
    return step_rms_differences(results, params.dt, window_s)


SWEEP_ENGINES = ("c", "python")


def sensitivity_sweep(params: RigParams, sos, amplitude_mm: float, freqs_hz: np.ndarray,
                      seed: int = 0, settle_periods: float = 2.0, measure_periods: int = 2,
                      min_s: float = 0.05, engine: str = "c") -> tuple[np.ndarray, np.ndarray, bool]:
    """Measured S(jw) = e / r at each frequency (reference sine of amplitude_mm); the rig keeps
    running from one frequency to the next, as the analyzer's sweep does.  Returns (freqs, S,
    unstable).

    engine "python" runs the loop tick by tick here, through the reference controller
    (generator.reference.blocks); "c" runs the same operations in the same order in the rig's
    library (Rig.sos_loop, hc_rig_sos_loop), bit for bit the same (tests/test_validate_c.py) and
    about 3x faster (0.75 -> 0.25 s of CPU a sweep; the rig's own period is what is left): the
    validation of a suite (11 amplitudes x 40 frequencies x 6 controllers, about 3.8 M ticks)."""
    if engine not in SWEEP_ENGINES:
        raise ValueError(f"engine {engine!r}: expected one of {', '.join(SWEEP_ENGINES)}")
    rig = Rig(params, seed)
    ctrl = ReferenceController(SosFilter(sos))
    dt = rig.dt
    if engine == "c":
        rows = ctrl.feedback.sos[:, [0, 1, 2, 4, 5]]            # {b0, b1, b2, a1, a2}, a0 = 1
        z = np.zeros(2 * rows.shape[0])
    amp = amplitude_mm * 1e-3
    out = np.full(freqs_hz.size, np.nan, complex)
    f_exact = np.array(freqs_hz, float)
    y = 0.0
    for i, f0 in enumerate(freqs_hz):
        periods = max(measure_periods, int(np.ceil(min_s * f0)))
        n_meas = int(round(periods / (f0 * dt)))
        f = periods / (n_meas * dt)
        n_settle = int(np.ceil(max(settle_periods / f, min_s) / dt))
        n = n_settle + n_meas
        t = dt * np.arange(n)
        r = amp * np.sin(2 * np.pi * f * t)
        if engine == "c":
            e, y, stopped = rig.sos_loop(rows, z, ctrl.u_limit_m, r, y, 0.02)
            if stopped:
                return f_exact, out, True
        else:
            e = np.empty(n)
            for k in range(n):
                e[k] = r[k] - y
                u = ctrl.step(r[k:k + 1], y)
                y = rig.step(u).encoder_m
                if not np.isfinite(y) or abs(y) > 0.02 or rig.stop_hits:
                    return f_exact, out, True
        tm = t[n_settle:]
        out[i] = fundamental(e[n_settle:], f, dt, tm) / fundamental(r[n_settle:], f, dt, tm)
        f_exact[i] = f
    return f_exact, out, False


def max_allowable_amplitude(params: RigParams, sos, wp_mag: Callable[[np.ndarray], np.ndarray],
                            amplitudes_mm=SENSITIVITY_AMPLITUDES_MM, freqs_hz: np.ndarray | None = None,
                            seed: int = 0, designed_mm=None) -> tuple[float | None, dict]:
    """Table I column 2: condition (11), max |W_p S| < 1 over the measured frequencies, at every
    reference amplitude, and the largest amplitude of the contiguous passing range from the
    designed range's smallest amplitude (allowable_amplitude).  wp_mag maps frequency (Hz) to |W_p| there;
    designed_mm are the controller's range amplitudes (default: the smallest reference amplitude,
    i.e. the passing run from the bottom)."""
    freqs = np.geomspace(1.0, 500.0, 40) if freqs_hz is None else np.asarray(freqs_hz, float)
    detail = {}
    for a in sorted(amplitudes_mm):
        f, s, unstable = sensitivity_sweep(params, sos, a, freqs, seed)
        peak = float("inf") if unstable else float(np.max(np.abs(s) * wp_mag(f)))
        detail[a] = {"peak_wp_s": peak, "passes": bool(peak < 1.0), "unstable": unstable,
                     "freqs_hz": f.tolist(), "s_mag": np.abs(s).tolist()}
    designed = (min(amplitudes_mm),) if designed_mm is None else designed_mm
    return allowable_amplitude({a: d["passes"] for a, d in detail.items()}, designed), detail


def allowable_amplitude(passes: dict[float, bool], designed_mm) -> float | None:
    """Largest amplitude of the contiguous run of passing amplitudes (ascending) that holds the
    designed range's smallest amplitude (the measured amplitude nearest it); when that amplitude
    fails, the top of the nearest passing run below it (the paper's A: 0.4 mm for a range
    designed at 0.5 mm); None when nothing at or below it passes.

    A marginal point below the designed range (in the valve's null, where no design of this range
    was asked to hold) then no longer empties the column, as it did when the run had to start at
    the smallest amplitude measured."""
    amps = sorted(passes)
    lo = min(designed_mm)
    k = min(range(len(amps)), key=lambda i: (abs(amps[i] - lo), amps[i]))
    while k >= 0 and not passes[amps[k]]:
        k -= 1
    if k < 0:
        return None
    while k + 1 < len(amps) and passes[amps[k + 1]]:
        k += 1
    return amps[k]

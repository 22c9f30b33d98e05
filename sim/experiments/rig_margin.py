"""How far a controller is from instability on the rig, per step amplitude (issue 15 diagnosis).

A test engineer asks "by how much could the gain rise before this loop oscillates, and does a
large step bring it nearer?"  step_gain_margin() answers it on the nonlinear rig: the digital
controller's gain is multiplied by g (its first second-order section's numerator) and the
smallest g at which a step of the given amplitude is unstable by the Table II verdict
(sim.verdicts.step_verdict: diverges, end stop, limit cycle or not settled) is found by
bisection.  If the margin falls with the step amplitude, a large step drives the plant to a higher
loop gain than the small-signal response the design saw (the overlapped spool's null region:
small oscillations stay in it, large ones leave it); if it rises, the large-signal limits
(current, load pressure, flow) lower the loop gain and a large step cannot destabilise the loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.rigparams import RigParams
from sim.experiments.validate import step_response


@dataclass(frozen=True)
class StepMargin:
    amplitude_mm: float
    gain: float | None        # smallest unstable gain factor found (None: stable up to g_max)
    reason: str               # the verdict at that gain ("limit cycle at 199 Hz", ...)


def scaled_sos(sos, g: float) -> np.ndarray:
    """The controller's second-order sections with its gain multiplied by g."""
    out = np.array(sos, dtype=float, copy=True)
    out[0, :3] *= g
    return out


def step_gain_margin(params: RigParams, sos, amplitude_mm: float, seed: int = 0,
                     g_max: float = 3.0, rel_tol: float = 0.02) -> StepMargin:
    """Smallest gain factor in (g_lo, g_max] that makes a step of amplitude_mm unstable, to
    within rel_tol; gain 1.0 (the controller as designed) when that step is already unstable."""
    def verdict(g):
        r = step_response(params, scaled_sos(sos, g), amplitude_mm, seed)
        return r.unstable, r.reason

    bad, why = verdict(1.0)
    if bad:
        return StepMargin(amplitude_mm, 1.0, why)
    bad, why = verdict(g_max)
    if not bad:
        return StepMargin(amplitude_mm, None, "")
    lo, hi = 1.0, g_max
    while hi / lo > 1.0 + rel_tol:
        mid = float(np.sqrt(lo * hi))
        b, w = verdict(mid)
        if b:
            hi, why = mid, w
        else:
            lo = mid
    return StepMargin(amplitude_mm, hi, why)


def margin_table(params: RigParams, sos, amplitudes_mm=(0.1, 0.5, 1.5, 4.0), seed: int = 0) -> list[StepMargin]:
    return [step_gain_margin(params, sos, a, seed) for a in amplitudes_mm]


def format_margins(name: str, rows: list[StepMargin]) -> str:
    cells = [f"{r.amplitude_mm:g} mm: " + ("stable to 3x" if r.gain is None else
                                          f"{r.gain:.2f}x ({r.reason})") for r in rows]
    return f"{name}: " + "; ".join(cells)

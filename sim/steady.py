"""When a tracking run is at steady state: the rule both engines (Python loop, generated C) use.

The paper records five cycles "after the control system reached its steady state".  The
repetitive memory converges at a rate set by its learning gain (k_r 0.25-1 in the suite), so a
fixed settling time is either too short for the slow learners or wasted on the fast ones.  Rule:
after at least MIN_CYCLES, the mean per-cycle RMS error of the last WINDOW cycles is within
REL_TOL (or ABS_TOL_M) of the WINDOW before; checked every WINDOW cycles, at most MAX_CYCLES.
A run that never meets it is recorded anyway and flagged (steady = False).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from generator.core.metrics import PAPER_CYCLES

MIN_CYCLES = 20
MAX_CYCLES = 300
WINDOW = 5
REL_TOL = 0.02
ABS_TOL_M = 0.05e-6


def cycle_rms(error_m: np.ndarray, n: int) -> np.ndarray:
    """RMS error of each whole cycle of n samples."""
    e = np.asarray(error_m, float)
    k = e.size // n
    return np.sqrt(np.mean(e[:k * n].reshape(k, n) ** 2, axis=1))


def is_steady(per_cycle_rms: np.ndarray) -> bool:
    r = np.asarray(per_cycle_rms, float)
    if r.size < max(MIN_CYCLES, 2 * WINDOW):
        return False
    last, before = r[-WINDOW:].mean(), r[-2 * WINDOW:-WINDOW].mean()
    return bool(abs(last - before) <= max(REL_TOL * before, ABS_TOL_M))


@dataclass
class Settled:
    error_m: np.ndarray      # every sample run, settling and recorded cycles
    settle_cycles: int       # cycles before the recorded ones
    steady: bool | None      # the rule was met (None: a fixed settling time was asked for)
    reason: str              # why the run failed: stopped early or error growing ("" if neither)


RunCycles = Callable[[int], tuple]
"""run(k): run k more cycles; returns (their error samples, failure reason or "")."""


def settle_and_record(run: RunCycles, n: int, fixed_cycles: int | None = None,
                      n_record: int = PAPER_CYCLES, dt: float | None = None,
                      predicted: tuple | None = None) -> Settled:
    """Run to steady state (or fixed_cycles), then n_record more cycles; stops at a failure, and
    a run whose error is still growing at the end is a failure too (growing_at_end), as is one
    whose recorded cycles carry a limit cycle (sim.verdicts.tracking_limit_cycle; checked when
    the sample period dt is given).  With predicted = (RMS m, one cycle m) of the error the
    nominal model predicts (sim.verdicts.predicted_error_cycle), a bounded run whose recorded
    error exceeds it by sim.verdicts.ERROR_FACTOR is failed (sim.verdicts.excess_error: reason
    'failed: ...'; the run is complete, so its size can be kept)."""
    parts: list[np.ndarray] = []

    def step(k: int) -> str:
        e, why = run(k)
        parts.append(np.asarray(e, float))
        return why

    def done(settle: int, steady, why: str = "") -> Settled:
        return Settled(np.concatenate(parts) if parts else np.zeros(0), settle, steady, why)

    if fixed_cycles is not None:
        why = step(fixed_cycles)
        if why:
            return done(fixed_cycles, None, why)
        settle, steady = fixed_cycles, None
    else:
        why = step(MIN_CYCLES)
        settle = MIN_CYCLES
        while not why and not is_steady(cycle_rms(np.concatenate(parts), n)) and settle < MAX_CYCLES:
            why = step(WINDOW)
            settle += WINDOW
        if why:
            return done(settle, False, why)
        steady = is_steady(cycle_rms(np.concatenate(parts), n))
    why = step(n_record)
    if not why and growing_at_end(np.concatenate(parts)):
        why = "error growing at the end of the run"
    if not why and dt is not None:
        from sim.verdicts import tracking_limit_cycle
        why = tracking_limit_cycle(parts[-1], n, dt)
    if not why and dt is not None and predicted is not None:
        from sim.verdicts import excess_error
        why = excess_error(parts[-1][:PAPER_CYCLES * n], n, dt, predicted[0], predicted[1])
    return done(settle, steady, why)


def error_size(error_m, n: int) -> dict:
    """The size of a run's error whatever its verdict (um): max |e| and RMS over the last whole
    cycles recorded (up to PAPER_CYCLES), and over the whole run; {} for no samples."""
    e = np.asarray(error_m, float)
    if not e.size:
        return {}
    k = min(PAPER_CYCLES, e.size // n)
    last = e[-k * n:] if k else e
    return {"size_max_um": float(np.max(np.abs(last)) * 1e6), "size_rms_um": float(np.sqrt(np.mean(last ** 2)) * 1e6),
            "size_cycles": int(k), "run_max_um": float(np.max(np.abs(e)) * 1e6)}


def growing_at_end(error_m: np.ndarray) -> bool:
    """The loop's second instability verdict: the error's last quarter exceeds five times the
    quarter after the middle (and 20 um), so the loop diverges without crossing the bound."""
    e = np.abs(np.asarray(error_m, float))
    m = e.size
    tail, head = e[-m // 4:], e[m // 2: m // 2 + m // 4]
    return bool(tail.size and head.size and np.max(tail) > 5 * max(np.max(head), 20e-6))

"""Table III over a long steady-state record: the paper's figures resolved beyond their spread.

Five cycles do not resolve the controllers at the small scales, where the error is the noise
floor (ten-cycle means of one controller wander by +-0.5 um).  So each Table III cell also gets
the mean over at least LONG_CYCLES steady-state cycles, taken in consecutive blocks of the
paper's five: each block gives the paper's three figures (generator.core.metrics, the cycle-to-cycle
variation against that block's own mean cycle, so the long figure estimates the same quantity as
the five-cycle one), and the result is the mean over the blocks with its standard error, the
blocks' sample standard deviation over sqrt(blocks).  Blocks, not single cycles, carry the
standard error because neighbouring cycles are correlated through the repetitive memory.
"""
from __future__ import annotations

import numpy as np

from .metrics import PAPER_CYCLES, tracking_metrics

LONG_CYCLES = 50


def long_metrics(error_m, n_per_cycle: int, block: int = PAPER_CYCLES) -> dict:
    """{"cycles", "rms_um_mean", "rms_um_se", "max_um_mean", ..., "c2c_um_se"} over every whole
    block of `block` cycles in error_m (at least two blocks)."""
    e = np.asarray(error_m, float)
    n = int(n_per_cycle)
    blocks = e.size // (n * block)
    if blocks < 2:
        raise ValueError(f"need at least {2 * block} whole cycles of {n} samples, got {e.size / n:g}")
    figs = [tracking_metrics(e[b * block * n:(b + 1) * block * n], n, block) for b in range(blocks)]
    out: dict = {"cycles": blocks * block}
    for key in ("rms", "max", "c2c"):
        x = np.array([f[f"{key}_um"] for f in figs])
        out[f"{key}_um_mean"] = float(x.mean())
        out[f"{key}_um_se"] = float(x.std(ddof=1) / np.sqrt(blocks))
    return out


def long_means_disagree(a: dict, b: dict, rel: float = 0.05, k_se: float = 2.0) -> list[str]:
    """Where two runs' long means (long_metrics) differ: each of max, RMS and cycle-to-cycle whose
    means are more than rel apart (relative to a's) and more than k_se standard errors of their
    difference apart (a cell on its noise floor is only resolved to its standard error).  Empty
    when the two agree; one short line per figure that does not."""
    out = []
    for key in ("max", "rms", "c2c"):
        x, y = a[f"{key}_um_mean"], b[f"{key}_um_mean"]
        se = float(np.hypot(a[f"{key}_um_se"], b[f"{key}_um_se"]))
        if abs(y - x) > rel * abs(x) and abs(y - x) > k_se * se:
            out.append(f"{key} {y:.3f} vs {x:.3f} um (SE {se:.3f})")
    return out

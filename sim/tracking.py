"""Electronic cam tracking on the rig: run to steady state, record five cycles, paper metrics."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.metrics import PAPER_CYCLES, tracking_metrics

from .closedloop import LoopRecord, ReferenceController, run_loop
from .rig import Rig


@dataclass
class TrackingResult:
    metrics: dict            # Table III figures (um), or empty when the loop went unstable
    cycles_run: int
    record: LoopRecord
    n_per_cycle: int

    @property
    def unstable(self) -> bool:
        return self.record.unstable

    def last_cycles_error_m(self, n_cycles: int = PAPER_CYCLES) -> np.ndarray:
        return self.record.error_m[-n_cycles * self.n_per_cycle:]


def track(rig: Rig, controller: ReferenceController, reference_cycle_m: np.ndarray,
          settle_cycles: int = 40, n_cycles: int = PAPER_CYCLES) -> TrackingResult:
    """Track a periodic reference (one cycle given) for settle_cycles + n_cycles cycles.

    The paper records five cycles "after the control system reached its steady state"; the
    repetitive memory needs tens of cycles to converge, so the default settles for 40 (4 s).
    """
    n = int(reference_cycle_m.size)
    total = (settle_cycles + n_cycles) * n
    ref = np.resize(np.asarray(reference_cycle_m, float), total + controller.preview)
    controller.reset()
    rec = run_loop(rig, controller, ref)
    if rec.unstable:
        return TrackingResult({}, rec.reference_m.size // n, rec, n)
    return TrackingResult(tracking_metrics(rec.error_m[-n_cycles * n:], n, n_cycles),
                          settle_cycles + n_cycles, rec, n)

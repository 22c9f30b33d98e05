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


BASELINE = "RC0"          # controller name of the pure repetitive baseline (not a suite entry)


@dataclass(frozen=True)
class TrackingCase:
    """One Table III run: everything that determines its numbers (same case, same numbers)."""

    controller: str
    scale: float
    plugins: tuple = ("fb", "rc", "ff")
    seed: int = 0
    rpm: float = 600.0
    settle_cycles: int = 40

    def label(self) -> str:
        return f"{self.controller} x{self.scale:g} {'+'.join(self.plugins)}"


def run_case(suite: dict, case: TrackingCase, rig_params=None, cam_profile_m=None) -> dict:
    """Track the cam with one suite entry on a fresh rig (Python reference loop).

    Returns {"metrics": Table III dict or {}, "unstable": bool, "reason": str}.  The controller
    "RC0" is the paper's pure repetitive baseline (see baseline_controller)."""
    from generator.cam import CamReference

    from .controllers import baseline_controller, reference_controller

    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    if case.controller == BASELINE:
        ctrl = baseline_controller(suite, ref.n)
    else:
        ctrl = reference_controller(suite["controllers"][case.controller], case.plugins, ref.n)
    res = track(Rig(rig_params, seed=case.seed), ctrl, ref.samples, settle_cycles=case.settle_cycles)
    return {"metrics": res.metrics, "unstable": res.unstable, "reason": res.record.reason,
            "error_m": res.last_cycles_error_m() if not res.unstable else None}

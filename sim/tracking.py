"""Electronic cam tracking on the rig: run to steady state, record five cycles, paper metrics."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.core.metrics import PAPER_CYCLES, tracking_metrics

from generator.reference.controllers import BASELINE

from .closedloop import LoopRecord, run_loop
from generator.reference.blocks import ReferenceController
from .rig import Rig
from .steady import settle_and_record


@dataclass
class TrackingResult:
    metrics: dict            # Table III figures (um), or empty when the loop went unstable
    cycles_run: int
    record: LoopRecord
    n_per_cycle: int
    settle_cycles: int = 0
    steady: bool | None = None     # steady state reached (None: fixed settling time)
    saturation: dict | None = None  # share of samples with the rig saturated (sim.verdicts)
    long: dict | None = None       # means over the long record (generator.core.metrics_long), if asked
    recorded_cycles: int = PAPER_CYCLES

    @property
    def unstable(self) -> bool:
        return self.record.unstable

    def last_cycles_error_m(self, n_cycles: int = PAPER_CYCLES) -> np.ndarray:
        """The first n_cycles recorded cycles (the paper's; the last ones without a long record)."""
        start = self.record.error_m.size - self.recorded_cycles * self.n_per_cycle
        return self.record.error_m[start:start + n_cycles * self.n_per_cycle]


def track(rig: Rig, controller: ReferenceController, reference_cycle_m: np.ndarray,
          settle_cycles: int | None = None, n_cycles: int = PAPER_CYCLES,
          long_cycles: int = 0, predicted: tuple | None = None) -> TrackingResult:
    """Track a periodic reference (one cycle given) until steady state (sim.steady; or for
    settle_cycles cycles when given), then record n_cycles cycles: the paper's protocol.  With
    long_cycles, the recording goes on to that many cycles; the paper's figures stay those of the
    first n_cycles, and `long` holds the means over all (generator.core.metrics_long).  predicted:
(RMS, cycle) of the error eq. (21) predicts (sim.steady.settle_and_record's excess-error verdict)."""
    n = int(reference_cycle_m.size)
    cycle = np.asarray(reference_cycle_m, float)
    p = controller.preview
    controller.reset()
    parts: list[LoopRecord] = []
    state = {"k": 0, "enc": 0.0}

    def run(k_cycles: int):
        m = k_cycles * n
        ref = cycle[(state["k"] + np.arange(m + p)) % n]
        rec = run_loop(rig, controller, ref, encoder0_m=state["enc"], check_growth=False, k0=state["k"])
        parts.append(rec)
        state["k"] += rec.position_m.size
        state["enc"] = rec.encoder_next_m
        return rec.error_m, rec.reason if rec.unstable else ""

    n_rec = max(n_cycles, int(long_cycles))
    st = settle_and_record(run, n, settle_cycles, n_rec, dt=rig.dt, predicted=predicted)
    rec = LoopRecord(np.concatenate([r.reference_m for r in parts]),
                     np.concatenate([r.position_m for r in parts]),
                     np.concatenate([r.command_m for r in parts]), bool(st.reason), st.reason,
                     state["enc"])
    sat = rig.saturation()
    from .verdicts import is_failed
    if rec.unstable and not is_failed(st.reason):     # a failed run is complete: its figures are kept
        return TrackingResult({}, rec.reference_m.size // n, rec, n, st.settle_cycles, st.steady, sat)
    recorded = rec.error_m[-n_rec * n:]
    res = TrackingResult(tracking_metrics(recorded[:n_cycles * n], n, n_cycles),
                         st.settle_cycles + n_rec, rec, n, st.settle_cycles, st.steady, sat)
    res.recorded_cycles = n_rec
    if long_cycles:
        from generator.core.metrics_long import long_metrics
        res.long = long_metrics(recorded, n)
    return res




@dataclass(frozen=True)
class TrackingCase:
    """One Table III run: everything that determines its numbers (same case, same numbers)."""

    controller: str
    scale: float
    plugins: tuple = ("fb", "rc", "ff")
    seed: int = 0
    rpm: float = 600.0
    settle_cycles: int | None = None     # None: until steady state (sim.steady)
    long_cycles: int = 0                 # record this many cycles for the long means (0: five only)

    def label(self) -> str:
        return f"{self.controller} x{self.scale:g} {'+'.join(self.plugins)}"


def case_prediction(suite: dict, case: TrackingCase, reference_cycle_m) -> tuple:
    """(RMS m, one cycle m) of the error the model predicts for this case: the RMS with the
    feedforward's share of the model error W_r (sim.verdicts.predicted_error_rms), the cycle of
    eq. (21) alone (predicted_error_cycle)."""
    from .verdicts import predicted_error_cycle, predicted_error_rms
    entry = suite["controllers"][case.controller]
    e = predicted_error_cycle(entry, reference_cycle_m, case.plugins)
    return predicted_error_rms(entry, reference_cycle_m, case.plugins), e


def run_case(suite: dict, case: TrackingCase, rig_params=None, cam_profile_m=None) -> dict:
    """Track the cam with one suite entry on a fresh rig (Python reference loop).

    Returns {"metrics": Table III dict or {}, "unstable": bool, "reason": str}.  The controller
    "RC0" is the paper's pure repetitive baseline (see baseline_controller)."""
    from generator.core.cam import CamReference

    from generator.reference.controllers import baseline_controller, reference_controller

    from .steady import error_size
    from .verdicts import is_failed

    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    predicted = None
    if case.controller == BASELINE:
        ctrl = baseline_controller(suite, ref.n)
    else:
        ctrl = reference_controller(suite["controllers"][case.controller], case.plugins, ref.n)
        predicted = case_prediction(suite, case, ref.samples)
    res = track(Rig(rig_params, seed=case.seed), ctrl, ref.samples, settle_cycles=case.settle_cycles,
                long_cycles=case.long_cycles, predicted=predicted)
    out = {"metrics": res.metrics, "unstable": res.unstable, "reason": res.record.reason,
           "failed": is_failed(res.record.reason),
           "error_m": res.last_cycles_error_m() if not res.unstable else None,
           "settle_cycles": res.settle_cycles, "steady": res.steady, "saturation": res.saturation,
           "size": error_size(res.record.error_m, ref.n),
           "predicted_rms_um": None if predicted is None else predicted[0] * 1e6}
    if case.long_cycles:
        out["long"] = res.long
    return out

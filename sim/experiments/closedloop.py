"""Closed-loop simulation: the reference controller (generator.reference.blocks, Fig. 1 structure)
against the nonlinear rig, one sample every T."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.reference.blocks import ReferenceController

from sim.rig import Rig


@dataclass
class LoopRecord:
    reference_m: np.ndarray
    position_m: np.ndarray   # laser encoder reading
    command_m: np.ndarray    # v_3m
    unstable: bool
    reason: str = ""
    encoder_next_m: float = 0.0   # the reading after the last sample (to continue the run)

    @property
    def error_m(self) -> np.ndarray:
        return self.reference_m - self.position_m


def run_loop(rig: Rig, controller: ReferenceController, reference_m: np.ndarray,
             divergence_m: float = 0.02, encoder0_m: float = 0.0,
             check_growth: bool = True, k0: int = 0) -> LoopRecord:
    """Run the loop for len(reference_m) samples (the reference array must include the preview
    tail).  Stops early and says why if the loop diverges (a bounded run, a clear verdict).
    encoder0_m continues a run (the encoder_next_m of the previous record, rig and controller
    as it left them; k0 samples already run, for the time in the verdict); check_growth=False
    leaves the growing-error verdict to the caller."""
    from sim.steady import growing_at_end

    ref = np.asarray(reference_m, float)
    p = controller.preview
    n = ref.size - p
    y = np.zeros(n)
    u = np.zeros(n)
    enc = float(encoder0_m)
    for k in range(n):
        y[k] = enc                        # the reading at sample k, the one the controller uses
        u[k] = controller.step(ref[k:k + p + 1], enc)
        enc = rig.step(u[k]).encoder_m    # reading at sample k + 1
        if not np.isfinite(enc) or abs(enc - ref[min(k + 1, ref.size - 1)]) > divergence_m or rig.stop_hits:
            why = "end stop hit" if rig.stop_hits else f"|error| > {divergence_m * 1e3:g} mm"
            return LoopRecord(ref[:k + 1], y[:k + 1], u[:k + 1], True, f"diverged at t = {(k0 + k) * rig.dt:.3f} s ({why})")
    # a loop that keeps growing without crossing the bound is also unstable
    if check_growth and growing_at_end(ref[:n] - y):
        return LoopRecord(ref[:n], y, u, True, "error growing at the end of the run", enc)
    return LoopRecord(ref[:n], y, u, False, "", enc)

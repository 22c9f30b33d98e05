"""Closed-loop simulation: a discrete controller (Fig. 1 structure) against the nonlinear rig.

Controller structure, one sample every T:
    e      = r - y                              (y: laser encoder)
    u_rc   = K_rep e                            (repetitive plug-in, optional)
    v_3m   = K_fb (e + u_rc) + K_ff r_preview   (feedforward plug-in, optional)
so that the nominal error is S_o (1 - P_o K_ff) (1 - Q z^-N) / (1 + Q (M T_o - 1) z^-N) r, the
paper's eq. (21).  This Python version is the reference the generated C must reproduce; both take
the same suite JSON.  The feedback is a cascade of second-order sections in transposed direct
form II (each section {b0, b1, b2, a1, a2}, a0 = 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .rig import Rig


class SosFilter:
    """Cascade of biquads, transposed direct form II, one sample per call.

    Rows are scipy's [b0, b1, b2, 1, a1, a2]; per section
        y = b0 x + z0;  z0 = b1 x - a1 y + z1;  z1 = b2 x - a2 y.
    Coefficients are held as Python floats: a per-sample loop over numpy scalars is 10x slower.
    """

    def __init__(self, sos):
        sos = np.atleast_2d(np.asarray(sos, float))
        if sos.ndim != 2 or sos.shape[1] != 6 or not np.allclose(sos[:, 3], 1.0):
            raise ValueError("sos rows must be [b0, b1, b2, 1, a1, a2]")
        if not np.all(np.isfinite(sos)):
            raise ValueError("sos coefficients must be finite")
        self.sos = sos.copy()
        self._c = [tuple(float(v) for v in (r[0], r[1], r[2], r[4], r[5])) for r in sos]
        self.reset()

    def reset(self) -> None:
        self._z = [[0.0, 0.0] for _ in self._c]

    @property
    def state(self) -> np.ndarray:
        return np.array(self._z)

    def step(self, x: float) -> float:
        for (b0, b1, b2, a1, a2), z in zip(self._c, self._z):
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            x = y
        return x


class PlugIn(Protocol):
    def reset(self) -> None: ...


@dataclass
class ReferenceController:
    """Feedback K_fb with optional repetitive (rc) and feedforward (ff) plug-ins.

    u_limit_m saturates v_3m (the DAC range); while saturated the repetitive memory is not
    allowed to learn the saturated error (anti-windup: the plug-in output is frozen).
    """

    feedback: SosFilter
    rc: object | None = None
    ff: object | None = None
    u_limit_m: float = 0.02
    saturated: bool = field(default=False, init=False)

    @property
    def preview(self) -> int:
        """Future reference samples r[k+1..k+p] the feedforward needs."""
        return int(self.ff.p) if self.ff is not None else 0

    def reset(self) -> None:
        self.feedback.reset()
        for plug in (self.rc, self.ff):
            if plug is not None:
                plug.reset()

    def step(self, r_preview: np.ndarray, y: float) -> float:
        """r_preview[0] is r[k]; r_preview[1:] the future points the feedforward may use."""
        e = float(r_preview[0]) - y
        # anti-windup: while v_3m saturates, the repetitive memory replays without learning
        u_rc = self.rc.step(0.0 if self.saturated else e) if self.rc is not None else 0.0
        u = self.feedback.step(e + u_rc)
        if self.ff is not None:
            u += self.ff.step(r_preview[1:])
        self.saturated = abs(u) > self.u_limit_m
        return float(np.clip(u, -self.u_limit_m, self.u_limit_m))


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
    from .steady import growing_at_end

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

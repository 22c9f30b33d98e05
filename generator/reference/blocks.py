"""The Python twin of the generated C, block for block: K_fb as biquads, the repetitive plug-in,
the ZPETC feedforward and the controller that combines them (Fig. 1 structure).

Controller structure, one sample every T:
    e      = r - y                              (y: laser encoder)
    u_rc   = K_rep e                            (repetitive plug-in, optional)
    v_3m   = K_fb (e + u_rc) + K_ff r_preview   (feedforward plug-in, optional)
so that the nominal error is S_o (1 - P_o K_ff) (1 - Q z^-N) / (1 + Q (M T_o - 1) z^-N) r, the
paper's eq. (21).  The generated C (firmware_templates/) must reproduce these blocks; both take
the same suite JSON (the designs come from generator.design.repetitive and generator.design.zpetc).
The feedback is a cascade of second-order sections in transposed direct form II (each section
{b0, b1, b2, a1, a2}, a0 = 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from generator.design.repetitive import RepetitiveDesign, realise
from generator.design.zpetc import ZpetcDesign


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
            u += self.ff.step(r_preview[1:], r_now=float(r_preview[0]))
        self.saturated = abs(u) > self.u_limit_m
        return float(np.clip(u, -self.u_limit_m, self.u_limit_m))


class RepetitiveController:
    """Per-sample K_rep = M Q z^-N / (1 - Q z^-N); mirrors the generated C.

    Causal form.  With s[k] = v[k] + e[k] kept in memory,
        v[k]    = sum_i q_i s[k - N - i]                 (i = -h..h)
        u_rc[k] = sum_j g_j s[k - N - j]                 (g = M * Q, j = -L..J)
    so v = Q z^-N (v + e) and u_rc = M v.  Every index is <= k - N + L < k, so nothing at time k
    is needed: step(e[k]) first computes u_rc[k] and v[k] from memory, then stores s[k].
    With a split design (B^+ != 1), g is M's FIR part times Q and u_rc then runs through 1/B^+ as
    second-order sections (DF2T, generator.design.repetitive.realise: each a dipole of gain ~1, so
    float32 does not cancel B^+'s near-DC zeros against the FIR's).
    State: one circular buffer of N + J samples (J = non-negative tail of g and Q; s older than
    k - N) and the sections' {d1, d2}, zero at reset (the controller starts with no learned
    correction).
    """

    def __init__(self, des: RepetitiveDesign):
        self.des = des
        real = realise(des)
        self._g = real.g_taps                          # taps on z^-(i - L), L = g_lead
        self._g_lead = real.g_lead
        self._q = real.q_taps
        self._q_lead = real.q_lead
        self._sections = SosFilter(np.c_[real.sections[:, :3], np.ones(len(real.sections)),
                                         real.sections[:, 3:]]) if len(real.sections) else None
        self._tail = real.tail                         # oldest index needed: k - N - J
        self.size = des.n + self._tail
        self.reset()

    def reset(self) -> None:
        self._buf = np.zeros(self.size)
        self._k = 0                                    # sample counter (write position = k % size)
        if self._sections is not None:
            self._sections.reset()

    def _taps_dot(self, taps, lead) -> float:
        # s[k - N - j] for j = i - lead  ->  buffer index (k - N - i + lead) % size
        idx = (self._k - self.des.n + lead - np.arange(taps.size)) % self.size
        return float(taps @ self._buf[idx])

    def step(self, e: float) -> float:
        u = self._taps_dot(self._g, self._g_lead)
        if self._sections is not None:                 # u_rc = (g * s) / B^+(z^-1), as sections
            u = self._sections.step(u)
        v = self._taps_dot(self._q, self._q_lead)
        self._buf[self._k % self.size] = v + float(e)
        self._k += 1
        return u

    def run(self, e) -> np.ndarray:
        return np.array([self.step(x) for x in np.asarray(e, float)])

class ZpetcFeedforward:
    """Per-sample u_ff[k] from the preview r[k+1..k+p]; past samples come from earlier previews.

    w[k] = sum_i num_i r[k + p - i] needs r[k-n_a .. k+p]: the object keeps r[k], r[k-1], ... from
    earlier calls (preview[0] of step k-1 is r[k]), initialised to r_past at reset (reference at rest
    before the start).  Then B^a(z^-1) u = w runs as a recursion (B^a has stable zeros only).
    """

    def __init__(self, des: ZpetcDesign, r_past: float = 0.0):
        self.des = des
        self.p = max(des.preview, 1)
        self.reset(r_past)

    def reset(self, r_past: float = 0.0) -> None:
        nhist = self.des.num.size - self.des.preview        # r[k], r[k-1], ... needed
        self._hist = np.full(max(nhist, 0), float(r_past))   # newest first
        self._u = np.zeros(self.des.b_a.size - 1)             # u[k-1], u[k-2], ...
        self._steps = 0

    def step(self, preview, r_now: float | None = None) -> float:
        """u_ff[k]; r_now, when given, is r[k] itself (the firmware's rule: after the first step it
        replaces the previous call's preview of r[k], which a change of scale or speed made stale)."""
        r = np.asarray(preview, float)
        if r.shape != (self.p,):
            raise ValueError(f"preview must hold r[k+1..k+{self.p}] ({self.p} samples), got shape {r.shape}")
        des = self.des
        if r_now is not None and self._steps > 0 and self._hist.size:
            self._hist[0] = r_now
        self._steps += 1
        window = np.r_[r[::-1][self.p - des.preview:], self._hist]     # r[k+P], ..., r[k], r[k-1], ...
        w = float(des.num @ window[:des.num.size])
        ba = des.b_a
        u = (w - float(ba[1:] @ self._u)) / ba[0]
        if self._u.size:
            self._u = np.r_[u, self._u[:-1]]
        if self._hist.size:
            self._hist = np.r_[r[0], self._hist[:-1]]
        return u

    def apply(self, reference_periodic) -> np.ndarray:
        """Periodic steady-state u_ff for one period of a periodic reference (exact, by DFT)."""
        r = np.asarray(reference_periodic, float)
        n = r.size
        w = 2 * np.pi * np.arange(n // 2 + 1) / n
        return np.fft.irfft(np.fft.rfft(r) * self.des.k_ff(w), n)

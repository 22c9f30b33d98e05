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

import math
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
    rc1: object | None = None          # the speed-derivative memory m1 (same design as rc), with ...
    speed: object | None = None        # ... its regressor (generator.reference.relearn.SpeedTerm)
    rc2: object | None = None          # the quadrature memory m2 (regressor speed.q)
    saturated: bool = field(default=False, init=False)

    @property
    def preview(self) -> int:
        """Future reference samples r[k+1..k+p] the feedforward needs."""
        return int(self.ff.p) if self.ff is not None else 0

    def reset(self) -> None:
        self.feedback.reset()
        for plug in (self.rc, self.ff, self.rc1, self.rc2):
            if plug is not None:
                plug.reset()

    def step(self, r_preview: np.ndarray, y: float) -> float:
        """r_preview[0] is r[k]; r_preview[1:] the future points the feedforward may use."""
        e = float(r_preview[0]) - y
        # anti-windup: while v_3m saturates, the repetitive memory replays without learning
        u_rc = self.rc.step(0.0 if self.saturated else e) if self.rc is not None else 0.0
        if self.rc is not None and self.rc1 is not None:
            # u_rc = m0 + delta m1 + q m2 (hc_ctrl.c control_law, in its order): m_x learns
            # e x / mean(x^2) with gain speed.gain, only outside a relearn window; at x == 0 it
            # learns nothing and adds nothing (not even a +0.0, which would flip a -0.0 u_rc)
            e_learn = 0.0 if self.saturated else e
            sp = self.speed
            for mem, x, p in ((self.rc1, sp.delta, sp.p), (self.rc2, sp.q, sp.p2)):
                if mem is None:
                    continue
                u_x = mem.step(e_learn * sp.gain * x / p if x != 0.0 and sp.learning else 0.0)
                if x != 0.0:
                    u_rc += x * u_x
        u = self.feedback.step(e + u_rc)
        if self.ff is not None:
            u += self.ff.step(r_preview[1:], r_now=float(r_preview[0]))
        self.saturated = abs(u) > self.u_limit_m
        return float(np.clip(u, -self.u_limit_m, self.u_limit_m))


LAG_INTERP_POINTS = (2, 4)
LAG_EXTRA_SLOTS = 3          # the interpolator reads one tick newer and two older than the lag


def lag_weights(f: float, points: int = 4) -> list:
    """(offset, weight) pairs reading a sample f ticks older than slot k - lag (0 <= f < 1):
    s(t - f) = sum w s[t + offset].  points 2: linear; 4: cubic Lagrange on t+1, t, t-1, t-2 (its
    |H(w)| <= 1 for a delay inside the central interval, so the small-gain level of condition (18)
    is not raised by it).  f = 0 is the whole-tick memory itself: [(0, 1.0)]."""
    if f == 0.0:
        return [(0, 1.0)]
    if points == 2:
        return [(0, 1.0 - f), (-1, f)]
    x = -f
    return [(1, x * (x + 1) * (x + 2) / 6.0), (0, -(x - 1) * (x + 1) * (x + 2) / 2.0),
            (-1, (x - 1) * x * (x + 2) / 2.0), (-2, -(x - 1) * x * (x + 1) / 6.0)]


class MasterLag:
    """The repetitive memory's period tick by tick: the time since the master was one revolution
    back, from its encoder counts (the generated C's master-lag block, hc_ctrl.c, integer for
    integer).  With dist(j) the counts moved over the last j ticks, L the first j with
    dist(j) >= CPR: lag = L - (dist(L) - CPR) / (dist(L) - dist(L - 1)) (linear in between).
    Until a revolution of history exists, lag = nominal; a new estimate within `deadband` of the
    period in force leaves it unchanged (the count quantisation's jitter, amplified by 1/B^+,
    made the loop diverge).  Once valid estimates have stayed inside the dead band for `settle`
    ticks (default ceil(lag_max): a revolution at the slowest speed, as
    generator.codegen.render.master_block), the period in force steps once onto their mean and is
    held again (`recentred` is True on that tick): after a speed change it is the mean period, not
    wherever the estimate last left the band.  `valid` says the history covered a revolution;
    `slow`, that it did not within lag_max ticks."""

    def __init__(self, cpr: int, lag_min: float, lag_max: float, nominal: float, deadband: float = 0.01,
                 settle: int | None = None):
        self.cpr = int(cpr)
        self.deadband = float(deadband)
        self.settle = int(math.ceil(lag_max)) if settle is None else int(settle)
        self.lag_min, self.lag_max, self.nominal = float(lag_min), float(lag_max), float(nominal)
        self.hsize = int(math.ceil(lag_max)) + 2
        self.reset()

    def reset(self) -> None:
        self._h = [0] * self.hsize
        self._n = 0
        self._k = 0
        self._tot = 0
        self._prev = None
        self._L = 1
        self._held = 0.0
        self._dev = 0.0
        self._still = 0
        self._centred = False
        self.recentred = False
        self.lag = self.nominal
        self.valid = False
        self.slow = False

    def _dist(self, j: int) -> int:
        return (self._tot - self._h[(self._k - j) % self.hsize]) & 0xFFFFFFFF

    def step(self, count: int) -> float:
        d = 0 if self._prev is None else (int(count) - self._prev) % self.cpr
        self._prev = int(count)
        self._tot = (self._tot + d) & 0xFFFFFFFF
        self._k += 1
        self._h[self._k % self.hsize] = self._tot
        self._n = min(self._n + 1, self.hsize)
        L = min(max(self._L + 1, 1), self._n - 1) if self._n > 1 else 1
        while L > 1 and self._dist(L - 1) >= self.cpr:
            L -= 1
        while L < self._n - 1 and self._dist(L) < self.cpr:
            L += 1
        self._L = L
        self.slow = False
        if self._n > 1 and self._dist(L) >= self.cpr:
            a, b = self._dist(L), self._dist(L - 1)
            lag = float(L) if a == self.cpr else (L - 1) + (self.cpr - b) / (a - b)
            self.valid = True
        else:
            self.valid = False
            self.slow = self._n == self.hsize
            lag = self.nominal                 # (cpr / this tick's counts jitters by a count)
        lag = min(max(lag, self.lag_min), self.lag_max)
        self.recentred = False
        if self._held > 0 and abs(lag - self._held) <= self.deadband:
            if self.valid and not self._centred:   # steady: the estimate's mean over `settle` ticks
                self._dev += lag - self._held
                self._still += 1
                if self._still >= self.settle:
                    c = self._held + self._dev / self.settle
                    self._centred = True       # one step onto it, then held
                    self.recentred = c != self._held
                    self._held = c
            lag = self._held                   # dead band: a quantisation jitter is not a speed change
        else:
            self._still, self._dev, self._centred = 0, 0.0, False
        self._held = self.lag = lag
        return lag


class RepetitiveController:
    """Per-sample K_rep = M Q z^-N / (1 - Q z^-N); mirrors the generated C.

    Causal form.  With s[k] = v[k] + e[k] kept in memory,
        v[k]    = sum_i q_i s[k - N - i]                 (i = -h..h)
        u_rc[k] = y[k - N],  y[j] = sections(sum_i g_i s[j + L - i])   (g = M's FIR part * Q, lead L)
    so v = Q z^-N (v + e) and u_rc = M v.  Every index read is <= k - N + L < k: step(e[k]) first
    reads u_rc[k] and v[k] from memory, then stores s[k] and the output stream's y[k - L] (the
    FIR g on the newest samples, then, for a split design (B^+ != 1), 1/B^+ as second-order
    sections: DF2T, generator.design.repetitive.realise, each a dipole of gain ~1, so float32 does
    not cancel B^+'s near-DC zeros against the FIR's).
    A split design's output stream is filtered in write time and only *read* at the period N (an
    FIR design keeps none: u_rc[k] is its g taps read at the period): for a constant
    whole-tick N this is the same arithmetic as running the sections on the read dots (u[k] =
    y[k - N] term by term); for a period that follows the master (set_lag, fractional and
    time-varying) the slow 1/B^+ (DC gain up to 2e6) never sees the read's interpolation or its
    variation, which made the loop diverge when it ran after the read.
    State: the memory s and the stream y, each a circular buffer of `size` samples, and the
    sections' {d1, d2}, zero at reset.
    """

    def __init__(self, des: RepetitiveDesign, n_max: float | None = None, interp: int = 4):
        self.des = des
        real = realise(des)
        g = real.g_taps                                # taps on z^-(i - L), L = g_lead
        self._g = g
        self._g_lead = real.g_lead
        self._q = real.q_taps
        self._q_lead = real.q_lead
        self._sections = SosFilter(np.c_[real.sections[:, :3], np.ones(len(real.sections)),
                                         real.sections[:, 3:]]) if len(real.sections) else None
        self._tail = real.tail                         # oldest index needed: k - N - J
        if interp not in LAG_INTERP_POINTS:
            raise ValueError(f"interp must be one of {LAG_INTERP_POINTS}, got {interp}")
        self.interp = int(interp)
        # the learning input's factor (1, or k_relearn / k_r in a relearn window: the firmware's
        # relearn schedule, generator.reference.relearn); it scales how fast s moves, not what u = M v means
        self.learn_gain = 1.0
        n_top = max(float(des.n), float(n_max or 0.0))
        if float(des.n).is_integer() and n_top == des.n:
            self.size = max(int(des.n) + self._tail, g.size)     # a whole-tick period: the paper's memory
        else:
            self.size = max(int(math.ceil(n_top)) + self._tail + LAG_EXTRA_SLOTS, g.size)
        self.reset()

    def reset(self) -> None:
        self._buf = np.zeros(self.size)
        self._y = np.zeros(self.size)                  # y[j] at slot j % size
        self._k = 0                                    # sample counter (write position = k % size)
        if self._sections is not None:
            self._sections.reset()
        self.set_lag(self.des.n)

    def set_lag(self, lag: float) -> None:
        """The memory's period for the next steps, in ticks (fractional: interpolated between the
        stored samples by lag_weights); the firmware sets it every tick from the master's angle
        (MasterLag: the time since the master was one revolution back)."""
        li = int(math.floor(lag))
        w = lag_weights(float(lag) - li, self.interp)
        newest = max(o for o, _ in w)
        oldest = min(o for o, _ in w)
        if li < self._g_lead + newest + 1 or li + self._tail - oldest > self.size:
            raise ValueError(f"lag {lag:g} ticks outside the memory's range (advance {self._g_lead}, "
                             f"size {self.size})")
        self._lag, self._lag_w = li, w

    def _taps_dot(self, taps, lead) -> float:
        # s[k - N - j] for j = i - lead  ->  buffer index (k - N - i + lead) % size; a fractional
        # N = lag + f is the weighted sum of the same dot at whole-tick offsets (lag_weights)
        base = self._k - self._lag + lead - np.arange(taps.size)
        if len(self._lag_w) == 1:
            return float(taps @ self._buf[base % self.size])
        acc = 0.0
        for off, w in self._lag_w:
            acc += w * float(taps @ self._buf[(base + off) % self.size])
        return acc

    def _read_y(self) -> float:
        j = self._k - self._lag
        if len(self._lag_w) == 1:
            return float(self._y[j % self.size])
        acc = 0.0
        for off, w in self._lag_w:
            acc += w * float(self._y[(j + off) % self.size])
        return acc

    def step(self, e: float) -> float:
        if self._sections is None:                     # an FIR design: the g taps at the period
            u = self._taps_dot(self._g, self._g_lead)
        else:
            u = self._read_y()
        v = self._taps_dot(self._q, self._q_lead)
        self._buf[self._k % self.size] = v + self.learn_gain * float(e)
        if self._sections is not None:                 # y[j] = sum_i g_i s[k - i], then 1/B^+ as sections
            j = self._k - self._g_lead
            y = float(self._g @ self._buf[(self._k - np.arange(self._g.size)) % self.size])
            self._y[j % self.size] = self._sections.step(y)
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

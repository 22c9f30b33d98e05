"""The learning-gain schedule of the generated firmware (hc_ctrl.c relearn_start / relearn_on_speed),
integer for integer: the repetitive memory learns with k_relearn (the largest robustly stable gain
of its Q) for `revs` master revolutions after a switch into the controller (start) or after the
master's period has moved by more than `speed_rel` from the one the memory learned at; with k_r
otherwise.  step() returns the factor on the learning input e: beta = k_relearn / k_r in a window,
1 outside (generator.reference.blocks.RepetitiveController.learn_gain).  The period's first
estimate sets the learned period without a window (power-on learns with k_r)."""
from __future__ import annotations

import math


class RelearnSchedule:
    def __init__(self, beta: float, revs: int, speed_rel: float, cpr: int):
        self.beta = float(beta)
        self.counts = int(revs) * int(cpr)
        self.speed_rel = float(speed_rel)
        self.reset()

    def reset(self) -> None:
        self.left = 0                   # master counts still learned at k_relearn
        self.lag_learn = 0.0            # the period the memory learns at (0: no estimate yet)
        self.speed_started = False      # this tick's step started a window on a speed change

    def start(self, counts: int | None = None) -> None:
        """A window of `counts` master counts (default: the speed trigger's); one in progress is
        extended, never shortened."""
        self.left = max(self.left, self.counts if counts is None else int(counts))

    def step(self, dcount: int, lag: float, valid: bool) -> float:
        """One tick, after the master-lag block: dcount its counts, lag the period in force (the
        dead band applied), valid its estimate covered a revolution."""
        self.left = 0 if dcount >= self.left else self.left - int(dcount)
        self.speed_started = False
        if valid:
            if self.lag_learn <= 0.0:
                self.lag_learn = float(lag)
            elif abs(lag - self.lag_learn) > self.speed_rel * self.lag_learn:
                self.lag_learn = float(lag)
                self.start()
                self.speed_started = True
        return self.beta if self.left > 0 else 1.0


class SpeedTerm:
    """The speed-derivative memory's regressor (hc_ctrl.c speed_term, operation for operation):
    delta = ref / lag - 1, ref the slow mean of the period in force (alpha a tick), set to the
    period at its first estimate and held to it through a relearn window; delta^2 capped at rho
    times its slow mean p, which is floored at dmin^2.  With alpha_q, also the quadrature regressor
    q = delta - its fast mean (alpha_q a tick), capped and floored alike (p2, qmin).  At a constant
    speed delta and q are exactly 0.  gain = (k_relearn / k_r - 1) / (rho n), n the number of
    regressors, is m1's (and m2's) learning gain relative to k_r
    (generator.reference.blocks.ReferenceController)."""

    def __init__(self, alpha: float, rho: float, beta: float, dmin: float,
                 alpha_q: float | None = None, qmin: float = 0.0):
        self.alpha, self.rho = float(alpha), float(rho)
        self.pmin = float(dmin) * float(dmin)
        self.quad = alpha_q is not None     # the quadrature regressor q = delta - its fast mean (m2)
        self.alpha_q = float(alpha_q or 0.0)
        self.pmin_q = float(qmin) * float(qmin)
        self.gain = (float(beta) - 1.0) / (self.rho * (2 if self.quad else 1))
        self.reset()

    def reset(self) -> None:
        self.ref = 0.0
        self.p = 0.0
        self.delta = 0.0
        self.dfast = 0.0
        self.p2 = 0.0
        self.q = 0.0
        self.learning = True            # False inside a relearn window (m1, m2 neither learn nor add)

    def _norm(self, x: float, p: float, pmin: float) -> tuple[float, float]:
        """hc_ctrl.c speed_norm: (x capped at sqrt(rho p), p) with p its slow mean square (alpha a
        tick) floored at pmin."""
        p += self.alpha * (x * x - p)
        if p < pmin:
            p = pmin
        if x * x > self.rho * p:
            cap = math.sqrt(self.rho * p)
            x = cap if x > 0.0 else -cap
        return x, p

    def step(self, lag: float, valid: bool, in_window: bool) -> float:
        d = 0.0
        q = 0.0
        self.learning = not in_window
        if valid:
            if self.ref <= 0.0 or in_window:
                self.ref = float(lag)
                self.p = 0.0
                self.dfast = 0.0
                self.p2 = 0.0
            else:
                self.ref += self.alpha * (lag - self.ref)
                d, self.p = self._norm(self.ref / lag - 1.0, self.p, self.pmin)
                if self.quad:
                    self.dfast += self.alpha_q * (d - self.dfast)
                    q, self.p2 = self._norm(d - self.dfast, self.p2, self.pmin_q)
        self.q = q
        self.delta = d
        return d

"""The learning-gain schedule of the generated firmware (hc_ctrl.c relearn_start / relearn_on_speed),
integer for integer: the repetitive memory learns with k_relearn (the largest robustly stable gain
of its Q) for `revs` master revolutions after a switch into the controller (start) or after the
master's period has moved by more than `speed_rel` from the one the memory learned at; with k_r
otherwise.  step() returns the factor on the learning input e: beta = k_relearn / k_r in a window,
1 outside (generator.reference.blocks.RepetitiveController.learn_gain).  The period's first
estimate sets the learned period without a window (power-on learns with k_r)."""
from __future__ import annotations


class RelearnSchedule:
    def __init__(self, beta: float, revs: int, speed_rel: float, cpr: int):
        self.beta = float(beta)
        self.counts = int(revs) * int(cpr)
        self.speed_rel = float(speed_rel)
        self.reset()

    def reset(self) -> None:
        self.left = 0                   # master counts still learned at k_relearn
        self.lag_learn = 0.0            # the period the memory learns at (0: no estimate yet)

    def start(self, counts: int | None = None) -> None:
        """A window of `counts` master counts (default: the speed trigger's); one in progress is
        extended, never shortened."""
        self.left = max(self.left, self.counts if counts is None else int(counts))

    def step(self, dcount: int, lag: float, valid: bool) -> float:
        """One tick, after the master-lag block: dcount its counts, lag the period in force (the
        dead band applied), valid its estimate covered a revolution."""
        self.left = 0 if dcount >= self.left else self.left - int(dcount)
        if valid:
            if self.lag_learn <= 0.0:
                self.lag_learn = float(lag)
            elif abs(lag - self.lag_learn) > self.speed_rel * self.lag_learn:
                self.lag_learn = float(lag)
                self.start()
        return self.beta if self.left > 0 else 1.0

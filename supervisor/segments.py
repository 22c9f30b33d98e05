"""Controller segments: one row per stretch of time with one feedback controller active and the
master in one speed band.

Why: the paper's point is choosing among the suite for the motion at hand; on the live rig the
operator compares controllers by switching and reading, per segment, its start, duration,
revolutions and the paper's metrics over that segment (max / RMS / cycle-to-cycle, Table III's
definitions).  Each segment has its own CycleTracker (supervisor.cycles), so a segment's figures
are over whole cycles that ran entirely under its controller; a cycle cut by the switch counts in
neither segment's figures (it is still counted as a partial revolution).

Speed bands (issue 29): the master's speed changes the error the cam asks for (its acceleration
grows with the speed squared), so a segment also ends where the master leaves its speed band:
bands of BAND_RPM centred on its multiples (575-625 r/min for 600), left only BAND_HYST_RPM beyond
an edge, so that a ripple (+-2 % at 600 r/min is +-12 r/min) or a speed on an edge does not cut
a segment at every frame.  The speed is the telemetry frame's `master_speed_rps` (the board's own
estimate at the frame's first record); a master slower than TURNING_RPM is "stopped" (band None).
Each row carries its band and the lowest and highest speed seen in it.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .cycles import DT_S, CycleTracker

BAND_RPM = 50.0            # width of a speed band (r/min), centred on its multiples
BAND_HYST_RPM = 5.0        # a band is left this far beyond its edge
TURNING_RPM = 3.0          # slower: the master is stopped (CycleTracker's 0.05 rev/s)


def speed_band(rpm: float, current: float | None = None) -> float | None:
    """The speed band (its centre, r/min) of a master speed; with the band in force `current`,
    that band while the speed stays within its edges plus BAND_HYST_RPM.  None: stopped."""
    if not abs(rpm) >= TURNING_RPM:
        return None
    if current is not None and abs(abs(rpm) - current) <= BAND_RPM / 2 + BAND_HYST_RPM:
        return current
    return float(round(abs(rpm) / BAND_RPM) * BAND_RPM)


@dataclass
class Segment:
    controller: int
    start_index: int
    start_t: float                      # host wall clock of its first sample
    end_index: int = 0                  # last sample seen
    tracker: CycleTracker = field(default_factory=CycleTracker)
    band_rpm: float | None = None       # speed band (centre, r/min; None: master stopped)
    rpm_lo: float | None = None         # lowest and highest master speed seen (r/min)
    rpm_hi: float | None = None

    @property
    def duration_s(self) -> float:
        return (self.end_index - self.start_index) * DT_S

    def row(self) -> dict:
        f = self.tracker.figures or {}
        return {"controller": self.controller, "start_index": self.start_index, "start_t": self.start_t,
                "duration_s": self.duration_s, "revolutions": self.tracker.completed,
                "partial": self.tracker.partial_cycles,
                "max_um": f.get("max_um"), "rms_um": f.get("rms_um"), "c2c_um": f.get("c2c_um"),
                "band_rpm": self.band_rpm, "rpm_lo": self.rpm_lo, "rpm_hi": self.rpm_hi}


class SegmentTracker:
    """Feed (index, error, controller, speed) batches in order; `rows()` for the table, newest last."""

    def __init__(self, keep: int = 32):
        self.segments: deque = deque(maxlen=keep)

    def reset(self) -> None:
        self.segments.clear()

    def feed(self, index: np.ndarray, err: np.ndarray, ctrl: np.ndarray, speed_rps, decimation: int,
             t_wall: float) -> None:
        """speed_rps: the master's speed (rev/s), one for the batch or one per sample."""
        if index.size == 0:
            return
        speed = np.broadcast_to(np.asarray(speed_rps, float), index.shape)
        cuts = set((np.flatnonzero(ctrl[1:] != ctrl[:-1]) + 1).tolist())
        cuts |= set((np.flatnonzero(speed[1:] != speed[:-1]) + 1).tolist())
        seg = self.segments[-1] if self.segments else None
        band = seg.band_rpm if seg is not None else None
        bounds = sorted(cuts)
        for a, b in zip([0, *bounds], [*bounds, index.size]):
            c, rpm = int(ctrl[a]), float(speed[a]) * 60.0
            band = speed_band(rpm, band if seg is not None else None)
            if seg is None or seg.controller != c or seg.band_rpm != band:
                seg = Segment(c, int(index[a]), t_wall, band_rpm=band)
                self.segments.append(seg)
            seg.tracker.feed(index[a:b], err[a:b], float(speed[a]), decimation)
            seg.end_index = int(index[b - 1])
            if band is not None:
                seg.rpm_lo = rpm if seg.rpm_lo is None else min(seg.rpm_lo, rpm)
                seg.rpm_hi = rpm if seg.rpm_hi is None else max(seg.rpm_hi, rpm)

    def rows(self) -> list[dict]:
        return [s.row() for s in self.segments]

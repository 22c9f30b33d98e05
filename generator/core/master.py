"""The master (spindle) axis: the speed range a suite and its firmware serve, the master's motion
profiles (constant of any real r/min, ramp, step, ripple, CSV of time and angle or speed), and
the encoder counts the board reads from it tick by tick.

Units: revolutions and seconds inside (r/min only in names that say so).  A profile is the
master's angle theta(t) in revolutions; the board sees floor(theta(k T) CPR) mod CPR.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .timebase import SAMPLE_RATE_HZ, TICK_S

SPEED_RANGE_RPM = (250.0, 900.0)
"""Master speeds every suite and its firmware serve (r/min).  The low end sets the repetitive
memory (one revolution at 250 r/min is 480 ticks, plus the taps' tail); the high end keeps a
revolution (133.3 ticks at 900 r/min) longer than the plug-in's advance d + m + q plus the
interpolator's two ticks for every controller of the suite (generator.design.plugins.plugins_for_n
refuses otherwise).  Whether the rig can follow the cam at the top speed is the cam check's
question (sim.camcheck, accelerations grow with speed squared), not the controller's."""

PROFILE_KINDS = ("constant", "ramp", "step", "ripple", "csv")


def ticks_per_rev(rpm: float, fs_hz: float = SAMPLE_RATE_HZ) -> float:
    """N = fs 60 / rpm: ticks in one master revolution, a real number."""
    return fs_hz * 60.0 / float(rpm)


def check_speed(rpm_lo: float, rpm_hi: float, rng=SPEED_RANGE_RPM, what: str = "master speed") -> None:
    """InputError (one line) unless [rpm_lo, rpm_hi] lies inside the declared range."""
    lo, hi = rng
    if not (rpm_lo >= lo * (1 - 1e-9) and rpm_hi <= hi * (1 + 1e-9)):
        span = f"{rpm_lo:g} r/min" if rpm_lo == rpm_hi else f"{rpm_lo:g}-{rpm_hi:g} r/min"
        raise InputError(f"{what} {span} is outside the suite's speed range {lo:g}-{hi:g} r/min")


@dataclass(frozen=True)
class MasterProfile:
    """theta(t) of the master, revolutions.  kinds:
      constant  rpm
      ramp      rpm0 -> rpm1 over duration_s, starting at t0_s (constant before and after)
      step      rpm0, then rpm1 from t0_s
      ripple    rpm (1 + amp sin(2 pi f t)), amp a fraction (0.02 = +-2 %), f in Hz
      csv       time_s and angle_deg or rpm columns, linear in between (speed integrated)
    """

    kind: str = "constant"
    rpm0: float = 600.0
    rpm1: float = 600.0
    t0_s: float = 0.0
    duration_s: float = 0.0
    amp: float = 0.0
    freq_hz: float = 0.0
    table_t_s: tuple = ()
    table_rev: tuple = ()

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant"

    def rev(self, t_s) -> np.ndarray:
        """Master angle in revolutions at times t_s (theta(0) = 0)."""
        t = np.asarray(t_s, float)
        w0, w1 = self.rpm0 / 60.0, self.rpm1 / 60.0
        if self.kind == "constant":
            return w0 * t
        if self.kind == "step":
            return np.where(t < self.t0_s, w0 * t, w0 * self.t0_s + w1 * (t - self.t0_s))
        if self.kind == "ramp":
            d = max(self.duration_s, 0.0)
            a = (w1 - w0) / d if d > 0 else 0.0
            tr = np.clip(t - self.t0_s, 0.0, d)
            return w0 * np.minimum(t, self.t0_s) + w0 * tr + 0.5 * a * tr ** 2 + w1 * np.maximum(t - self.t0_s - d, 0.0)
        if self.kind == "ripple":
            wf = 2 * math.pi * self.freq_hz
            return w0 * (t + self.amp * (1 - np.cos(wf * t)) / wf)
        if self.kind == "csv":
            tt, rr = np.asarray(self.table_t_s), np.asarray(self.table_rev)
            slope_end = (rr[-1] - rr[-2]) / (tt[-1] - tt[-2])      # the last speed continues
            return np.where(t <= tt[-1], np.interp(t, tt, rr), rr[-1] + slope_end * (t - tt[-1]))
        raise ValueError(f"unknown master profile kind {self.kind!r}")

    def rpm(self, t_s) -> np.ndarray:
        """Master speed (r/min) at t_s, by central difference of rev (exact for the analytic kinds
        away from their corners)."""
        t = np.asarray(t_s, float)
        h = 1e-5
        return (self.rev(t + h) - self.rev(np.maximum(t - h, 0.0))) / (t + h - np.maximum(t - h, 0.0)) * 60.0

    def speed_bounds(self, duration_s: float) -> tuple[float, float]:
        """Lowest and highest speed (r/min) over [0, duration_s]."""
        if self.kind == "constant":
            return self.rpm0, self.rpm0
        if self.kind == "ripple":
            return self.rpm0 * (1 - abs(self.amp)), self.rpm0 * (1 + abs(self.amp))
        if self.kind in ("ramp", "step"):
            return min(self.rpm0, self.rpm1), max(self.rpm0, self.rpm1)
        t = np.arange(0.0, max(duration_s, TICK_S), TICK_S)
        theta = self.rev(t)
        v = np.diff(theta) / TICK_S * 60.0
        return float(v.min()), float(v.max())

    def counts(self, k0: int, n: int, cpr: int) -> np.ndarray:
        """The master encoder's reading (mod cpr) at ticks k0 .. k0 + n - 1 (uint32)."""
        x = self.rev((k0 + np.arange(n)) * TICK_S) * float(cpr)
        c = np.floor(x + 1e-6).astype(np.int64)                # exact counts stay exact
        return np.mod(c, int(cpr)).astype(np.uint32)

    def label(self) -> str:
        if self.kind == "constant":
            return f"{self.rpm0:g} r/min"
        if self.kind == "ramp":
            return f"ramp {self.rpm0:g}->{self.rpm1:g} r/min in {self.duration_s:g} s from {self.t0_s:g} s"
        if self.kind == "step":
            return f"step {self.rpm0:g}->{self.rpm1:g} r/min at {self.t0_s:g} s"
        if self.kind == "ripple":
            return f"{self.rpm0:g} r/min +-{100 * self.amp:g} % at {self.freq_hz:g} Hz"
        return f"CSV master ({len(self.table_t_s)} rows)"


def constant(rpm: float) -> MasterProfile:
    _positive(rpm, "master speed")
    return MasterProfile("constant", float(rpm), float(rpm))


def _positive(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or not x > 0:
        raise InputError(f"{what} must be a positive number, got {x!r}")
    return float(x)


def _num(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"--master: {what} must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise InputError(f"--master: {what} must be finite, got {text!r}")
    return v


def parse_master(spec: str) -> MasterProfile:
    """'600', 'ramp:300:600:10[:T0]', 'step:300:600:T0', 'ripple:600:0.02:2', 'csv:PATH'."""
    s = str(spec).strip()
    parts = s.split(":")
    kind = parts[0].lower()
    try:
        if len(parts) == 1:
            return constant(_positive(_num(s, "speed (r/min)"), "--master: speed (r/min)"))
        if kind == "csv":
            return load_master_csv(s[4:])
        vals = [_num(p, f"field {i + 1}") for i, p in enumerate(parts[1:])]
        if kind == "ramp" and len(vals) in (3, 4):
            r0, r1, d = vals[:3]
            t0 = vals[3] if len(vals) == 4 else 0.0
            _positive(r0, "--master ramp: start speed")
            _positive(r1, "--master ramp: end speed")
            _positive(d, "--master ramp: duration (s)")
            if t0 < 0:
                raise InputError(f"--master ramp: start time must be >= 0 s, got {t0:g}")
            return MasterProfile("ramp", r0, r1, t0, d)
        if kind == "step" and len(vals) == 3:
            r0, r1, t0 = vals
            _positive(r0, "--master step: first speed")
            _positive(r1, "--master step: second speed")
            if t0 < 0:
                raise InputError(f"--master step: time must be >= 0 s, got {t0:g}")
            return MasterProfile("step", r0, r1, t0)
        if kind == "ripple" and len(vals) == 3:
            r0, a, f = vals
            _positive(r0, "--master ripple: mean speed")
            if not 0 <= a < 0.5:
                raise InputError(f"--master ripple: amplitude is a fraction in [0, 0.5), got {a:g}")
            _positive(f, "--master ripple: frequency (Hz)")
            return MasterProfile("ripple", r0, r0, amp=a, freq_hz=f)
    except InputError:
        raise
    raise InputError(f"--master: expected R/MIN, ramp:R0:R1:SECONDS[:T0], step:R0:R1:T0, "
                     f"ripple:R:FRACTION:HZ or csv:PATH, got {spec!r}")


def load_master_csv(path) -> MasterProfile:
    """CSV with header time_s,angle_deg (unwrapped, ascending) or time_s,rpm (speed, integrated)."""
    from .csvrows import numeric_rows
    path = Path(path)
    try:
        fh = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot open master profile ({exc.strerror})") from None
    with fh:
        head = fh.readline().strip().lstrip("\ufeff").replace(" ", "").lower()
        fh.seek(0)
        if head == "time_s,angle_deg":
            cols = ("time_s", "angle_deg")
        elif head == "time_s,rpm":
            cols = ("time_s", "rpm")
        else:
            raise InputError(f"{path}: master profile header must be time_s,angle_deg or time_s,rpm, found {head!r}")
        rows = [(lineno, a, b) for lineno, (a, b), _ in numeric_rows(fh, path, cols, strip_bom=True)]
    if len(rows) < 2:
        raise InputError(f"{path}: a master profile needs at least 2 rows")
    t = np.array([r[1] for r in rows])
    v = np.array([r[2] for r in rows])
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise InputError(f"{path}: NaN or infinite value in the master profile")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise InputError(f"{path}: row {rows[bad[0] + 1][0]}: time must ascend")
    if abs(t[0]) > 1e-12:
        raise InputError(f"{path}: row {rows[0][0]}: the first time must be 0 s, found {t[0]:g}")
    if cols[1] == "rpm":
        if np.any(v <= 0):
            raise InputError(f"{path}: row {rows[int(np.argmax(v <= 0))][0]}: speed must be > 0 r/min")
        tf = np.union1d(t, np.arange(0.0, t[-1], TICK_S))     # speed linear between rows: integrate per tick
        vf = np.interp(tf, t, v)
        rev = np.r_[0.0, np.cumsum(0.5 * (vf[1:] + vf[:-1]) / 60.0 * np.diff(tf))]
        t = tf
    else:
        rev = (v - v[0]) / 360.0
        back = np.flatnonzero(np.diff(rev) <= 0)
        if back.size:
            raise InputError(f"{path}: row {rows[back[0] + 1][0]}: angle must ascend (unwrapped, the master turns forward)")
    return MasterProfile("csv", table_t_s=tuple(t.tolist()), table_rev=tuple(rev.tolist()))

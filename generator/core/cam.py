"""Cam profiles as actuator displacement against spindle angle, and the electronic-cam reference.

In noncircular turning the tool follows the lobe's polar radius, x(theta) = rho(theta) - R_b,
so a profile is a periodic sequence of N displacements (metres) per spindle revolution.  The
built-in lobe reproduces the paper's test cam (Sec. VI): 9.4 mm, 1.2 m/s, 1000 m/s^2 at 600 r/min,
about 20 harmonics.  Speed and acceleration come from the spectral derivative of the periodic
sequence, which is exact for a band-limited profile.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from . import paper
from .csvrows import numeric_rows
from .errors import InputError
from .timebase import SAMPLE_RATE_HZ

FS_HZ = SAMPLE_RATE_HZ              # controller sampling rate (paper Sec. VI)
DEFAULT_RPM = paper.RPM             # spindle speed of the paper's tests -> N = 200
PAPER_SCALES = paper.SCALES
CSV_HEADER = ("angle_deg", "lift_mm")

# Synthesised lobe: a circular-arc cam (base R_b, nose R_n, flanks R_f tangent to both), low-passed
# by a window flat to harmonic 20 with a raised-cosine roll-off that is zero from harmonic 27, then
# shifted to start at 0 and scaled to 9.4 mm.  R_b is the paper-class 17.5 mm; R_n and R_f are
# fitted (fit_lobe) so the *band-limited* lobe keeps 1.2 m/s and 1000 m/s^2: a pure arc cam with
# R_n = 4.17 mm, R_f = 54 mm has them only because of its curvature jumps (k^-3 spectrum).
LIFT_M = paper.CAM_LIFT_M
MAX_SPEED_M_S = paper.CAM_MAX_SPEED_M_S
MAX_ACCEL_M_S2 = paper.CAM_MAX_ACCEL_M_S2
BASE_RADIUS_M = 17.5e-3
NOSE_RADIUS_M = 1.37599e-3          # fitted by fit_lobe(); tests check the fit reproduces these
FLANK_RADIUS_M = 43.6279e-3
FLAT_HARMONICS = 20
ZERO_FROM_HARMONIC = 27
_DENSE = 4096                       # dense polar sampling of the arc cam before filtering


@dataclass(frozen=True)
class CamKinematics:
    """Figures of a periodic profile; harmonic counts are of the AC part (mean removed)."""

    max_disp_m: float           # max - min of the profile
    max_speed_m_s: float        # max |dx/dt|
    max_accel_m_s2: float       # max |d2x/dt2|
    n_harmonics: int            # smallest K whose harmonics 1..K hold 99.9 % of displacement energy
    n_harmonics_accel: int      # same for the acceleration signal (weights k^4: sees the nose)
    highest_harmonic: int       # highest harmonic with amplitude > 1e-6 of the largest


def arc_cam_lift(theta, r_base=BASE_RADIUS_M, r_nose=NOSE_RADIUS_M, r_flank=FLANK_RADIUS_M,
                 lift=LIFT_M):
    """Polar radius minus base radius of a symmetric circular-arc cam, nose at theta = 0."""
    d = r_base + lift - r_nose                      # cam centre to nose centre
    a, c = r_flank - r_base, r_flank - r_nose       # flank centre to cam centre / to nose centre
    xf = (a * a - c * c + d * d) / (2 * d)
    if not (r_nose < r_base < r_flank) or a * a <= xf * xf:
        raise ValueError(f"no tangent circular-arc cam with R_b={r_base}, R_n={r_nose}, R_f={r_flank}")
    cf = np.array([xf, -math.sqrt(a * a - xf * xf)])     # centre of the upper flank arc
    cn = np.array([d, 0.0])
    t_base = math.atan2(-cf[1], -cf[0])                   # flank meets base circle here
    pn = cf + r_flank * (cn - cf) / np.linalg.norm(cn - cf)
    t_nose = math.atan2(pn[1], pn[0])                     # flank meets nose arc here
    t = np.abs(np.mod(np.asarray(theta, float) + np.pi, 2 * np.pi) - np.pi)
    u = np.stack([np.cos(t), np.sin(t)], axis=-1)

    def ray(centre, radius):                              # far intersection of the ray with a circle
        uc = u @ centre
        return uc + np.sqrt(np.maximum(uc * uc - centre @ centre + radius * radius, 0.0))

    rho = np.where(t <= t_nose, ray(cn, r_nose), np.where(t <= t_base, ray(cf, r_flank), r_base))
    return rho - r_base


def _lobe_window(k):
    k = np.asarray(k, float)
    roll = 0.5 * (1 + np.cos(np.pi * (k - FLAT_HARMONICS) / (ZERO_FROM_HARMONIC - FLAT_HARMONICS)))
    return np.where(k <= FLAT_HARMONICS, 1.0, np.where(k < ZERO_FROM_HARMONIC, roll, 0.0))


def _lobe(n, r_nose, r_flank):
    if n < 2 * ZERO_FROM_HARMONIC:
        raise ValueError(f"n={n} points cannot hold the lobe's {ZERO_FROM_HARMONIC - 1} harmonics "
                         f"(need n >= {2 * ZERO_FROM_HARMONIC})")
    theta = 2 * np.pi * np.arange(_DENSE) / _DENSE
    spec = np.fft.rfft(arc_cam_lift(theta - np.pi, r_nose=r_nose, r_flank=r_flank))  # nose at 180 deg
    kmax = ZERO_FROM_HARMONIC
    lobe = spec[:kmax] * _lobe_window(np.arange(kmax))
    dense = np.fft.irfft(lobe, _DENSE)              # offset and scale from the continuous profile
    lo, hi = dense.min(), dense.max()
    out = np.zeros(n // 2 + 1, complex)
    out[:kmax] = lobe * (n / _DENSE)
    x = np.fft.irfft(out, n)
    return (x - lo) * (LIFT_M / (hi - lo))


def synth_cam(n: int = 200) -> np.ndarray:
    """The paper-class automotive lobe, n samples a revolution (m), base circle at 0, nose at 180 deg."""
    return _lobe(int(n), NOSE_RADIUS_M, FLANK_RADIUS_M)


def fit_lobe(n: int = 200, rev_per_s: float = DEFAULT_RPM / 60):
    """Fit (R_n, R_f) so the band-limited lobe has the target speed and acceleration; returns metres."""
    from scipy.optimize import least_squares

    def resid(p):
        k = cam_kinematics(_lobe(n, p[0] * 1e-3, p[1] * 1e-3), rev_per_s)
        return [k.max_speed_m_s / MAX_SPEED_M_S - 1, k.max_accel_m_s2 / MAX_ACCEL_M_S2 - 1]

    sol = least_squares(resid, [NOSE_RADIUS_M * 1e3, FLANK_RADIUS_M * 1e3], bounds=([0.1, 18], [15, 500]),
                        xtol=1e-12, ftol=1e-12)
    return sol.x[0] * 1e-3, sol.x[1] * 1e-3


def _count(energy, frac=0.999):
    c = np.cumsum(energy)
    return int(np.searchsorted(c, frac * c[-1]) + 1) if c[-1] > 0 else 0


def cam_kinematics(profile_m, rev_per_s: float) -> CamKinematics:
    """Max displacement, |speed|, |acceleration| (on the samples) and harmonic counts of a periodic profile."""
    x = np.asarray(profile_m, float)
    if x.ndim != 1 or x.size < 4 or not np.all(np.isfinite(x)):
        raise ValueError("profile must be a finite 1-D sequence of at least 4 samples")
    if not rev_per_s > 0:
        raise ValueError(f"rev_per_s must be > 0, got {rev_per_s}")
    n = x.size
    spec = np.fft.rfft(x)
    k = np.arange(spec.size)
    w = 2 * np.pi * rev_per_s * k                  # rad/s of each harmonic
    d1 = 1j * w * spec
    if n % 2 == 0:
        d1[-1] = 0.0                               # Nyquist bin has no defined derivative sign
    v = np.fft.irfft(d1, n)
    a = np.fft.irfft(-(w ** 2) * spec, n)
    amp = np.abs(spec[1:])
    weight = np.full(amp.size, 2.0)
    if n % 2 == 0:
        weight[-1] = 1.0
    e_disp = weight * amp ** 2
    e_acc = e_disp * k[1:].astype(float) ** 4
    big = np.flatnonzero(amp > 1e-6 * amp.max()) if amp.max() > 0 else np.array([-1])
    return CamKinematics(float(np.ptp(x)), float(np.abs(v).max()), float(np.abs(a).max()),
                         _count(e_disp), _count(e_acc), int(big[-1] + 1))


# ---------------------------------------------------------------------------------------------
# User cam files
# ---------------------------------------------------------------------------------------------
ANGLE_TOL_DEG = 1e-6
PERIODIC_TOL_MM = 1e-3      # 1 um: below any tracking error worth reporting


def _check_revolution(path, angles, linenos) -> None:
    """Both loaders' rule for the master angles of one revolution: the first at 0 deg, none past
    360 deg (ascending is checked where the rows are read)."""
    if abs(angles[0]) > ANGLE_TOL_DEG:
        raise InputError(f"{path}: row {linenos[0]}: first angle must be 0 deg (one revolution [0,360)), "
                         f"found {angles[0]:g}")
    if angles[-1] > 360 + ANGLE_TOL_DEG:
        raise InputError(f"{path}: row {linenos[-1]}: angle {angles[-1]:g} deg is beyond one revolution (max 360)")


def load_cam_csv(path, n: int = 200, max_harmonic: int | None = None) -> np.ndarray:
    """Read a user cam (angle_deg,lift_mm over one revolution) and resample it to n points (m).

    Angles start at 0 and ascend strictly; the last is below 360 (then the end wraps to the
    start) or exactly 360 (then its lift must equal the first within 1 um and the row is dropped);
    the gap left before 360 may not exceed twice the median spacing.  Uniform angles are resampled
    by Fourier interpolation, others by a periodic cubic spline.

    Discontinuity criterion (Bernstein's inequality): a profile band-limited to K harmonics whose
    distance from mid-range is at most A (taken as half the sampled range) has |x'| <= K A and
    |x''| <= K^2 A (per radian).  Neighbours dtheta apart may then differ by at most K A dtheta, and
    twice the second divided difference over three neighbours (= x'' somewhere between them) may not
    exceed K^2 A.  A row breaking either cannot come from any profile band-limited to
    K = max_harmonic (default n // 4, half the Nyquist harmonic of the target resolution) and is
    rejected as a discontinuity.  The second test is the sharp one for finely sampled files (a 2 mm
    step in 0.5 deg rows of the 9.4 mm cam); on coarse files only gross jumps can be told apart
    from fast motion.
    """
    path = Path(path)
    n = int(n)
    if n < 16:
        raise InputError(f"{path}: target resolution n={n} must be >= 16 points per revolution")
    kmax = n // 4 if max_harmonic is None else int(max_harmonic)
    try:
        fh = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot open cam file ({exc.strerror})") from None
    angles, lifts, linenos = [], [], []
    with fh:
        for lineno, (ang, lift), row in numeric_rows(fh, path, CSV_HEADER, strip_bom=True):
            if not (math.isfinite(ang) and math.isfinite(lift)):
                raise InputError(f"{path}: row {lineno}: NaN or infinite value in {','.join(row)}")
            if angles and ang <= angles[-1]:
                raise InputError(f"{path}: row {lineno}: angles must ascend ({ang:g} deg after {angles[-1]:g} deg)")
            angles.append(ang)
            lifts.append(lift)
            linenos.append(lineno)
    if not angles:
        raise InputError(f"{path}: no data rows after the header")
    _check_revolution(path, angles, linenos)
    if abs(angles[-1] - 360) <= ANGLE_TOL_DEG:
        if len(angles) > 1 and abs(lifts[-1] - lifts[0]) > PERIODIC_TOL_MM:
            raise InputError(f"{path}: row {linenos[-1]}: not periodic: lift at 360 deg is {lifts[-1]:g} mm "
                             f"but {lifts[0]:g} mm at 0 deg (tolerance {PERIODIC_TOL_MM:g} mm)")
        angles, lifts, linenos = angles[:-1], lifts[:-1], linenos[:-1]
    if len(angles) < 16:
        raise InputError(f"{path}: too short: {len(angles)} points in the revolution, need at least 16")
    ang = np.array(angles)
    lift = np.array(lifts)
    closed = np.append(ang, 360.0)
    step = np.diff(closed)
    med = float(np.median(step[:-1]))
    if step[-1] > 2 * med + ANGLE_TOL_DEG:
        raise InputError(f"{path}: row {linenos[-1]}: angles do not cover the revolution: last at {ang[-1]:g} deg "
                         f"leaves a {step[-1]:g} deg gap before 360 (median spacing {med:g} deg)")
    _check_continuity(path, np.radians(closed), np.append(lift, lift[0]), linenos, kmax)
    _check_jumps(path, ang, lift, linenos)
    return _resample(ang, lift, n) * 1e-3


POLY5_HEADER = ("angle_deg", "lift_mm", "vel_mm_per_deg", "acc_mm_per_deg2")
C2_TOL = 1e-9


def cam_file_header(path) -> tuple:
    """The header row of a cam CSV (stripped), to choose its format; an InputError if unreadable."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            first = fh.readline()
    except OSError as exc:
        raise InputError(f"{path}: cannot open cam file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: row 1: not UTF-8 text; expected a CSV file") from None
    return tuple(c.strip().lstrip("\ufeff") for c in first.strip().split(","))


def load_cam_file(path, n: int = 200, max_harmonic: int | None = None) -> np.ndarray:
    """A cam in either format, resampled to n points a revolution (m): angle_deg,lift_mm points
    (equidistant or not: load_cam_csv) or angle_deg,lift_mm,vel_mm_per_deg,acc_mm_per_deg2 points
    joined by quintic segments (load_cam_poly5)."""
    if cam_file_header(path) == POLY5_HEADER:
        return load_cam_poly5(path, n)
    return load_cam_csv(path, n, max_harmonic)


def quintic(x0, v0, a0, x1, v1, a1, h):
    """Coefficients c0..c5 (ascending powers of t in [0, h]) of the quintic with position,
    velocity and acceleration x0, v0, a0 at t = 0 and x1, v1, a1 at t = h."""
    d = x1 - x0 - v0 * h - 0.5 * a0 * h * h
    dv = v1 - v0 - a0 * h
    da = a1 - a0
    c3 = (10 * d - 4 * dv * h + 0.5 * da * h * h) / h ** 3
    c4 = (-15 * d + 7 * dv * h - da * h * h) / h ** 4
    c5 = (6 * d - 3 * dv * h + 0.5 * da * h * h) / h ** 5
    return np.array([x0, v0, 0.5 * a0, c3, c4, c5])


def load_cam_poly5(path, n: int = 200) -> np.ndarray:
    """Read a cam of points with lift, slope and curvature (angle_deg, lift_mm, vel_mm_per_deg,
    acc_mm_per_deg2; TwinCAT / PLCopen XYVA points) and sample the periodic piecewise quintic
    through them at n points a revolution (m).

    Each segment matches position, first and second derivative at both its ends, so the profile
    is C2 (continuous acceleration at the master's any constant speed: a = x'' w^2) wherever the
    points are given; the revolution closes on the first point (a last row at 360 deg must repeat
    it within 1e-9, else it is an error: the cam would jump in acceleration once a revolution)."""
    from .csvrows import numeric_rows
    path = Path(path)
    n = int(n)
    if n < 16:
        raise InputError(f"{path}: target resolution n={n} must be >= 16 points per revolution")
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(numeric_rows(fh, path, POLY5_HEADER, strip_bom=True))
    if len(rows) < 2:
        raise InputError(f"{path}: a poly5 cam needs at least 2 points")
    vals = np.array([r[1] for r in rows], float)
    lines = [r[0] for r in rows]
    if not np.all(np.isfinite(vals)):
        bad = int(np.argmax(~np.all(np.isfinite(vals), axis=1)))
        raise InputError(f"{path}: row {lines[bad]}: NaN or infinite value")
    ang = vals[:, 0]
    step = np.flatnonzero(np.diff(ang) <= 0)
    if step.size:
        raise InputError(f"{path}: row {lines[step[0] + 1]}: angles must ascend")
    _check_revolution(path, ang, lines)
    if abs(ang[-1] - 360) <= ANGLE_TOL_DEG:
        gap = np.abs(vals[-1, 1:] - vals[0, 1:])
        scale = np.maximum(np.abs(vals[:, 1:]).max(axis=0), 1e-12)
        if np.any(gap > C2_TOL * np.maximum(scale, 1.0)):
            what = ("lift", "slope", "curvature")[int(np.argmax(gap / scale))]
            raise InputError(f"{path}: row {lines[-1]}: not C2-periodic: {what} at 360 deg differs from 0 deg "
                             f"(lift {vals[-1, 1]:g}/{vals[0, 1]:g} mm, slope {vals[-1, 2]:g}/{vals[0, 2]:g} mm/deg, "
                             f"curvature {vals[-1, 3]:g}/{vals[0, 3]:g} mm/deg^2)")
        vals = vals[:-1]
    knots = np.append(vals[:, 0], 360.0)
    pts = np.vstack([vals[:, 1:], vals[:1, 1:]])
    theta = 360.0 * np.arange(n) / n
    seg = np.searchsorted(knots, theta, side="right") - 1
    out = np.empty(n)
    for i in range(knots.size - 1):
        h = knots[i + 1] - knots[i]
        c = quintic(*pts[i], *pts[i + 1], h)
        sel = seg == i
        t = theta[sel] - knots[i]
        out[sel] = np.polyval(c[::-1], t)
    return out * 1e-3


JUMP_RATIO = 1.2
JUMP_FLOOR_MM = 0.02


def _check_jumps(path, ang_deg, lift_mm, linenos):
    """Refuse steps and spikes, whatever the row spacing and the cam's size.

    On rows that resolve a smooth profile, the change of slope from row to row (the second
    difference) varies slowly: its own change (the third difference) is a fraction of its largest
    value, about k h for harmonic k and row spacing h (0.33 for the built-in lobe in 200 rows,
    0.19 in 1-degree rows, 0.96 in 10-degree rows).  A step makes the second difference flip from
    +s to -s between neighbours (ratio 2), a one-row spike from s to -2s (ratio 1.5), whatever
    their size or the spacing: a third difference above JUMP_RATIO times the largest second
    difference is a jump, provided that second difference exceeds JUMP_FLOOR_MM (20 um, far
    above a measured cam's noise).  Non-uniform rows are compared as slopes times the median
    spacing."""
    th = np.append(ang_deg, 360.0)
    h = np.diff(th)
    x = np.asarray(lift_mm, float)
    dx = np.diff(np.append(x, x[0]))
    hm = float(np.median(h))
    d1 = dx / h * hm                                  # row-to-row change at the median spacing
    d2 = np.roll(d1, -1) - d1                         # at row i+1
    d3 = np.roll(d2, -1) - d2
    big = float(np.max(np.abs(d2)))
    if big <= JUMP_FLOOR_MM:
        return
    i = int(np.argmax(np.abs(d3)))
    if abs(d3[i]) <= JUMP_RATIO * big:
        return
    m = x.size
    j = max(range(i, i + 3), key=lambda k: abs(dx[k % m])) % m   # the largest change nearby
    prev, nxt = dx[(j - 1) % m], dx[(j + 1) % m]
    raise InputError(f"{path}: row {linenos[(j + 1) % m]}: jump: the lift changes by {dx[j]:+.4g} mm over "
                     f"{h[j]:.4g} deg where the neighbouring rows change by {prev:+.4g} and {nxt:+.4g} mm "
                     f"(a step or spike no cam can follow; smooth the file or sample it more finely)")


def _check_continuity(path, th, x, linenos, kmax):
    """Bernstein bounds on first and second differences of the closed (wrapped) profile th, x."""
    amp = float(np.ptp(x)) / 2
    h = np.diff(th)
    dx = np.diff(x)
    m = len(linenos)

    def row(i):                                         # the closing point (index m) is row 0 again
        return linenos[i % m]

    allowed1 = kmax * amp * h * (1 + 1e-9)
    slope = dx / h
    curv = 2 * (np.roll(slope, -1) - slope) / (np.roll(h, -1) + h)   # x'' near point i+1
    allowed2 = kmax ** 2 * amp * (1 + 1e-9)
    r1 = np.abs(dx) / np.where(allowed1 > 0, allowed1, np.inf)
    r2 = np.abs(curv) / allowed2 if allowed2 > 0 else np.zeros_like(curv)
    if r1.max() <= 1 and r2.max() <= 1:
        return
    if r1.max() > 1:
        i = int(np.argmax(r1))
    else:                                               # worst curvature at i+1: blame its larger step
        c = int(np.argmax(r2))
        i = c if abs(dx[c]) >= abs(dx[(c + 1) % m]) else (c + 1) % m
    raise InputError(f"{path}: row {row(i + 1)}: discontinuous: lift jumps {dx[i]:+.6g} mm from row {row(i)} "
                     f"over {np.degrees(h[i]):.4g} deg, more than any profile of <= {kmax} harmonics with this "
                     f"range allows (Bernstein bound; smooth the file or sample it more finely)")


def _resample(ang_deg, values, n):
    m = ang_deg.size
    uniform = np.allclose(ang_deg, 360.0 * np.arange(m) / m, rtol=0, atol=1e-9 * 360)
    if uniform:
        return fourier_resample(values, n)
    from scipy.interpolate import CubicSpline

    spline = CubicSpline(np.append(ang_deg, 360.0), np.append(values, values[0]), bc_type="periodic")
    return spline(360.0 * np.arange(n) / n)


def fourier_resample(x, n: int) -> np.ndarray:
    """Periodic band-limited resampling of one revolution to n points (exact if band-limited below both Nyquists)."""
    from scipy.signal import resample

    x = np.asarray(x, float)
    return x.copy() if n == x.size else np.asarray(resample(x, n), float)


# ---------------------------------------------------------------------------------------------
# Electronic cam reference
# ---------------------------------------------------------------------------------------------
def points_per_rev(rpm: float, fs_hz: float = FS_HZ) -> int:
    """N = fs * 60 / rpm, which must be an integer so one revolution is a whole number of samples."""
    if not (isinstance(rpm, (int, float)) and math.isfinite(rpm) and rpm > 0):
        raise InputError(f"master speed must be a positive number of r/min, got {rpm!r}")
    ratio = Fraction(fs_hz * 60).limit_denominator(10 ** 6) / Fraction(rpm).limit_denominator(10 ** 6)
    n = round(float(ratio))
    if n < 16 or abs(float(ratio) - n) > 1e-9 * max(n, 1):
        raise InputError(f"master speed {rpm:g} r/min gives {float(ratio):.6g} samples per revolution at "
                         f"{fs_hz:g} Hz; it must be a whole number >= 16 (e.g. 600 r/min -> 200, 300 -> 400)")
    return n


class CamReference:
    """Reference r[k] = scale * profile(master angle), master at constant speed (electronic cam).

    The profile (any length, one revolution, metres) is Fourier-resampled to N = fs 60 / rpm
    points, so sample k is at master angle 2 pi k / N.
    """

    def __init__(self, profile_m=None, rpm: float = DEFAULT_RPM, scale: float = 1.0, fs_hz: float = FS_HZ):
        if not (isinstance(scale, (int, float)) and math.isfinite(scale) and 0 < scale <= 1):
            raise InputError(f"cam scale must be in (0, 1] (paper uses {PAPER_SCALES}), got {scale!r}")
        self.n = points_per_rev(rpm, fs_hz)
        base = synth_cam(200) if profile_m is None else np.asarray(profile_m, float)
        if base.ndim != 1 or base.size < 16 or not np.all(np.isfinite(base)):
            raise InputError("cam profile must be a finite 1-D sequence of >= 16 points")
        self.rpm, self.scale, self.fs_hz = float(rpm), float(scale), float(fs_hz)
        self._m = base.size
        self._spec = np.fft.rfft(base) / base.size          # for evaluation at any master angle
        self.samples = fourier_resample(base, self.n) * self.scale
        self.samples.setflags(write=False)

    @property
    def rev_per_s(self) -> float:
        return self.rpm / 60.0

    def at_angle(self, theta_rad) -> np.ndarray:
        """Band-limited reference at master angles (rad), for a master that does not move uniformly."""
        th = np.asarray(theta_rad, float)
        k = np.arange(self._spec.size)
        c = self._spec.copy()
        c[1:] *= 2
        if self._m % 2 == 0:
            c[-1] /= 2                                      # Nyquist term is a single cosine
        return self.scale * np.real(np.exp(1j * np.multiply.outer(th, k)) @ c)

    def sequence(self, n_samples: int, start: int = 0) -> np.ndarray:
        """r[start .. start + n_samples - 1] at constant master speed (periodic in N)."""
        if n_samples < 0:
            raise ValueError(f"n_samples must be >= 0, got {n_samples}")
        return self.samples[(start + np.arange(n_samples)) % self.n].copy()

    def preview(self, k: int, p: int) -> np.ndarray:
        """Future samples r[k+1 .. k+p], what the ZPETC needs at step k."""
        return self.sequence(p, k + 1)

    def kinematics(self) -> CamKinematics:
        return cam_kinematics(self.samples, self.rev_per_s)

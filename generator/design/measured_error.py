"""What the measurement resolves: the FRF file's standard errors in the design (eqs. 3-5).

The analyzer reports each point's standard error from segment averages (sim.analyzer); relative to
the response it is a few per cent up to the hydraulic mode and grows past 100 % at 450-500 Hz for
the 0.5 mm sweep, where the response is small and the LVDT noise is not.  Without it, the fit error
at those points (noise, not plant) set W_r of eq. (5) for the whole band: a 2nd-order W_r rising
to M = 2.5 at 500 Hz stands at 0.1-0.2 at 150-200 Hz, where condition (8) binds, against a
resolved mismatch of 0.02-0.04.

  * Nominal fit: each point's weight is divided by (M + 0.05 + r), r the largest relative standard
    error of the range's responses there (generator.design.fitting._weights): where the data disagree or
    the measurement cannot resolve, model error matters less.
  * W_r: a response's deviation from the nominal model, |P_i/P_o - 1|, counts towards M only where
    it exceeds K_RESOLVED standard errors (relative to |P_o|); elsewhere the measurement cannot
    tell it from noise and the point does not set the bound (it keeps the floor, so W_r's
    objective still wants W_r small there).  Beyond the band the bound stays at the largest
    resolved M of the top octave.
A file without standard errors gives exactly the former design (every point resolved).
"""
from __future__ import annotations

import numpy as np

K_RESOLVED = 2.0
"""A deviation is resolved when it exceeds this many standard errors (two-sided 95 %)."""


def nominal_rel_std_err(sub) -> np.ndarray | None:
    """Largest relative standard error of the range's responses at each frequency (None: none in file)."""
    r = sub.rel_std_err()
    if r is None:
        return None
    return np.nan_to_num(np.nanmax(np.where(np.isnan(r), 0.0, r), axis=0), nan=0.0)


def resolved_uncertainty(sub, p_fit: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(M over resolved deviations at each point (0 where none is), resolved mask, band-edge level).

    The band-edge level is the largest resolved M over the top octave (W_r's assumption beyond
    the measured band); without standard errors it is M at the last point, as before."""
    from .nominal import uncertainty

    dev = np.abs(np.atleast_2d(sub.response) / p_fit - 1.0)
    if sub.std_err is None:
        m = uncertainty(sub.response, p_fit)
        return m, np.ones(m.size, bool), float(m[-1])
    noise = np.nan_to_num(np.asarray(sub.std_err, float), nan=0.0) / np.abs(p_fit)
    ok = dev > K_RESOLVED * noise
    m = np.max(np.where(ok, dev, 0.0), axis=0)
    resolved = np.any(ok, axis=0)
    top = np.asarray(sub.freqs_hz) >= 0.5 * float(sub.freqs_hz[-1])
    edge = float(np.max(m[top])) if np.any(resolved & top) else float(np.max(m))
    return m, resolved, edge


ANALYZER_WINDOW_S = 0.25
"""The analyzer's integration window at each frequency (at least 2 periods): what turns a point's
standard error into a noise density.  It is the analyzer's setting (sim.analyzer.SweepSettings:
measure_min_s, measure_periods), not the rig's; a file from another analyzer needs its own."""
ANALYZER_MIN_PERIODS = 2


def output_noise(frf):
    """The non-repeating output error the sweeps measured, as a one-sided PSD (m^2/Hz) at each
    frequency, or None for a file without standard errors.

    A point's standard error se (segment averages over a window of duration T) is that of the
    fundamental of whatever does not repeat segment to segment: E |Y|^2 = 2 G / T for a one-sided
    PSD G, so G = (se A)^2 T / 2 with A the drive amplitude (the response is output over drive,
    both in m).  Two parts are told apart by how they follow the drive, sweep by sweep: the
    additive part (the pump's ripple, the LVDT noise) is the same in every sweep, and the part
    that grows with the drive (on the default rig se A rises 3-10x from 0.5 to 5 mm at 10-65 Hz and
    near 150 Hz: the drive's own response still settling, which a steady cam motion repeats)
    is proportional to A.  Per frequency, (se_i A_i)^2 = n^2 + c^2 A_i^2 is fitted over the file's
    sweeps (non-negative least squares; all amplitudes and conditions) and n^2 T / 2 is the PSD.
    A file of one sweep cannot tell them apart: all of it counts as additive."""
    from scipy.optimize import nnls

    from .plugins import NoiseRecord
    if frf.std_err is None:
        return None
    f = np.asarray(frf.freqs_hz, float)
    t_w = np.maximum(ANALYZER_WINDOW_S, ANALYZER_MIN_PERIODS / f)
    se = np.asarray(frf.std_err, float)
    a_m = np.asarray(frf.amplitudes_mm, float) * 1e-3
    y = (se * a_m[:, None]) ** 2
    n2 = np.zeros(f.size)
    for k in range(f.size):
        ok = np.isfinite(y[:, k])
        if not np.any(ok):
            continue
        if np.unique(a_m[ok]).size < 2:
            n2[k] = float(np.mean(y[ok, k]))
            continue
        x = np.column_stack([np.ones(ok.sum()), a_m[ok] ** 2])
        n2[k] = nnls(x, y[ok, k])[0][0]
    if not np.any(n2 > 0):
        return None
    return NoiseRecord(f, n2 * t_w / 2)

"""Swept-sine signal analyzer: measures x_amLVDT / v_3m of the rig as the paper's Fig. 2.

Each frequency gets a fixed-amplitude continuous sine from the generator; after the transient has
settled, the fundamental of the LVDT output and of the drive are taken by correlation over a whole
number of periods (the analyzer's integration), and their ratio is the response.  Frequencies are
nudged so that the integration window holds an exact whole number of periods at the 2 kHz sampling.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from sim.rig import Rig
from sim.rigparams import RigParams

DEFAULT_AMPLITUDES_MM = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)


@dataclass(frozen=True)
class SweepSettings:
    """How long the analyzer waits and integrates at each frequency."""

    f_min_hz: float = 1.0
    f_max_hz: float = 500.0
    n_freq: int = 64
    settle_periods: float = 2.0
    settle_min_s: float = 0.05
    measure_periods: int = 2
    measure_min_s: float = 0.25


def frequency_grid(settings: SweepSettings) -> np.ndarray:
    """Log-spaced grid from f_min to f_max (inclusive)."""
    if settings.n_freq < 2 or not 0 < settings.f_min_hz < settings.f_max_hz:
        raise ValueError("frequency grid needs n_freq >= 2 and 0 < f_min < f_max")
    return np.geomspace(settings.f_min_hz, settings.f_max_hz, settings.n_freq)


def _window(f_hz: float, dt: float, settings: SweepSettings) -> tuple[int, int, float]:
    """(periods, samples, exact frequency) for an integration window of whole periods."""
    periods = max(settings.measure_periods, int(np.ceil(settings.measure_min_s * f_hz)))
    samples = int(round(periods / (f_hz * dt)))
    return periods, samples, periods / (samples * dt)


def fundamental(y: np.ndarray, f_hz: float, dt: float, t: np.ndarray) -> complex:
    """Complex amplitude of the f_hz component of y sampled at times t (whole periods)."""
    return 2.0 / y.size * np.sum(y * np.exp(-2j * np.pi * f_hz * t))


SEGMENTS = 8
"""Segments of whole periods the integration window is split into for the standard error."""


def segment_std_err(y: np.ndarray, u: np.ndarray, f_hz: float, dt: float, t: np.ndarray,
                    periods: int) -> float:
    """Standard error of the response y/u at f_hz from segment averages: the window (whole
    periods) split into min(SEGMENTS, periods) runs of whole periods, the response taken in each,
    and the standard error of their mean, sqrt(sum |h_j - mean|^2 / (K (K - 1))).  With the drive
    exactly periodic in each segment, that mean is the whole window's response."""
    k = min(SEGMENTS, int(periods))
    if k < 2:
        return float("nan")
    edges = np.round(np.linspace(0, periods, k + 1)).astype(int)
    spp = y.size / periods                              # samples per period (whole number here)
    h = []
    for a, b in zip(edges[:-1], edges[1:]):
        i0, i1 = int(round(a * spp)), int(round(b * spp))
        h.append(fundamental(y[i0:i1], f_hz, dt, t[i0:i1]) / fundamental(u[i0:i1], f_hz, dt, t[i0:i1]))
    h = np.array(h)
    return float(np.sqrt(np.sum(np.abs(h - h.mean()) ** 2) / (k * (k - 1))))


def sweep_amplitude(rig: Rig, amplitude_m: float, freqs_hz: np.ndarray,
                    settings: SweepSettings, tick: Callable[[], None] | None = None,
                    std_err: np.ndarray | None = None) -> np.ndarray:
    """Complex response at each frequency for one drive amplitude (rig state carries over);
    std_err, when given, receives each point's standard error (segment_std_err)."""
    ffi, lib = rig._ffi, rig._lib
    dt = rig.dt
    out = np.empty(freqs_hz.size, dtype=complex)
    for k, f_nominal in enumerate(freqs_hz):
        periods, n_meas, f = _window(f_nominal, dt, settings)
        settle_s = max(settings.settle_periods / f, settings.settle_min_s)
        n_settle = int(np.ceil(settle_s * f / 1.0 / (f * dt)))
        t0 = rig.time
        n = n_settle + n_meas
        lvdt = np.empty(n)
        ref = np.empty(n)
        lib.hc_rig_run_sine(rig._r, amplitude_m, f, t0, n,
                            ffi.cast("double *", ffi.from_buffer(lvdt)),
                            ffi.cast("double *", ffi.from_buffer(ref)))
        t = t0 + dt * np.arange(1, n + 1)
        y, u, tm = lvdt[n_settle:], ref[n_settle:], t[n_settle:]
        out[k] = fundamental(y, f, dt, tm) / fundamental(u, f, dt, tm)
        if std_err is not None:
            std_err[k] = segment_std_err(y, u, f, dt, tm, periods)
        freqs_hz[k] = f
        if tick:
            tick()
    return out


def measure_amplitude(params: RigParams, amplitude_mm: float, settings: SweepSettings,
                      seed: int, tick: Callable[[], None] | None = None,
                      with_std_err: bool = False):
    """Sweep one amplitude on a fresh rig; returns (exact frequencies, responses), and the
    responses' standard errors as a third item when with_std_err."""
    freqs = frequency_grid(settings)
    rig = Rig(params, seed=seed)
    # let the rig settle at null before the sweep, as on the real stand
    rig.run(np.zeros(int(0.05 / rig.dt)))
    se = np.full(freqs.size, np.nan) if with_std_err else None
    h = sweep_amplitude(rig, amplitude_mm * 1e-3, freqs, settings, tick, se)
    return (freqs, h, se) if with_std_err else (freqs, h)

"""The six-amplitude swept-sine campaign of Fig. 2, in parallel (the command: generator.cli.measure)."""
from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import Manager

import numpy as np

from sim.analyzer import SweepSettings, measure_amplitude
from generator.core.frf import FrfSet
from generator.core.progress import Progress
from sim.rigparams import RigParams


def _worker(params: RigParams, amp_mm: float, settings: SweepSettings, seed: int, queue):
    return measure_amplitude(params, amp_mm, settings, seed, tick=lambda: queue.put(1), with_std_err=True)


def rig_key(params: RigParams) -> dict:
    """What a rig contributes to a store key: its file's SHA-256 (when it has one) and its values
    (a RigParams made with with_values differs from its file only there)."""
    from pathlib import Path
    from generator.core.store import file_digest
    path = Path(params.path)
    return {"file_sha256": file_digest(path) if path.is_file() else None, "name": params.name,
            "values": dict(params.values)}


def measure_rig(params: RigParams, amplitudes_mm, settings: SweepSettings | None = None,
                seed: int = 0, jobs: int | None = None, show_progress: bool = True,
                reuse: bool = True) -> FrfSet:
    """Swept-sine FRFs at each amplitude; amplitude i uses seed + i, whatever the job count.

    An artefact of the store (generator.core.store, kind "frf"): keyed by the rig (file and
    values), amplitudes, sweep settings, seed and the source digest of the measurement code;
    reuse=False measures again."""
    from dataclasses import asdict
    from generator.core import store
    settings = settings or SweepSettings()
    amps = sorted(float(a) for a in amplitudes_mm)
    key = store.digest("frf", rig_key(params), amps, asdict(settings), int(seed),
                       str(params.path), store.source_digest("sim.measure"))

    def build(tmp):
        frf = _measure(params, amps, settings, seed, jobs, show_progress)
        np.savez(tmp / "frf.npz", amplitudes_mm=frf.amplitudes_mm, freqs_hz=frf.freqs_hz,
                 response=frf.response, std_err=frf.std_err)
    entry = store.make("frf", key, build, {"rig": str(params.path), "amplitudes_mm": amps, "seed": int(seed)},
                       reuse)
    if entry.reused and show_progress and not store.quiet():
        print(f"measure: {entry.note('the swept-sine FRFs')}", file=sys.stderr, flush=True)
    with np.load(entry.path / "frf.npz") as z:
        return FrfSet(z["amplitudes_mm"], z["freqs_hz"], z["response"], source=str(params.path),
                      std_err=z["std_err"])


def _measure(params: RigParams, amps, settings: SweepSettings, seed: int, jobs, show_progress: bool) -> FrfSet:
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(amps)))
    progress = Progress("measure", len(amps) * settings.n_freq) if show_progress else None
    with Manager() as manager:
        queue = manager.Queue()
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_worker, params, a, settings, seed + i, queue)
                       for i, a in enumerate(amps)]
            pending = len(amps) * settings.n_freq
            while pending:
                queue.get()
                pending -= 1
                if progress:
                    progress.advance(1)
            results = [f.result() for f in futures]
    if progress:
        progress.finish(f"({len(amps)} amplitudes x {settings.n_freq} frequencies)")
    freqs = results[0][0]
    return FrfSet(np.array(amps), freqs, np.array([h for _, h, _ in results]), source=str(params.path),
                  std_err=np.array([se for _, _, se in results]))


def bandwidth_hz(freqs_hz: np.ndarray, h: np.ndarray) -> float:
    """First -3 dB crossing relative to the low-frequency gain, interpolated in log frequency."""
    mag = 20 * np.log10(np.abs(h) / abs(h[0]))
    below = np.flatnonzero(mag < -3.0)
    if below.size == 0:
        return float("nan")
    k = below[0]
    if k == 0:
        return float(freqs_hz[0])
    lf = np.log(freqs_hz[k - 1:k + 1])
    frac = (-3.0 - mag[k - 1]) / (mag[k] - mag[k - 1])
    return float(np.exp(lf[0] + frac * (lf[1] - lf[0])))

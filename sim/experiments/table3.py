"""Table III runs: the paper's cases (six controllers x five scales, the pure repetitive baseline,
the Fig. 10 ablations), each on its own fresh rig, in parallel; results in case order.

The metrics are those of generator.core.metrics (five recorded cycles after the settling cycles);
engine "c" runs a case through the emulator (the generated C firmware against the same rig
model; "c-f32" the float32 build the target runs), "python" through the reference loop.  The commands are generator.cli.track and
generator.cli.table3; the tables are printed by generator.reporting.tables.
"""
from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from generator.core.errors import InputError
from generator.core.progress import Progress

from generator.reference.controllers import BASELINE
from sim.experiments.tracking import TrackingCase

METRIC_KEYS = ("max_um", "rms_um", "c2c_um", "max_std_um", "rms_std_um", "c2c_std_um")



ENGINES = ("python", "c", "c-f32")
"""python: the reference loop; c: the generated C, double host build; c-f32: the generated C,
float32 build (generic-f32, what the Cortex-M4F target computes bit for bit)."""


def whole_ticks(rpm: float) -> bool:
    """A revolution of a whole number of ticks at this master speed (one table point a tick)."""
    n = 120000.0 / float(rpm)
    return abs(n - round(n)) < 1e-9


def run_one(suite, case: TrackingCase, params, cam, engine: str) -> dict:
    if engine in ("c", "c-f32"):
        try:
            from sim.boards.emulator import run_case_c, run_master_case_c
        except ImportError as exc:                       # pragma: no cover - emulator is part of the package
            raise InputError(f"--engine {engine}: the emulator is unavailable ({exc})") from exc
        target = "generic-f32" if engine == "c-f32" else "host"
        if not whole_ticks(case.rpm):                    # any real speed: the master-lag memory, dense table
            from generator.core.master import constant
            return run_master_case_c(suite, case, constant(case.rpm), params, cam, target=target)
        return run_case_c(suite, case, params, cam, target=target)
    from sim.experiments.tracking import run_case
    return run_case(suite, case, params, cam)


def table3_cases(names, scales, seed=0, rpm=600.0, settle=None, long_cycles=None) -> list[TrackingCase]:
    """Table III proper (each cell also recorded over long_cycles, default
    generator.core.metrics_long.LONG_CYCLES, for its long means), then the pure repetitive baseline and
    the Fig. 10 ablations (full scale, five cycles)."""
    from generator.core.metrics_long import LONG_CYCLES
    lc = LONG_CYCLES if long_cycles is None else int(long_cycles)
    cases = [TrackingCase(n, s, ("fb", "rc", "ff"), seed, rpm, settle, lc) for s in scales for n in names]
    cases.append(TrackingCase(BASELINE, 1.0, ("rc",), seed, rpm, settle))
    for n in ("A", "F"):
        if n in names:
            for plugs in (("fb",), ("fb", "rc"), ("fb", "ff")):
                cases.append(TrackingCase(n, 1.0, plugs, seed, rpm, settle))
    return cases


def _worker(job):
    """One cell, made in the store under its key's lock (so that two processes asking for the
    same cell at once, two pytest-xdist workers say, run it once: the second waits and reuses)."""
    suite_path, case, rig_path, cam_path, engine, key, inputs, reuse = job
    import json

    from generator.core import store
    from generator.core.cam import load_cam_csv, points_per_rev
    from generator.core.suitefile import load_suite

    from sim.rigparams import load_rig

    def build(tmp: Path) -> None:
        suite = load_suite(suite_path)
        params = load_rig(rig_path) if rig_path else None
        if whole_ticks(case.rpm):
            cam = load_cam_csv(cam_path, points_per_rev(case.rpm)) if cam_path else None
        else:
            from sim.boards.emulator import DENSE_TABLE_N
            cam = load_cam_csv(cam_path, DENSE_TABLE_N) if cam_path else None
        res = run_one(suite, case, params, cam, engine)
        err = res.pop("error_m", None)
        (tmp / "cell.json").write_text(json.dumps(res, sort_keys=True, default=store._plain))
        np.save(tmp / "error_m.npy", np.asarray(err if err is not None else [], np.float64))
        (tmp / "error.json").write_text(json.dumps({"recorded": err is not None}))
    return store.make("table3", key, build, inputs, reuse=reuse).reused


def trace_key(case: dict) -> str:
    """Name of a run's recorded error in the traces file: 'F_x1_fb+rc+ff'."""
    return f"{case['controller']}_x{case['scale']:g}_{'+'.join(case['plugins'])}"


def write_traces(path, rows: list[dict], traces: dict) -> Path:
    """The recorded cycles' error (m) of every stable run, one array per trace_key, as NPZ."""
    arrays = {trace_key(r["case"]): np.asarray(traces[i], np.float64)
              for i, r in enumerate(rows) if traces.get(i) is not None}
    path = Path(path)
    np.savez_compressed(path, **arrays)
    return path


def cell_key(suite: dict, case: TrackingCase, params, cam_path, engine: str) -> str:
    """Store key of one Table III cell: the suite's content, the case, the rig (file and values),
    the cam file's bytes, the engine and the source digest of the code that runs it."""
    from generator.core import store
    from generator.core.suitefile import content_hash
    from sim.measure import rig_key
    cam = Path(cam_path).read_bytes() if cam_path else "synthesised cam"
    return store.digest("table3-cell", content_hash(suite), asdict(case), rig_key(params), cam, engine,
                        store.source_digest("sim.experiments.table3"))


def stored_cells(kind: str, keys, noun: str, show_progress: bool, reuse: bool = True) -> tuple[dict, list[int]]:
    """The store's entries of the cells keyed by keys ({index: entry}) and the indices still to run;
    says on stderr how many it reused (Table III here, the camming sweep in sim.experiments.camming)."""
    from generator.core import store
    reuse = reuse and store.reuse_enabled()
    entries = {i: store.lookup(kind, k) for i, k in enumerate(keys)} if reuse else {}
    entries = {i: e for i, e in entries.items() if e is not None}
    todo = [i for i in range(len(keys)) if i not in entries]
    if show_progress and entries and not store.quiet():
        print(f"{kind}: reused {len(entries)} of {len(keys)} {noun} ({store.kind_dir(kind)})", file=sys.stderr, flush=True)
    return entries, todo


def run_table3_cases(suite_path, cases, rig_path=None, cam_path=None, engine="python", jobs=None,
                     show_progress=True, traces: dict | None = None, reuse: bool = True) -> list[dict]:
    """Every case on its own fresh rig, in parallel; results in case order.  With a dict as
    traces, it receives each case's recorded error (m, by case index; None when unstable).

    Each cell is an artefact of the store (kind "table3", cell_key: its metrics and recorded
    error): reused when valid, unless reuse=False (or HYDRACAM_REUSE=0, or a timing such as the
    bench's); made or reused, a row is the stored JSON."""
    import json
    import multiprocessing as mp

    from generator.core import store
    from generator.core.suitefile import load_suite

    from sim.rigparams import load_rig
    suite, params = load_suite(suite_path), load_rig(rig_path)
    keys = [cell_key(suite, c, params, cam_path, engine) for c in cases]
    entries, todo = stored_cells("table3", keys, "cells", show_progress, reuse)
    prog = Progress("table3", len(todo)) if show_progress and todo else None
    if todo:
        jobs = jobs or os.cpu_count() or 1
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
            futs = {i: ex.submit(_worker, (str(suite_path), cases[i], rig_path, cam_path, engine, keys[i],
                                           {"case": asdict(cases[i]), "engine": engine,
                                            "suite_hash": suite.get("content_hash")}, reuse))
                    for i in todo}
            for i, f in futs.items():
                entries[i] = store.noted("table3", keys[i], f.result())
                if prog:
                    prog.advance(1, cases[i].label())
    if prog:
        prog.finish()
    rows = []
    for i, c in enumerate(cases):
        path = entries[i].path
        rows.append({"case": asdict(c), **json.loads((path / "cell.json").read_text())})
        if traces is not None:
            traces[i] = (np.load(path / "error_m.npy")
                         if json.loads((path / "error.json").read_text())["recorded"] else None)
    return rows

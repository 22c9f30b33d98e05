"""Electronic camming at any master speed (issue 29, docs/camming.md): the speed sweep and the
master ramp of one controller through the generated firmware (C engine), as store artefacts.

One source for the tests and the report: `speed_sweep` runs each (scale, speed) cell once, an
artefact of the store (kind "camming", `cell_key`), and `ramp_run` the 300 -> 600 r/min ramp
(`ramp_key`); tests/test_camming.py asserts on the rows and `hydracam demo` writes them to its
camming.json, which the report draws (generator/reporting/camfigures.py).  A cell is
sim.experiments.table3.run_one on a TrackingCase at that speed: a whole number of ticks a
revolution runs the per-speed table (run_case_c), any other speed the master-lag memory on the
dense table (run_master_case_c).  Each cell also records `LONG` revolutions for the 50-cycle means
and their standard errors.  Seeded by the case (seed 0 by default), whatever the workers.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from generator.core.errors import InputError
from generator.core.progress import Progress

from sim.experiments.tracking import TrackingCase

SWEEP_RPM = tuple(range(250, 901, 50))
"""The tests' sweep (issue 29: 250-900 r/min in steps of at most 50; 8 of the 14 are no whole
number of ticks a revolution)."""
DEMO_RPM = (250, 300, 400, 500, 600, 700, 800, 900)
"""The demo's coarse sweep (a subset of SWEEP_RPM, so its cells are the tests' own): 100 r/min
steps, 700 and 900 r/min no whole number of ticks."""
SCALES = (1.0, 0.1)
LONG = 50                  # revolutions of the long means (the criteria's 50-cycle standard errors)
RAMP = "ramp:300:600:10:10"  # 10 s at 300 r/min (50 revolutions), then 300 -> 600 r/min in 10 s
RAMP_REVS = (50, 75, 25)     # revolutions at 300 r/min, through the ramp, after it
TARGETS = {"c-f32": "generic-f32", "c": "host"}


def _engine(engine: str) -> str:
    if engine not in TARGETS:
        raise InputError(f"camming runs the generated C (engine c-f32 or c), not {engine!r}")
    return engine


def _rig(rig):
    """None (the default rig), a rig TOML path, or RigParams."""
    from sim.rigparams import RigParams, load_rig
    return rig if isinstance(rig, RigParams) else load_rig(rig)


def _cam_key(cam_path):
    return Path(cam_path).read_bytes() if cam_path else "synthesised cam"


def sweep_case(controller: str, scale: float, rpm: float, seed: int = 0, long_cycles: int = LONG) -> TrackingCase:
    return TrackingCase(controller, float(scale), ("fb", "rc", "ff"), int(seed), float(rpm), None, int(long_cycles))


def cell_key(suite: dict, case: TrackingCase, params, cam_path, engine: str) -> str:
    """Store key of one sweep cell: the suite's content, the case (speed, scale, seed, long
    cycles), the rig (file and values), the cam file's bytes, the engine and the source digest."""
    from generator.core import store
    from generator.core.suitefile import content_hash
    from sim.measure import rig_key
    return store.digest("camming-cell", content_hash(suite), asdict(case), rig_key(params), _cam_key(cam_path),
                        engine, store.source_digest("sim.experiments.camming"))


def _load_cam(cam_path, rpm: float | None):
    """The cam profile as table3 loads it: per-speed points at a whole number of ticks, else the
    dense table's (None: the built-in lobe)."""
    if not cam_path:
        return None
    from generator.core.cam import load_cam_csv, points_per_rev
    from sim.experiments.table3 import whole_ticks
    if rpm is not None and whole_ticks(rpm):
        return load_cam_csv(cam_path, points_per_rev(rpm))
    from sim.boards.emulator import DENSE_TABLE_N
    return load_cam_csv(cam_path, DENSE_TABLE_N)


def _row(case: TrackingCase, res: dict, capacity: float) -> dict:
    return {"controller": case.controller, "scale": case.scale, "rpm": case.rpm, "reason": res["reason"],
            "unstable": bool(res["unstable"]), "failed": bool(res.get("failed", False)),
            "within_capacity": bool(case.rpm <= capacity), "capacity_rpm": float(capacity),
            "metrics": {k: float(v) for k, v in res["metrics"].items()},
            "long": {k: float(v) for k, v in (res.get("long") or {}).items()}}


def _cell_worker(job):
    """One cell, made in the store under its key's lock (two processes asking for one cell at
    once run it once); returns whether it was reused."""
    import json

    from generator.core import store
    from generator.core.suitefile import load_suite

    from sim.camcheck import capacity_rpm
    from sim.experiments.table3 import run_one
    suite_path, case, params, cam_path, engine, key, inputs = job

    def build(tmp: Path) -> None:
        suite = load_suite(suite_path)
        res = run_one(suite, case, params, _load_cam(cam_path, case.rpm), engine)
        cap = capacity_rpm(_load_cam(cam_path, None), case.scale, params)
        (tmp / "cell.json").write_text(json.dumps(_row(case, res, cap), sort_keys=True))
    return store.make("camming", key, build, inputs).reused


def speed_sweep(suite_path, rpms=SWEEP_RPM, scales=SCALES, controller: str = "F", rig=None, cam_path=None,
                engine: str = "c-f32", seed: int = 0, long_cycles: int = LONG, jobs: int | None = 1,
                show_progress: bool = True) -> list[dict]:
    """One row per (scale, speed), scales outer: {"controller", "scale", "rpm", "reason",
    "unstable", "failed", "within_capacity", "capacity_rpm" (sim.camcheck: the rig's force and
    flow at speed), "metrics" (the paper's five revolutions after steady state), "long" (the
    long_cycles means and standard errors)}.  Every cell is a store artefact (kind "camming")."""
    import json
    import multiprocessing as mp

    from generator.core import store
    from generator.core.suitefile import load_suite
    from sim.experiments.table3 import stored_cells
    engine = _engine(engine)
    suite, params = load_suite(suite_path), _rig(rig)
    cases = [sweep_case(controller, s, r, seed, long_cycles) for s in scales for r in rpms]
    keys = [cell_key(suite, c, params, cam_path, engine) for c in cases]
    entries, todo = stored_cells("camming", keys, "sweep cells", show_progress)
    prog = Progress("camming sweep", len(todo)) if show_progress and todo else None

    def job(i):
        return (str(suite_path), cases[i], params, cam_path, engine, keys[i],
                {"case": asdict(cases[i]), "engine": engine, "suite_hash": suite.get("content_hash")})
    jobs = max(1, min(int(jobs or os.cpu_count() or 1), len(todo) or 1))
    if todo and jobs == 1:
        for i in todo:
            reused = _cell_worker(job(i))              # its make() in this process records it
            entries[i] = store.Entry("camming", keys[i], store.kind_dir("camming") / keys[i], reused)
            if prog:
                prog.advance(1, f"x{cases[i].scale:g} {cases[i].rpm:g} r/min")
    elif todo:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
            futs = {i: ex.submit(_cell_worker, job(i)) for i in todo}
            for i, f in futs.items():
                entries[i] = store.noted("camming", keys[i], f.result())
                if prog:
                    prog.advance(1, f"x{cases[i].scale:g} {cases[i].rpm:g} r/min")
    if prog:
        prog.finish()
    return [json.loads((entries[i].path / "cell.json").read_text()) for i in range(len(cases))]


def ramp_key(suite: dict, controller: str, profile: str, revs, params, cam_path, engine: str, seed: int) -> str:
    from generator.core import store
    from generator.core.suitefile import content_hash
    from sim.measure import rig_key
    return store.digest("camming-ramp", content_hash(suite), controller, profile, list(map(int, revs)), rig_key(params),
                        _cam_key(cam_path), engine, int(seed), store.source_digest("sim.experiments.camming"))


def ramp_run(suite_path, controller: str = "F", profile: str = RAMP, revs=RAMP_REVS, rig=None, cam_path=None,
             engine: str = "c-f32", seed: int = 0) -> dict:
    """The master ramp at full scale from rest of the learning (the board starts at the ramp's
    first speed): per master revolution its RMS and max error (um), sum(revs) revolutions, with
    the revolutions where the ramp starts and ends.  A store artefact (kind "camming")."""
    import json

    from generator.core import store
    from generator.core.master import parse_master
    from generator.core.suitefile import load_suite

    from sim.boards.emulator import MasterRun
    engine = _engine(engine)
    suite, params = load_suite(suite_path), _rig(rig)
    key = ramp_key(suite, controller, profile, revs, params, cam_path, engine, seed)

    def build(tmp: Path) -> None:
        prof = parse_master(profile)
        run = MasterRun(suite, TrackingCase(controller, 1.0, seed=seed), prof, params, _load_cam(cam_path, None),
                        target=TARGETS[engine])
        rms, mx, why = [], [], ""
        for _ in range(int(sum(revs))):
            e, why = run.run_revs(1)
            if why:
                break
            rms.append(float(np.sqrt(np.mean(e ** 2)) * 1e6))
            mx.append(float(np.abs(e).max() * 1e6))
        t_end = prof.t0_s + (prof.duration_s or 0.0)
        doc = {"controller": controller, "profile": profile, "engine": engine, "seed": int(seed), "reason": why,
               "rms_um": rms, "max_um": mx, "ramp_start_rev": float(prof.rev(np.array([prof.t0_s]))[0]),
               "ramp_end_rev": float(prof.rev(np.array([t_end]))[0])}
        (tmp / "ramp.json").write_text(json.dumps(doc, sort_keys=True))
    entry = store.make("camming", key, build, {"profile": profile, "engine": engine,
                                                "suite_hash": suite.get("content_hash")})
    return json.loads((entry.path / "ramp.json").read_text())


def camming_doc(suite_path, rpms=DEMO_RPM, scales=SCALES, controller: str = "F", rig=None, cam_path=None,
                engine: str = "c-f32", seed: int = 0, jobs: int | None = None, show_progress: bool = True) -> dict:
    """What the demo writes to camming.json and the report draws: the sweep on `rpms`, the ramp,
    and the steady RMS at 600 r/min (the sweep's full-scale cell, or its own if not swept)."""
    rows = speed_sweep(suite_path, rpms, scales, controller, rig, cam_path, engine, seed, LONG, jobs, show_progress)
    steady = [r for r in rows if r["scale"] == 1.0 and r["rpm"] == 600.0]
    if not steady:
        steady = speed_sweep(suite_path, (600,), (1.0,), controller, rig, cam_path, engine, seed, LONG, 1, False)
    return {"controller": controller, "engine": engine, "seed": int(seed), "long_cycles": LONG,
            "rpms": [float(r) for r in rpms], "full_grid": tuple(rpms) == SWEEP_RPM, "sweep": rows,
            "steady_600": steady[0],
            "ramp": ramp_run(suite_path, controller, RAMP, RAMP_REVS, rig, cam_path, engine, seed)}


# --- the criteria on the rows (the tests assert them; the report states them) ------------------
RISE_RATIO = 1.1           # issue 29: each speed at most 1.1x the next faster one's ...
RISE_K_SE = 2.0            # ... within the 50-cycle standard errors (two of their difference)


def criterion_rows(rows: list[dict], scale: float) -> list[tuple]:
    """(rpm, long mean RMS um, its standard error) of one scale's rows within the rig's capacity
    (sim.camcheck: force and flow at speed), slowest first.  Above the capacity the error is the
    rig's force limit, not the loop's; those runs must complete, but are not compared."""
    out = [(r["rpm"], r["long"]["rms_um_mean"], r["long"]["rms_um_se"]) for r in rows
           if r["scale"] == scale and r["within_capacity"] and r["long"]]
    return sorted(out)


def rises_as_it_slows(pairs: list[tuple]) -> list[tuple]:
    """The speeds whose RMS exceeds RISE_RATIO x the next faster speed's plus RISE_K_SE standard
    errors of the pair: [(rpm, rms, faster rpm, its rms, limit)]; empty when the error does not
    rise as the master slows."""
    return [(r0, round(m0, 3), r1, round(m1, 3), round(RISE_RATIO * m1 + RISE_K_SE * float(np.hypot(s0, s1)), 3))
            for (r0, m0, s0), (r1, m1, s1) in zip(pairs, pairs[1:])
            if m0 > RISE_RATIO * m1 + RISE_K_SE * float(np.hypot(s0, s1))]


def ramp_settling(ramp: dict, steady_rms_um: float, after=(15, 20)) -> dict:
    """Issue 29's ramp criterion on a ramp_run: the largest RMS a revolution through the ramp,
    and the mean RMS of the revolutions after[0] .. after[1] - 1 after its end against the steady
    50-revolution mean (back within 10 % within 20 revolutions)."""
    rms = np.asarray(ramp["rms_um"], float)
    start, end = int(round(ramp["ramp_start_rev"])), int(round(ramp["ramp_end_rev"]))
    back = float(rms[end + after[0]:end + after[1]].mean())
    return {"through_max_rms_um": float(rms[start:end + 1].max()), "after_revs": list(after),
            "after_rms_um": back, "ratio_to_steady": back / float(steady_rms_um)}

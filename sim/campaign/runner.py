"""Run a campaign's cases on a dask.distributed cluster (a LocalCluster unless given a scheduler).

One task per case (key hc-<identity>-<case>), all depending on one payload task that carries the
suite, the nominal rig and the cam: the payload is a task, not scattered data, so when the worker
holding it dies the scheduler recomputes it like any other task, and reruns the cases that worker
had (dask's own rule).  A task never raises for a case: an unstable loop, a firmware fault or an
error in the case are rows (status "unstable", "fault: NAME", "error: ..."); only a case the
cluster itself gave up on (a task that killed several workers) is left out, reported, and rerun
next time.  Results are stored as they arrive (sim.campaign.store); SIGINT or SIGTERM stops at
the next result, writes what has arrived and exits 130, and the same command resumes.
"""
from __future__ import annotations

import json
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from generator.core.errors import InputError
from generator.core.progress import Progress

from sim.campaign.draw import Case, all_cases
from sim.campaign.spec import Campaign
from sim.campaign.store import METRICS, SIZES, Store


def _payload(payload: dict) -> dict:
    """The payload task: returns its argument (held by the workers, recomputable)."""
    return payload


def run_case_task(payload: dict, case: dict) -> dict:
    """One case on the C engine (as `hydracam emulate --batch`): the row to store."""
    from sim.boards.emulator import run_case_c
    from sim.rigparams import RigParams
    from sim.experiments.tracking import TrackingCase

    row = {"case": case["index"], "sample": case["sample"], "controller": case["controller"],
           "scale": case["scale"], "noise_seed": case["noise_seed"], **dict(case["values"]),
           "status": "error", "reason": "", "steady": None, "settle_cycles": None,
           **{m: None for m in METRICS}, **{m: None for m in SIZES}}
    try:
        rig = RigParams(Path(payload["rig_path"]), payload["rig_name"], dict(payload["rig_values"]))
        rig = rig.with_values(**dict(case["values"]))
        tc = TrackingCase(case["controller"], case["scale"], tuple(payload["plugins"]), case["noise_seed"],
                          payload["rpm"], payload["settle_cycles"])
        suite = payload["suite"]
        if payload.get("bands"):              # a banded suite: the rig's condition selects the band
            band, why = case_band(payload, rig.values)
            if band is None:
                row["status"], row["reason"] = "no band", why
                return row
            suite = band["suite"]
        if payload.get("master"):           # a master profile (spec `master`): every case runs with it
            from generator.core.master import parse_master
            from sim.boards.emulator import run_master_case_c
            res = run_master_case_c(suite, tc, parse_master(payload["master"]), rig, payload["cam"],
                                    supervision=payload["supervision"], target=payload.get("target", "host"))
        else:
            res = run_case_c(suite, tc, rig, payload["cam"], supervision=payload["supervision"],
                             target=payload.get("target", "host"))
    except Exception as exc:                 # a row, not a lost case (the message is one line)
        row["status"] = f"error: {type(exc).__name__}"
        row["reason"] = " ".join(str(exc).split())[:500]
        return row
    row["steady"] = res.get("steady")
    row["settle_cycles"] = res.get("settle_cycles")
    row["reason"] = res.get("reason") or ""
    size = res.get("size") or {}
    row["size_max_um"] = size.get("size_max_um")
    row["size_rms_um"] = size.get("size_rms_um")
    row["predicted_rms_um"] = res.get("predicted_rms_um")
    if res.get("fault"):
        row["status"] = f"fault: {res['fault']}"
    elif res.get("failed"):
        row["status"] = "failed"          # bounded, but far beyond the model (sim.verdicts.excess_error)
    elif res["unstable"]:
        row["status"] = "unstable"
    else:
        row["status"] = "ok"
    if res.get("metrics"):
        row.update({m: float(res["metrics"][m]) for m in METRICS})
    return row


def case_band(payload: dict, values: dict):
    """(band, '') of a drawn rig in a banded suite's payload, as the board selects it from the
    condition its sensors report (sim.conditions.sensed), or (None, why) outside every band."""
    from generator.core.suitefile import band_of
    from sim.conditions import label, sensed
    cond = sensed(payload["condition_model"], values)
    band = band_of(payload["bands"], cond)
    return (band, "") if band is not None else (None, f"condition {label(cond)} is outside every band")


@dataclass
class Inputs:
    suite: dict
    rig: object
    cam: object
    payload: dict
    identity: str
    manifest: dict


def prepare(c: Campaign, target: str = "host") -> Inputs:
    """Load suite, rig and cam; check the controllers; the campaign's identity and manifest."""
    import hashlib

    import numpy as np

    from generator.core.cam import load_cam_csv, points_per_rev
    from generator.core.suitefile import load_suite

    from sim.rigparams import load_rig
    from generator.reference.controllers import BASELINE

    suite = load_suite(c.suite)
    from generator.core.suitefile import band_suite, bands
    band_list = bands(suite) if suite.get("bands") else []
    offered = band_list[0]["controllers"] if band_list else suite["controllers"]
    for name in c.controllers:
        if name not in offered:
            extra = " (the pure repetitive baseline runs in Python, not on the C engine)" if name == BASELINE else ""
            raise InputError(f"{c.path}: controllers: {name!r} is not in the suite {c.suite} "
                             f"(it has {', '.join(offered)}){extra}")
    rig = load_rig(c.rig)
    profile = _master(c, suite)
    if profile is not None and not _whole_ticks(profile):
        from sim.boards.emulator import DENSE_TABLE_N
        cam = load_cam_csv(c.cam, DENSE_TABLE_N) if c.cam else None
    else:
        cam = load_cam_csv(c.cam, points_per_rev(c.rpm)) if c.cam else None
    cam_digest = (hashlib.sha256(np.ascontiguousarray(cam, float).tobytes()).hexdigest()[:16]
                  if cam is not None else "synthesised")
    # the build the cases run: "host" double, or "generic-f32" (the float32 build that ships)
    identity = c.identity(str(suite.get("content_hash")), rig.digest(),
                          cam_digest if target == "host" else f"{cam_digest}+{target}")
    payload = {"suite": suite, "rig_path": str(rig.path), "rig_name": rig.name, "rig_values": dict(rig.values),
               "cam": cam, "plugins": list(c.plugins), "rpm": c.rpm, "settle_cycles": c.settle_cycles,
               "supervision": c.supervision, "target": target, "master": c.master}
    if band_list:
        from sim.conditions import condition_model
        payload["bands"] = [{**b, "suite": band_suite(suite, b)} for b in band_list]
        payload["condition_model"] = condition_model(rig)
    manifest = {"schema": "hydracam-campaign-results/1", "identity": identity, "name": c.name,
                "campaign_file": str(c.path), "suite": str(c.suite), "suite_hash": suite.get("content_hash"),
                "rig": str(rig.path), "rig_digest": rig.digest(), "cam": str(c.cam) if c.cam else "synthesised",
                "n_cases": c.n_cases, "samples": c.samples, "seed": c.seed,
                "controllers": list(c.controllers), "scales": list(c.scales), "plugins": list(c.plugins),
                "settle_cycles": c.settle_cycles, "supervision": c.supervision,
                "parameters": [d.name for d in c.dists], "dists": [d.to_json() for d in c.dists],
                "rig_values": dict(rig.values)}
    if c.master is not None:
        manifest["master"] = c.master
    return Inputs(suite, rig, cam, payload, identity, manifest)


def _master(c: Campaign, suite: dict):
    """The campaign's master profile (None: a constant rpm), refused in one line when it leaves
    the suite's speed range (generator.codegen.fwmodel.speed_range)."""
    if c.master is None:
        return None
    from generator.codegen.fwmodel import speed_range
    from generator.core.master import check_speed, parse_master
    prof = parse_master(c.master)
    t_end = max(prof.t0_s + prof.duration_s, prof.table_t_s[-1] if prof.table_t_s else 0.0, 1.0)
    try:
        check_speed(*prof.speed_bounds(t_end), speed_range(suite), "master")
    except InputError as exc:
        raise InputError(f"{c.path}: {exc}") from None
    return prof


def _whole_ticks(prof) -> bool:
    from generator.core.master import ticks_per_rev
    n = ticks_per_rev(prof.rpm0)
    return prof.is_constant and abs(n - round(n)) < 1e-9


def prebuild(inp: Inputs, c: Campaign) -> None:
    """Compile the firmware + rig library of each scale once, before the workers start (on one
    machine they share the artefact store's emu entries; workers elsewhere build their own on first
    use)."""
    from sim.boards.emulator import case_library, master_library
    target = inp.payload.get("target", "host")
    profile = _master(c, inp.suite)
    for suite in [b["suite"] for b in inp.payload.get("bands", [])] or [inp.suite]:
        for scale in c.scales:
            if profile is not None and not _whole_ticks(profile):
                master_library(suite, inp.cam, profile, inp.rig, scale, supervision=c.supervision, target=target)
            else:
                case_library(suite, inp.cam, c.rpm, inp.rig, scale, supervision=c.supervision, target=target)


def _case_dict(k: Case) -> dict:
    return {"index": k.index, "sample": k.sample, "controller": k.controller, "scale": k.scale,
            "noise_seed": k.noise_seed, "values": list(k.values)}


def _client(scheduler: str | None, workers: int | None):
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler: cannot reach {scheduler} ({' '.join(str(exc).split())})") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_campaign(c: Campaign, out_dir: str | Path, scheduler: str | None = None, workers: int | None = None,
                 show_progress: bool = True, flush_s: float = 1.0, log=print, target: str = "host") -> dict:
    """Run every case not yet in out_dir; returns what this session did (see the keys)."""
    inp = prepare(c, target)
    store = Store(out_dir, inp.manifest)
    done = store.done()
    todo = [k for k in all_cases(c) if k.index not in done]
    info = {"n_cases": c.n_cases, "already": len(done), "ran": 0, "failed": 0, "interrupted": False,
            "workers": 0, "wall_s": 0.0, "run_s": 0.0, "cases_per_s": None, "cases_per_s_per_worker": None}
    if not todo:
        store.consolidate()
        log(f"campaign {c.name}: all {c.n_cases} cases already in {store.dir}")
        return info
    if done:
        log(f"campaign {c.name}: resuming, {len(done)} of {c.n_cases} cases already in {store.dir}")
    t_start = time.perf_counter()
    prebuild(inp, c)

    stop = threading.Event()
    previous = {}
    main = threading.current_thread() is threading.main_thread()
    if main:
        # Ctrl-C in a terminal reaches the whole process group: the LocalCluster's processes start
        # with SIGINT ignored (Python then installs no handler in them), so only this process
        # stops, stores what has arrived and closes the cluster in order.
        for s in (signal.SIGINT, signal.SIGTERM):
            previous[s] = signal.signal(s, signal.SIG_IGN if s == signal.SIGINT else (lambda *_: stop.set()))
    client = cluster = None
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    try:
        from distributed import as_completed
        client, cluster = _client(scheduler, workers)
        if main:
            signal.signal(signal.SIGINT, lambda *_: stop.set())
        info["workers"] = len(client.scheduler_info().get("workers", {})) or (workers or 0)
        log(f"campaign {c.name}: {len(todo)} cases on {info['workers']} workers "
            f"({'scheduler ' + scheduler if scheduler else 'LocalCluster'}), results in {store.dir}")
        prog = Progress(f"campaign {c.name}", len(todo), eta=True) if show_progress else None
        t_run = time.perf_counter()
        key0 = f"hc-{inp.identity}"
        pay = client.submit(_payload, inp.payload, key=f"{key0}-payload", pure=False)
        futs = [client.submit(run_case_task, pay, _case_dict(k), key=f"{key0}-{k.index}", pure=False)
                for k in todo]
        ac = as_completed(futs)
        seen = set(done)
        counts: dict[str, int] = {}
        while not ac.is_empty() and not stop.is_set():
            batch = ac.next_batch(block=False)
            if not batch:
                if store.due(flush_s):
                    store.flush()
                stop.wait(0.05)
                continue
            for f in batch:
                if f.status != "finished":
                    info["failed"] += 1
                    log(f"case {f.key.rsplit('-', 1)[1]}: the cluster gave up on it ({f.exception()!r}); "
                        "it will run again on the next start")
                    continue
                row = f.result()
                f.release()
                if row["case"] in seen:       # never twice, whatever the cluster does
                    continue
                seen.add(row["case"])
                store.add(row)
                info["ran"] += 1
                st = row["status"].split(":")[0]
                counts[st] = counts.get(st, 0) + 1
                if prog:
                    prog.advance(1)
            if store.due(flush_s):
                store.flush()
        store.flush()
        info["run_s"] = time.perf_counter() - t_run
        if stop.is_set():
            info["interrupted"] = True
            for f in futs:
                f.cancel()
        elif prog:
            prog.finish(", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    finally:
        store.flush()
        for s, h in previous.items():
            signal.signal(s, h)
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        try:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        except (TimeoutError, OSError) as exc:   # a loaded machine: the workers are slow to exit
            log(f"campaign {c.name}: the cluster did not close in time ({type(exc).__name__}); "
                "every result that arrived is stored")
    info["wall_s"] = time.perf_counter() - t_start
    if info["ran"] and info["run_s"] > 0:
        info["cases_per_s"] = info["ran"] / info["run_s"]
        info["cases_per_s_per_worker"] = info["cases_per_s"] / max(info["workers"], 1)
    _log_session(store.dir, {**info, "started": started, "scheduler": scheduler or "LocalCluster"})
    if not info["interrupted"] and not info["failed"]:
        store.consolidate()
    return info


def _log_session(out: Path, info: dict) -> None:
    """runs.jsonl: one line per session (when, where, how fast): speed is not part of a row."""
    with open(out / "runs.jsonl", "a") as fh:
        fh.write(json.dumps({**info, "finished": datetime.now(timezone.utc).isoformat(timespec="seconds")},
                            sort_keys=True) + "\n")

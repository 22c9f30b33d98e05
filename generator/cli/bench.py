"""`hydracam bench`: speed figures measured on this machine, written to build/bench.json.

Each figure is the median of several runs with min and max.  Rows that need a tool this machine
lacks are kept with the reason for their absence.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from generator.core import records
from generator.core.timebase import TICK_S


def _stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": len(values)}


def _rig_drive(dt: float, sim_seconds: float) -> np.ndarray:
    """The rig rows' input: a 1 mm, 10 Hz valve command for sim_seconds (_RIG_PROBE repeats it)."""
    return 1e-3 * np.sin(2 * np.pi * 10.0 * dt * np.arange(int(sim_seconds / dt)))


def _timed_run(rig, u: np.ndarray) -> float:
    """Wall seconds of one run of u from the rig's reset state."""
    rig.reset(0)
    t0 = time.perf_counter()
    rig.run(u)
    return time.perf_counter() - t0


def bench_rig(sim_seconds: float, runs: int) -> dict:
    """Open-loop rig model: simulated seconds per wall second on one core."""
    from sim.rig import Rig

    rig = Rig(seed=0)
    u = _rig_drive(rig.dt, sim_seconds)
    speeds = [sim_seconds / _timed_run(rig, u) for _ in range(runs)]
    return {"name": "rig model", "unit": "simulated s / wall s", **_stats(speeds)}


def bench_rig_speedup(sim_seconds: float, runs: int) -> list[dict]:
    """The same call on the default rig with integrator scheme 1 (RK4, 10 sub-steps, inputs held
    per sub-step: the default's, and what a file without [integrator] scheme runs) and with
    scheme 2 (continuous inputs, 3 sub-steps, stiffness bound), timed alternately so their ratio
    compares like with like (issue 28)."""
    from sim.rig import Rig
    from sim.rigparams import load_rig

    new = Rig(load_rig().with_values(integrator_scheme=2.0, integrator_substeps=3.0), seed=0)
    old = Rig(load_rig().with_values(integrator_scheme=1.0, integrator_substeps=10.0), seed=0)
    u = _rig_drive(new.dt, sim_seconds)
    s_old, ratio = [], []
    for _ in range(runs):
        t = [_timed_run(rig, u) for rig in (old, new)]
        s_old.append(sim_seconds / t[0])
        ratio.append(t[0] / t[1])
    return [{"name": "rig model: scheme 2 (RK4, 3 continuous sub-steps)", "unit": "simulated s / wall s",
             **_stats([s * r for s, r in zip(s_old, ratio)])},
            {"name": "rig model: scheme 2 speed-up over scheme 1", "unit": "x", **_stats(ratio)}]


REFERENCE_COMMIT = "a23f594"
"""The build issue 28's "at least 3x faster rig model" is against (main when the issue was filed)."""

# The bench_rig call, as a script run by each side in its own process (its own tree and store);
# self-contained, as the reference tree has none of this module's helpers.
_RIG_PROBE = r"""
import json, sys, time
import numpy as np
from sim.rig import Rig
if sys.argv[1] == "scheme2":
    from sim.rigparams import load_rig
    rig = Rig(load_rig().with_values(integrator_scheme=2.0, integrator_substeps=3.0), seed=0)
else:
    rig = Rig(seed=0)
n = int(float(sys.argv[3]) / rig.dt)
u = 1e-3 * np.sin(2 * np.pi * 10.0 * rig.dt * np.arange(n))
rig.reset(0)
rig.run(u)
best = float("inf")
for _ in range(int(sys.argv[2])):
    rig.reset(0)
    t0 = time.perf_counter()
    rig.run(u)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({"speed": float(sys.argv[3]) / best}))
"""


def _probe_rig(tree: Path, cache: Path, mode: str, repeats: int, sim_seconds: float) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), HYDRACAM_CACHE=str(cache))
    proc = subprocess.run([sys.executable, "-c", _RIG_PROBE, mode, str(repeats), str(sim_seconds)], cwd=tree,
                          env=env, capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError(f"the {mode} rig run in {tree} failed: "
                           + (proc.stderr.strip().splitlines() or ["no output"])[-1])
    return json.loads(proc.stdout.strip().splitlines()[-1])["speed"]


def rig_speed_against(ref: str, rounds: int, repeats: int, sim_seconds: float = 10.0,
                      progress=None) -> dict:
    """bench_rig's call on `ref`'s build and on this tree's (scheme 1, and scheme 2), timed
    alternately on this machine, each side in its own process: {"ref", "scheme1", "scheme2"} ->
    per-round simulated s / wall s (best of `repeats`).  `ref` is checked out into a temporary git
    worktree with its own store, so its C is built from its own sources.  A recorded bench from
    another day may come from another CPU; only a reference timed here and now gives a speed-up.
    RuntimeError (one line) without git, outside a clone, or when `ref` is not a commit of it."""
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--verify", ref + "^{commit}"],
                             capture_output=True, text=True)
    except FileNotFoundError:
        raise RuntimeError("git not installed") from None
    if rev.returncode != 0:
        raise RuntimeError(f"{ref} is not a commit of {root} (a clone with its history is needed)")
    out = {"ref": [], "scheme1": [], "scheme2": []}
    with tempfile.TemporaryDirectory(prefix="rig-speed-") as tmp:
        ref_tree = Path(tmp) / "ref"
        add = subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(ref_tree),
                              rev.stdout.strip()], capture_output=True, text=True)
        if add.returncode != 0:
            raise RuntimeError(f"git worktree add {ref}: " + (add.stderr.strip().splitlines() or ["failed"])[-1])
        try:
            for i in range(rounds):
                out["ref"].append(_probe_rig(ref_tree, Path(tmp) / "ref-cache", "default", repeats, sim_seconds))
                out["scheme1"].append(_probe_rig(root, Path(tmp) / "cache", "default", repeats, sim_seconds))
                out["scheme2"].append(_probe_rig(root, Path(tmp) / "cache", "scheme2", repeats, sim_seconds))
                if progress:
                    progress(i + 1, rounds, out)
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(ref_tree)],
                           capture_output=True)
            subprocess.run(["git", "-C", str(root), "worktree", "prune"], capture_output=True)
    return out


def bench_rig_against_reference(quick: bool) -> dict:
    """Scheme 2's speed-up over REFERENCE_COMMIT's rig model, same machine, same call (issue 28)."""
    name = f"rig model: scheme 2 speed-up over {REFERENCE_COMMIT}'s build"
    if quick:
        return {"name": name, "unit": "x", "skipped": "--quick: run `hydracam bench` for it"}
    try:
        r = rig_speed_against(REFERENCE_COMMIT, rounds=4, repeats=5)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        return {"name": name, "unit": "x", "skipped": str(exc).splitlines()[0]}
    ratios = [b / a for a, b in zip(r["ref"], r["scheme2"])]
    return {"name": name, "unit": "x", "reference_speed": statistics.median(r["ref"]),
            "scheme1_speed": statistics.median(r["scheme1"]), **_stats(ratios)}


def bench_calibration(frf_path: Path, quick: bool) -> dict:
    """One `hydracam calibrate --free auto` of the six-amplitude bench file on 2 workers."""
    name = "calibrate: six-amplitude file, --free auto"
    if quick:
        return {"name": name, "unit": "s (2 workers)", "skipped": "--quick: run `hydracam bench` for it"}
    from generator.core.frf import read_csv
    from sim.experiments.calibrate import FREE_AUTO, calibrate
    from sim.rigparams import load_rig
    frf = read_csv(frf_path)
    t0 = time.perf_counter()
    cal = calibrate(frf, load_rig(), FREE_AUTO, n_starts=2, seed=0, workers=2)
    return {"name": name, "unit": "s (2 workers)", "evaluations": sum(r["nfev"] for r in cal.runs),
            "free": len(FREE_AUTO), "frequencies": int(frf.freqs_hz.size), **_stats([time.perf_counter() - t0])}


def _suite_for_bench(work: Path, quick: bool) -> tuple[Path, dict]:
    """Measure and design a suite on the default rig, timed (the design-pipeline rows): made
    again, not reused from the store (whose entries these replace).  With quick, the store's
    suite when it has one (and the two rows say they were not timed)."""
    from generator.core.frf import write_csv
    from sim.measure import measure_rig
    from sim.rigparams import load_rig

    from generator.design.suite import build_suite
    from generator.core.suitefile import write_suite
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    frf = measure_rig(load_rig(), (0.5, 1, 2, 3, 4, 5), seed=0, show_progress=False, jobs=2, reuse=quick)
    t_measure = time.perf_counter() - t0
    write_csv(frf, work / "frf.csv")
    t0 = time.perf_counter()
    doc = build_suite(frf, log=lambda m: None, reuse=quick)
    t_design = time.perf_counter() - t0
    path = work / "suite.json"
    write_suite(doc, path)
    if quick:
        return path, {"measure_s": None, "design_s": None}
    return path, {"measure_s": t_measure, "design_s": t_design}


def bench_pipeline(suite_path: Path, times: dict, quick: bool) -> list[dict]:
    """Wall time of measure, design and table3 on 2 workers (one run each: minutes-long stages)."""
    from sim.experiments.table3 import run_table3_cases, table3_cases
    from generator.core.suitefile import load_suite

    rows = []
    for name, key in (("pipeline: measure (6 amplitudes)", "measure_s"), ("pipeline: design A-F", "design_s")):
        if times[key] is None:
            rows.append({"name": name, "unit": "s (2 workers)",
                         "skipped": "--quick: taken from the artefact store, not timed (run `hydracam bench` for it)"})
        else:
            rows.append({"name": name, "unit": "s (2 workers)", **_stats([times[key]])})
    if quick:
        rows.append({"name": "pipeline: table3", "unit": "s", "skipped": "--quick: run `hydracam bench` for it"})
        return rows
    names = list(load_suite(suite_path)["controllers"])
    t0 = time.perf_counter()
    run_table3_cases(suite_path, table3_cases(names, (0.1, 0.3, 0.5, 0.75, 1.0)), jobs=2, show_progress=False,
                     reuse=False)
    rows.append({"name": "pipeline: table3 (37 cases)", "unit": "s (2 workers)",
                 **_stats([time.perf_counter() - t0])})
    return rows


def bench_closed_loop(suite_path: Path, runs: int, quick: bool) -> list[dict]:
    """Cam tracking, F with all plug-ins: Python reference loop and the generated C emulator,
    timed alternately in the same run so their ratio compares like with like."""
    from sim.experiments.tracking import TrackingCase, run_case
    from generator.core.suitefile import load_suite

    suite = load_suite(suite_path)
    settle = 5 if quick else 40
    case = TrackingCase("F", 1.0, ("fb", "rc", "ff"), settle_cycles=settle)
    sim_s = (settle + 5) * 200 * TICK_S
    try:
        from sim.boards.emulator import run_case_c
        run_case_c(suite, case)                           # build and cache the library first
    except ImportError as exc:
        run_case_c = None
        why = f"emulator unavailable ({exc})"
    py, c = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        run_case(suite, case)
        py.append(sim_s / (time.perf_counter() - t0))
        if run_case_c is not None:
            t0 = time.perf_counter()
            run_case_c(suite, case)
            c.append(sim_s / (time.perf_counter() - t0))
    rows = [{"name": "closed loop: Python reference", "unit": "simulated s / wall s", **_stats(py)}]
    if c:
        rows.append({"name": "closed loop: generated C emulator", "unit": "simulated s / wall s", **_stats(c)})
        rows.append({"name": "closed loop: C / Python ratio", "unit": "x",
                     **_stats([a / b for a, b in zip(c, py)])})
    else:
        rows.append({"name": "closed loop: generated C emulator", "unit": "simulated s / wall s", "skipped": why})
    return rows


def _mac_lower_bound(ctrl: dict) -> dict:
    """Multiply-adds the realisation needs per tick: 5 per biquad (TDF-II), the repetitive FIRs
    (g = M Q and Q, plus 5 per 1/B^+ section when present) and the ZPETC numerator."""
    c = records.check(ctrl, records.FwController, "firmware model")   # typed: a misspelt field fails
    fb = 5 * len(c.sos)
    rc = len(c.rc.g_taps) + len(c.rc.q_taps) + 5 * len(c.rc.sec)
    ff = len(c.ff.num) + max(len(c.ff.b_a) - 1, 0)
    return {"fb": fb, "all": fb + rc + ff}


def firmware_model(suite_path: Path) -> dict:
    """The firmware model of every controller of the suite with the built-in cam (as `generate`)."""
    from generator.codegen import fwmodel
    from generator.core.cam import CamReference
    from generator.core.suitefile import load_suite
    suite = load_suite(suite_path)
    return fwmodel.build_firmware_model(suite, list(suite["controllers"]), CamReference().samples,
                                        suite_hash=suite["content_hash"])


def bench_firmware(model: dict, work: Path) -> list[dict]:
    """hc_step() instructions (callgrind, deterministic) and the Cortex-M4F image size."""
    import shutil

    from generator.codegen import render as firmware
    active = model["controllers"][0]          # hc_init starts with the first generated controller
    macs = _mac_lower_bound(active)
    rows = []
    if shutil.which("valgrind") is None:
        why = "valgrind not installed (make toolchain, or apt-get install valgrind)"
        rows += [{"name": f"hc_step instructions ({k})", "unit": "instructions", "skipped": why} for k in ("fb", "all")]
    else:
        for key, plugs in (("fb", False), ("all", True)):
            n = firmware.callgrind_instructions(model, work / f"cg-{key}", plugins=plugs)
            rows.append({"name": f"hc_step instructions ({key})", "unit": "instructions",
                         "lower_bound_macs": macs[key], "controller": active["name"], **_stats([n])})
    size = firmware.arm_size(model, work / "cm4") if shutil.which("arm-none-eabi-gcc") else None
    if size is None:
        why = "arm-none-eabi-gcc not installed (make toolchain)"
        rows += [{"name": n, "unit": "bytes", "skipped": why} for n in ("cortex-m4f flash", "cortex-m4f RAM")]
        rows.append({"name": "cortex-m4f budget share", "unit": "% of 0.5 ms", "skipped": why})
    else:
        rows.append({"name": "cortex-m4f flash", "unit": "bytes", **_stats([size["flash"]])})
        rows.append({"name": "cortex-m4f RAM", "unit": "bytes", **_stats([size["ram"]])})
        full = next((r for r in rows if r["name"] == "hc_step instructions (all)" and "median" in r), None)
        if full is None:
            rows.append({"name": "cortex-m4f budget share", "unit": "% of 0.5 ms", "skipped": "needs callgrind count"})
        else:
            cpi = 1.5   # assumption: Cortex-M4F at 168 MHz with flash wait states, FPU single-cycle MAC
            share = 100 * full["median"] * cpi / (168e6 * TICK_S)
            rows.append({"name": "cortex-m4f budget share", "unit": "% of 0.5 ms", "assumption":
                         "host x86-64 instruction count x 1.5 cycles per instruction at 168 MHz", **_stats([share])})
    return rows


def bench_supervisor(suite_path: Path, model: dict, work: Path, runs: int, quick: bool) -> list[dict]:
    """Decoder throughput at the full telemetry rate, its CPU share, and command-ack latency."""
    from generator.core import wire as protocol

    from supervisor.decode import BulkDecoder

    stream = _telemetry_stream(model, work, 2000)
    need = stream["frames_per_s"]
    rows = []
    # the supervisor's own decoder (records as one numpy array a frame), then the protocol's
    # reference decoder (a dict a record) it falls back on for anything but whole telemetry frames
    for label, make in (("supervisor (bulk decoder)", BulkDecoder), ("protocol.FrameDecoder", protocol.FrameDecoder)):
        rates = []
        for _ in range(runs):
            dec = make()
            t0 = time.perf_counter()
            frames = list(dec.feed(stream["bytes"]))
            rates.append(len(frames) / (time.perf_counter() - t0))
        rows += [{"name": f"{label}: frames decoded per s", "unit": "frames / s", **_stats(rates)},
                 {"name": f"{label}: decode CPU share at 2 kHz", "unit": "% of one core",
                  **_stats([100 * need / r for r in rates])}]
    lat = ack_latency_s(suite_path, n=5 if quick else 20)
    rows.append({"name": "command ack latency (emulator)", "unit": "ms", "note":
                 "set_controller written on the pty -> its ACK decoded, real-time emulator at 921600 baud",
                 **_stats([1e3 * x for x in lat])})
    return rows


def ack_latency_s(suite_path: Path, n: int = 10) -> list[float]:
    """Round trip of a controller-switch command through the real-time emulator's pty, as the
    supervisor sees it: from the write to the decoded ACK with the same sequence number."""
    import serial

    from sim.boards.realtime import RealtimeEmulator
    from generator.core import wire as protocol
    from generator.core.suitefile import load_suite
    out = []
    with RealtimeEmulator(load_suite(suite_path)) as emu:
        link = serial.Serial(emu.port_path, 921600, timeout=0.01)
        dec = protocol.FrameDecoder()
        n_ctrl = len(emu.controllers)
        try:
            time.sleep(0.3)
            link.reset_input_buffer()
            for i in range(n):
                seq = (i + 10) % 256
                t0 = time.perf_counter()
                link.write(protocol.encode_set_controller(seq, i % n_ctrl))
                got = None
                while got is None and time.perf_counter() - t0 < 2.0:
                    for f in dec.feed(link.read(4096)):
                        if f.name == "ack" and f.values.get("cmd_seq") == seq:
                            got = time.perf_counter() - t0
                if got is None:
                    raise RuntimeError(f"no ACK for command {seq} within 2 s")
                out.append(got)
                time.sleep(0.05)
        finally:
            link.close()
    return out


def _telemetry_stream(model: dict, work: Path, ticks: int) -> dict:
    """`ticks` ticks of telemetry exactly as the host firmware emits it at 2 kHz (no decimation)."""
    import numpy as np

    from generator.codegen import render as firmware
    lib = firmware.build_host_library(model, work / "tlm-host")
    fw = firmware.HostFirmware(lib)
    enc = np.zeros(ticks, dtype=np.int32)
    master = ((np.arange(ticks) * 64) % 12800).astype(np.uint32)
    data = bytearray()
    for k0 in range(0, ticks, 100):
        fw.run(enc[k0:k0 + 100], master[k0:k0 + 100])
        data += fw.read_tx()
    data += fw.read_tx(flush=True)
    from generator.core import wire as protocol
    n_frames = sum(1 for _ in protocol.FrameDecoder().feed(bytes(data)))
    return {"bytes": bytes(data), "frames_per_s": n_frames * 2000 / ticks}


def run_bench(quick: bool = False, work: Path | None = None) -> dict:
    runs = 3 if quick else 7
    load_start = [round(x, 2) for x in os.getloadavg()]
    work = Path(work or "build/bench")
    rows = [bench_rig(2.0 if quick else 10.0, runs)]
    rows += bench_rig_speedup(2.0 if quick else 10.0, runs)
    rows.append(bench_rig_against_reference(quick))
    suite_path, times = _suite_for_bench(work, quick)
    rows.append(bench_calibration(work / "frf.csv", quick))
    rows += bench_closed_loop(suite_path, runs, quick)
    model = firmware_model(suite_path)
    rows += bench_firmware(model, work)
    from sim.boards.pil import bench_rows as pil_rows      # the emulated Cortex-M4 (hydracam pil)
    rows += pil_rows(model, quick)
    rows += bench_supervisor(suite_path, model, work, runs, quick)
    rows += bench_pipeline(suite_path, times, quick)
    from sim.campaign.bench import bench_campaign
    rows += bench_campaign(suite_path, work, quick)
    return {
        "schema": "hydracam-bench/1",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "python": platform.python_version()},
        "quick": quick,
        "load_average": {"start": load_start, "end": [round(x, 2) for x in os.getloadavg()]},
        "rows": rows,
    }


def register(sub) -> None:
    p = sub.add_parser("bench", help="measure the project's speed figures on this machine")
    p.add_argument("--quick", action="store_true", help="fewer, shorter runs (for tests)")
    p.add_argument("--out", default="build/bench.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    report = run_bench(args.quick)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    print(f"{'figure':<40} {'median':>12} {'min':>12} {'max':>12}  unit")
    for row in report["rows"]:
        if "median" in row:
            print(f"{row['name']:<40} {row['median']:12.4g} {row['min']:12.4g} {row['max']:12.4g}  {row['unit']}")
        else:
            print(f"{row['name']:<40} {'-':>12}  skipped: {row['skipped']}")
    print(f"wrote {out}")
    return 0

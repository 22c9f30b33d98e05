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
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np


def _stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": len(values)}


def bench_rig(sim_seconds: float, runs: int) -> dict:
    """Open-loop rig model: simulated seconds per wall second on one core."""
    from sim.rig import Rig

    rig = Rig(seed=0)
    n = int(sim_seconds / rig.dt)
    u = 1e-3 * np.sin(2 * np.pi * 10.0 * rig.dt * np.arange(n))
    speeds = []
    for _ in range(runs):
        rig.reset(0)
        t0 = time.perf_counter()
        rig.run(u)
        speeds.append(sim_seconds / (time.perf_counter() - t0))
    return {"name": "rig model", "unit": "simulated s / wall s", **_stats(speeds)}


def run_bench(quick: bool = False) -> dict:
    runs = 3 if quick else 7
    rows = [bench_rig(2.0 if quick else 10.0, runs)]
    return {
        "schema": "hydracam-bench/1",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "python": platform.python_version()},
        "quick": quick,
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
    print(f"{'figure':<28} {'median':>12} {'min':>12} {'max':>12}  unit")
    for row in report["rows"]:
        if "median" in row:
            print(f"{row['name']:<28} {row['median']:12.1f} {row['min']:12.1f} {row['max']:12.1f}  {row['unit']}")
        else:
            print(f"{row['name']:<28} {'-':>12}  skipped: {row['skipped']}")
    print(f"wrote {out}")
    return 0

"""`hydracam table3`: every Table III case in parallel (sim.experiments.table3), printed next to the paper's."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from generator.core.paper import SCALES as PAPER_SCALES
from generator.core.errors import InputError

from generator.reference.controllers import BASELINE

from .common import add_inputs, read_inputs, scale, warn_cam


def register(sub) -> None:
    s = sub.add_parser("table3", help="Table III: six controllers x five scales, baseline and ablations",
                       description="Run every Table III case in parallel; print it next to the paper's numbers.")
    add_inputs(s)
    s.add_argument("--engine", choices=("python", "c", "c-f32"), default="python",
                   help="python: reference loop; c: generated C (double host build); c-f32: its float32 "
                        "build, what the target runs")
    s.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all cores)")
    s.add_argument("--out", default="build/table3.json", help="JSON with every case's metrics")
    s.add_argument("--scales", default=",".join(f"{x:g}" for x in PAPER_SCALES))
    s.set_defaults(func=run)




def run(args: argparse.Namespace) -> int:
    import time

    from sim.experiments.table3 import run_table3_cases, table3_cases, write_traces
    from generator.reporting.tables import format_table3

    suite, params, cam = read_inputs(args)
    try:
        scales = tuple(scale(float(x)) for x in args.scales.split(",") if x.strip())
    except ValueError as exc:
        raise InputError(f"--scales: expected numbers like 0.1,0.3,1, got {args.scales!r}") from exc
    names = list(suite["controllers"])
    cases = table3_cases(names, scales, args.seed, args.rpm, args.settle_cycles)
    from sim.experiments.table3 import whole_ticks
    if not whole_ticks(args.rpm):           # any real speed in the range: the generated C only
        if args.engine == "python":
            raise InputError(f"--rpm {args.rpm:g}: a revolution of no whole number of ticks runs on --engine c or c-f32")
        cases = [c for c in cases if c.controller != BASELINE]
        print(f"table3 at {args.rpm:g} r/min: without the baseline {BASELINE} (the Python engine's, whole-tick "
              "speeds only)", file=sys.stderr)
    warn_cam(cam, args.rpm, max(scales), params)
    t0 = time.perf_counter()
    traces: dict = {}
    rows = run_table3_cases(args.suite, cases, args.rig, args.cam, args.engine, args.jobs, traces=traces)
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"suite_hash": suite["content_hash"], "engine": args.engine, "seed": args.seed,
           "rig": args.rig or "default", "cam": args.cam or "synthesised", "wall_time_s": wall,
           "jobs": args.jobs or os.cpu_count(), "rows": rows}
    write_traces(out.with_name(out.stem + "_traces.npz"), rows, traces)
    out.write_text(json.dumps(doc, indent=1, default=float))
    print(format_table3(rows))
    print(f"{len(cases)} cases in {wall:.1f} s on {doc['jobs']} workers ({args.engine} engine); written to {out}")
    return 0

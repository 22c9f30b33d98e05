"""`hydracam validate`: Table I column 2 and Table II measured on the rig (sim.experiments.validate_suite)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

def register(sub) -> None:
    p = sub.add_parser("validate", help="Table I column 2 and Table II measured on the rig",
                       description="Measure each controller's closed-loop sensitivity (swept sine on the "
                                   "reference) and step responses on the rig.")
    p.add_argument("--suite", required=True, help="suite JSON written by `hydracam design`")
    p.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all cores)")
    p.add_argument("--out", default="build/validation.json", help="JSON with every measured curve")
    p.add_argument("--plots", default=None, help="directory for sensitivity and step-response PNGs")
    p.set_defaults(func=run)



def run(args: argparse.Namespace) -> int:
    from generator.reporting.figures import plot_validation
    from generator.reporting.tables import format_tables
    from generator.core.suitefile import load_suite
    from sim.rigparams import load_rig
    from sim.experiments.validate_suite import validate_suite
    suite = load_suite(args.suite)
    load_rig(args.rig)                                  # refuse a bad rig file before the workers start
    names = list(suite["controllers"])
    results = validate_suite(args.suite, names, args.rig, args.seed, args.jobs)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"suite_hash": suite["content_hash"], "rig": args.rig or "default",
                               "seed": args.seed, "controllers": results}, default=float))
    print(format_tables(results))
    if args.plots:
        for p in plot_validation(results, args.plots, suite):
            print(f"  plot {p}")
    print(f"validation written to {out}")
    return 0

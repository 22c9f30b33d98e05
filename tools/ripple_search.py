"""A seeded Latin-hypercube search of the speed memories' constants (docs/camming.md "A
speed-aware correction under ripple", issue 29): for each sampled configuration, F x1 on the
float32 build (engine c-f32) under a +-2 % ripple at each --hz around --rpm, on each rig noise
seed, the 50-revolution mean RMS after settling (tools/ripple_eval.py's measurement) over the
seed's steady figure at the same speed; the score is the worst ratio.  At a constant speed the
memories add exactly nothing, so the steady figure is measured once per seed.

    HYDRACAM_CACHE=build/cache nice -n 10 .venv/bin/python tools/ripple_search.py SUITE.json \\
        --n 48 --sample-seed 0 --seeds 0 1 2 --hz 1 2 5 --out build/ripple_search.jsonl \\
        [--rig sim/rigs/valve38.toml] [--fix rc_speed_quad=1] [--space rc_speed_rho=1.3:4]

Each line of --out is one configuration (its overrides, every cell's RMS and ratio, the score);
a second call with the same --out skips what is there (so a stopped search resumes).  Point 0 is
the shipped configuration.  At the end it prints the map: per constant, the best and the median
score in each quarter of its range, then the ten best points with every cell.  About 15 s a
configuration on a loaded 2-core machine (9 cells).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the plausible space: (low, high), sampled log-uniformly (every constant is a scale)
SPACE = {
    "rc_speed_tau_s": (0.7, 6.0),        # omega_ref and the normalisation's slow mean
    "rc_speed_tau_q_s": (0.01, 0.1),     # q = delta - its mean over tau_q
    "rc_speed_dmin": (0.001, 0.02),      # floor of the normalisation of delta
    "rc_speed_qmin": (0.0002, 0.005),    # floor of the normalisation of q
    "rc_speed_rho": (1.3, 4.0),          # cap of x^2 / mean(x^2); the memories' gain is 1 / rho of the budget
}


def sample(space: dict, n: int, seed: int) -> list[dict]:
    from scipy.stats import qmc
    keys = sorted(space)
    u = qmc.LatinHypercube(d=len(keys), seed=seed).random(n)
    out = []
    for row in u:
        pt = {}
        for k, x in zip(keys, row):
            lo, hi = space[k]
            pt[k] = float(f"{math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))):.4g}")
        out.append(pt)
    return out


def cell(suite, rig, seed: int, spec: str, over: dict, settle: int | None = None) -> dict:
    from generator.core.master import parse_master
    from sim.boards import emulator as em
    from sim.experiments.tracking import TrackingCase
    with em.config_overrides(over):
        r = em.run_master_case_c(suite, TrackingCase("F", 1.0, long_cycles=50, seed=seed, settle_cycles=settle), parse_master(spec), rig,
                                 target="generic-f32")
    if r["reason"]:
        return {"rms_um": math.inf, "reason": r["reason"]}
    return {"rms_um": r["long"]["rms_um_mean"], "se_um": r["long"]["rms_um_se"], "settle": r["settle_cycles"]}


def show_map(rows: list[dict], space: dict) -> None:
    import numpy as np
    print("\nThe map: score (worst ratio) by quarter of each constant's (log) range, best / median (n)")
    for k in sorted(space):
        lo, hi = space[k]
        edges = np.exp(np.linspace(math.log(lo), math.log(hi), 5))
        parts = []
        for a, b in zip(edges[:-1], edges[1:]):
            s = [r["score"] for r in rows if k in r["over"] and a <= r["over"][k] <= b]
            parts.append(f"{a:.3g}-{b:.3g}: {min(s):.3f} / {float(np.median(s)):.3f} ({len(s)})" if s
                         else f"{a:.3g}-{b:.3g}: -")
        print(f"- {k}: " + "; ".join(parts))
    best = sorted(rows, key=lambda r: r["score"])[:10]
    names = list(best[0]["cells"]) if best else []
    print("\n| " + " | ".join(["score", *[k.removeprefix("rc_speed_") for k in sorted(space)], *names]) + " |")
    print("|" + "---|" * (1 + len(space) + len(names)))
    for r in best:
        vals = [f"{r['over'].get(k, float('nan')):.4g}" for k in sorted(space)]
        cells = [f"{c['ratio']:.3f}" for c in r["cells"].values()]
        print(f"| {r['score']:.3f} | " + " | ".join(vals + cells) + " |")


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite")
    ap.add_argument("--n", type=int, default=48, help="sampled configurations (besides the shipped one)")
    ap.add_argument("--sample-seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="rig noise seeds")
    ap.add_argument("--hz", type=float, nargs="+", default=[1, 2, 5], help="ripple frequencies")
    ap.add_argument("--rpm", type=float, default=600.0)
    ap.add_argument("--amp", type=float, default=0.02, help="ripple amplitude, a fraction of the speed")
    ap.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    ap.add_argument("--settle", type=int, default=None,
                    help="settle this many revolutions before the 50 recorded (default: the steady-state rule, "
                         "sim.steady, which under ripple can stop on the speed memories' learning tail)")
    ap.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE",
                    help="a DEFAULT_CONFIG override held fixed for every point")
    ap.add_argument("--space", action="append", default=[], metavar="KEY=LO:HI",
                    help="search KEY over [LO, HI] (log-uniform); replaces the default space when given")
    ap.add_argument("--points", help="JSON list of override dicts to evaluate in place of the sample")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--map-only", action="store_true", help="print the map of --out and stop")
    a = ap.parse_args(argv)
    from generator.codegen.render import DEFAULT_CONFIG
    from generator.codegen.overrides import parse_overrides
    from generator.core.errors import InputError
    from generator.core.master import parse_master
    from generator.core.suitefile import load_suite
    from sim.boards import emulator as em
    from sim.experiments.tracking import TrackingCase
    from sim.rigparams import load_rig
    try:
        fixed = parse_overrides(a.fix)
    except InputError as exc:
        raise SystemExit(f"ripple_search: --fix {exc}") from None
    space = dict(SPACE)
    if a.space:
        space = {}
        for kv in a.space:
            key, _, rng = kv.partition("=")
            lo, _, hi = rng.partition(":")
            if key not in DEFAULT_CONFIG or not lo or not hi or not 0 < float(lo) < float(hi):
                raise SystemExit(f"ripple_search: --space {kv!r}: give KEY=LO:HI, 0 < LO < HI, a DEFAULT_CONFIG key")
            space[key] = (float(lo), float(hi))
    rows = [json.loads(x) for x in a.out.read_text().splitlines() if x.strip()] if a.out.exists() else []
    if a.map_only:
        show_map(rows, space)
        return 0
    suite = load_suite(a.suite)
    rig = load_rig(a.rig) if a.rig else None
    if a.points:
        points = json.loads(Path(a.points).read_text()) if Path(a.points).exists() else json.loads(a.points)
    else:
        points = [{k: DEFAULT_CONFIG[k] for k in space}] + sample(space, a.n, a.sample_seed)
    specs = [f"ripple:{a.rpm:g}:{a.amp:g}:{hz:g}" for hz in a.hz]
    steady = {}
    for s in a.seeds:
        r = em.run_master_case_c(suite, TrackingCase("F", 1.0, long_cycles=50, seed=s, settle_cycles=a.settle),
                                 parse_master(f"{a.rpm:g}"),
                                 rig, target="generic-f32")
        if r["reason"]:
            raise SystemExit(f"ripple_search: steady {a.rpm:g} r/min, seed {s}: {r['reason']}")
        steady[s] = r["long"]["rms_um_mean"]
    print("steady RMS um: " + ", ".join(f"seed {s} {v:.3f}" for s, v in steady.items()), flush=True)
    done = {json.dumps({**p["over"]}, sort_keys=True) for p in rows}
    with a.out.open("a") as fh:
        for i, pt in enumerate(points):
            over = {**fixed, **pt}
            key = json.dumps(over, sort_keys=True)
            if key in done:
                continue
            t0 = time.perf_counter()
            cells = {}
            for s in a.seeds:
                for spec in specs:
                    c = cell(suite, rig, s, spec, over, a.settle)
                    c["ratio"] = c["rms_um"] / steady[s]
                    cells[f"s{s}@{spec.rsplit(':', 1)[1]}Hz"] = c
            row = {"over": over, "cells": cells, "score": max(c["ratio"] for c in cells.values()),
                   "steady_um": steady, "rpm": a.rpm, "rig": a.rig or "default", "settle": a.settle}
            fh.write(json.dumps(row, sort_keys=True) + "\n")
            fh.flush()
            rows.append(row)
            done.add(key)
            print(f"[{i + 1}/{len(points)}] {time.perf_counter() - t0:.0f} s score {row['score']:.3f} "
                  + " ".join(f"{k.removeprefix('rc_speed_')}={v:.4g}" for k, v in pt.items())
                  + " | " + " ".join(f"{c['ratio']:.2f}" for c in cells.values()), flush=True)
    show_map([r for r in rows if all(k in r["over"] for k in space)], space)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

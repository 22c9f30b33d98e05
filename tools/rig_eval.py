"""Evaluate a rig file against the suite's acceptance criteria (issue 15, "Done when").

For one rig TOML and one measurement seed it runs the real pipeline, in order:
`hydracam measure --rig R --seed S`, `hydracam design` (reads only the FRF file),
`hydracam validate --rig R --seed S`, then the Table III proper cells at full and 1/10 scale
(`sim.experiments.table3.run_table3_cases`, the code `hydracam table3` runs, without the baseline and the
ablations, which no criterion reads), and prints the criteria as one table with a verdict each.
The cells run on the float32 build the target runs (`--engine c-f32`, default: what ships), or
the double host build (`c`) or the Python reference loop (`python`) for comparison.

    nice .venv/bin/python tools/rig_eval.py --rig sim/rigs/default.toml --seed 0 [--out build/eval]

Everything it writes (FRF, suite, validation, table3 JSON, criteria JSON) goes under --out/RIG-sS/;
`--reuse` skips the stages whose output file already exists.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAMES = "ABCDEF"
TABLE2_MM = (1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
PAPER_F_FULL = (26.0, 6.8, 4.6)          # generator.core.paper holds the paper's numbers; quoted here as the criterion


def hydracam(*args: str) -> None:
    cmd = [sys.executable, "-m", "generator.cli", *args]
    print("$ hydracam " + " ".join(args), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def run_pipeline(rig: Path, seed: int, out: Path, reuse: bool, jobs: int | None,
                 engine: str = "c-f32") -> tuple[dict, dict, list]:
    out.mkdir(parents=True, exist_ok=True)
    frf, suite, val, t3 = out / "frf.csv", out / "suite.json", out / "validation.json", out / "table3.json"
    j = ["--jobs", str(jobs)] if jobs else []
    if not (reuse and frf.exists()):
        hydracam("measure", "--rig", str(rig), "--seed", str(seed), "--out", str(frf), *j)
    if not (reuse and suite.exists()):
        hydracam("design", "--frf", str(frf), "--out", str(suite))
    if not (reuse and val.exists()):
        hydracam("validate", "--suite", str(suite), "--rig", str(rig), "--seed", str(seed), "--out", str(val), *j)
    if not (reuse and t3.exists()):
        from sim.experiments.table3 import run_table3_cases, table3_cases
        print(f"$ table3 cells A-F at full and 1/10 scale (rig {rig}, seed {seed})", flush=True)
        cases = [c for c in table3_cases(list(NAMES), (1.0, 0.1), seed) if c.controller in NAMES
                 and c.plugins == ("fb", "rc", "ff")]
        rows = run_table3_cases(str(suite), cases, str(rig), None, engine, jobs)
        t3.write_text(json.dumps({"rig": str(rig), "seed": seed, "engine": engine, "rows": rows}, default=float))
    return (json.loads(suite.read_text()), json.loads(val.read_text())["controllers"],
            json.loads(t3.read_text())["rows"])


def criteria(suite: dict, val: dict, rows: list) -> list[tuple[str, str, bool | None]]:
    """(figure, measured value, holds?) for every criterion."""
    c = suite["controllers"]
    out: list[tuple[str, str, bool | None]] = []
    tau = [c[n]["break_frequency_rad_s"] for n in NAMES]
    strict = all(a > b for a, b in zip(tau, tau[1:]))
    out.append(("Table I 1/tau A..F (rad/s)", " ".join(f"{t:.4f}" for t in tau), strict))
    out.append(("Table I F/A <= 0.8", f"{tau[-1] / tau[0]:.2f}", tau[-1] / tau[0] <= 0.8))
    rp = max(c[n]["rp_peak"] for n in NAMES)
    out.append(("Table I max rp_peak < 1", f"{rp:.5f}", rp < 1))
    col2 = [val[n]["max_allowable_amplitude_mm"] for n in NAMES]
    num = [x if x is not None else 0.0 for x in col2]
    ok2 = all(a <= b for a, b in zip(num, num[1:])) and num[-1] >= 2.0
    out.append(("Table I col 2 non-decreasing, F >= 2 mm",
                "/".join("none" if x is None else f"{x:g}" for x in col2), ok2))

    def t2(n: str, a: float):
        steps = val[n]["steps"]
        key = next((k for k in steps if math.isclose(float(k), a)), None)
        if key is not None and steps[key]["unstable"]:
            return "unst"
        v = next((v for k, v in val[n]["table2"].items() if math.isclose(float(k), a)), None)
        return v

    def fmt(v):
        return "unst" if v == "unst" else ("-" if v is None else f"{v:.2f}")

    for n in "ABCF":
        out.append((f"Table II {n} at 1.5..4 mm", " ".join(fmt(t2(n, a)) for a in TABLE2_MM), None))
    out.append(("Table II A unstable by 4 mm", fmt(t2("A", 4.0)), any(t2("A", a) == "unst" for a in TABLE2_MM)))
    amps = sorted({float(k) for k in val["A"]["table2"]})

    def first_bad(n):
        for a in amps:
            v = t2(n, a)
            if v == "unst" or (v is not None and v > 0.3):
                return a
        return math.inf
    fb = [first_bad(n) for n in NAMES]
    out.append(("Table II first step unstable/>0.3, A..F", " ".join("-" if math.isinf(x) else f"{x:g}" for x in fb),
                all(a <= b for a, b in zip(fb, fb[1:]))))
    fmax = [t2("F", a) for a in amps if a <= 4.0]
    fworst = "unst" if "unst" in fmax else max(v for v in fmax if v is not None)
    out.append(("Table II F <= 0.15 up to 4 mm", fmt(fworst), fworst != "unst" and fworst <= 0.15))

    cell = {(r["case"]["controller"], r["case"]["scale"]): r for r in rows}

    def metrics(n, s):
        r = cell[(n, s)]
        return None if r["unstable"] else r["metrics"]
    mf, ma = metrics("F", 1.0), metrics("A", 1.0)
    if mf:
        fig = (mf["max_um"], mf["rms_um"], mf["c2c_um"])
        out.append(("Table III full F max/RMS/c2c (um) within 26/6.8/4.6",
                    "/".join(f"{x:.1f}" for x in fig), all(x <= p for x, p in zip(fig, PAPER_F_FULL))))
    else:
        out.append(("Table III full F", cell[("F", 1.0)]["reason"], False))
    if ma and mf:
        out.append(("Table III full A max/RMS/c2c (um)", f"{ma['max_um']:.1f}/{ma['rms_um']:.1f}/{ma['c2c_um']:.1f}", None))
        out.append(("Table III full A/F RMS >= 2", f"{ma['rms_um'] / mf['rms_um']:.2f}", ma["rms_um"] >= 2 * mf["rms_um"]))
    else:
        out.append(("Table III full A", "unstable: " + str(cell[("A", 1.0)]["reason"]), True if mf else None))
    lo = {}
    for n in "ABF":
        r = cell[(n, 0.1)]
        lo[n] = None if r["unstable"] else r["long"]
    txt = " ".join(f"{n} {v['rms_um_mean']:.2f}+-{v['rms_um_se']:.2f}" if v else f"{n} unst" for n, v in lo.items())
    ok = False
    if lo["F"]:
        for n in "AB":
            if lo[n]:
                se = math.hypot(lo[n]["rms_um_se"], lo["F"]["rms_um_se"])
                ok = ok or lo["F"]["rms_um_mean"] - lo[n]["rms_um_mean"] > 2 * se
    out.append(("Table III 1/10: A or B below F by > 2 SE (50-cycle RMS um)", txt, ok))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "sim" / "rigs" / "default.toml"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "build" / "eval"))
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--engine", choices=("c-f32", "c", "python"), default="c-f32",
                    help="Table III cells on the float32 build the target runs (default), the double host "
                         "build, or the Python reference loop")
    ap.add_argument("--reuse", action="store_true", help="keep stage outputs that already exist")
    ap.add_argument("--margins", default="", metavar="NAMES",
                    help="also print, for these controllers (e.g. AF), the gain factor at which a step of "
                         "0.1/0.5/1.5/4 mm goes unstable (sim.experiments.rig_margin)")
    args = ap.parse_args(argv)
    rig = Path(args.rig).resolve()
    if any(n not in NAMES for n in args.margins):
        print(f"rig_eval: --margins takes controller letters from {NAMES}, got {args.margins!r}", file=sys.stderr)
        return 2
    out = Path(args.out) / f"{rig.stem}-s{args.seed}"
    from generator.core.errors import InputError
    from sim.rigparams import load_rig
    try:
        load_rig(rig)                       # a bad rig file: one line, before any stage runs
    except InputError as exc:
        print(f"rig_eval: {exc}", file=sys.stderr)
        return 2
    try:
        suite, val, rows = run_pipeline(rig, args.seed, out, args.reuse, args.jobs, args.engine)
    except subprocess.CalledProcessError as exc:   # the stage printed its own one-line reason
        print(f"rig_eval: stage `{' '.join(exc.cmd[3:5])}` failed with status {exc.returncode}", file=sys.stderr)
        return exc.returncode
    rows_out = criteria(suite, val, rows)
    print(f"\nrig {rig.name}, seed {args.seed}")
    w = max(len(r[0]) for r in rows_out)
    for name, value, ok in rows_out:
        mark = "" if ok is None else ("  holds" if ok else "  MISSES")
        print(f"  {name:<{w}}  {value}{mark}")
    if args.margins:
        from sim.experiments.rig_margin import format_margins, margin_table
        params = load_rig(rig)
        print("  step gain margins (controller gain x g until the step is unstable):")
        for n in args.margins:
            print("    " + format_margins(n, margin_table(params, suite["controllers"][n]["kfb_sos"], seed=args.seed)),
                  flush=True)
    (out / "criteria.json").write_text(json.dumps([{"figure": a, "value": b, "holds": c} for a, b, c in rows_out],
                                                  indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Electronic camming figures of docs/camming.md (issue 29), measured on the C engine.

    nice .venv/bin/python tools/camming_eval.py --suite build/suite.json [--out build/camming] [--engine c-f32]

Runs F (seed 0, default rig) through `sim.boards.emulator.run_master_case_c` / `MasterRun` on the build
that ships (--engine c-f32, the float32 generic-f32 build the Cortex-M4F runs bit for bit; c: the
double host build):
the speed sweep 250-900 r/min in 50 r/min steps at full and 1/10 scale, the +-2 % ripple at
1/2/5 Hz around 600 r/min, and the 300 -> 600 r/min ramp in 10 s (10 s at 300 first); writes
camming.json and the two figures (error against master speed, error through the ramp) rendered
from it.  About 3 min of CPU.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

LONG = 50                         # revolutions of the long means (the criteria's 50-cycle standard errors)
RAMP = "ramp:300:600:10:10"
RAMP_REVS = (50, 75, 40)          # revolutions at 300 r/min, through the ramp, at 600 r/min


TARGETS = {"c-f32": "generic-f32", "c": "host"}


def measure(suite: dict, controller: str = "F", engine: str = "c-f32") -> dict:
    from generator.core.master import constant, parse_master
    from sim.boards.emulator import MasterRun, run_master_case_c
    from sim.experiments.tracking import TrackingCase

    target = TARGETS[engine]
    out: dict = {"controller": controller, "engine": engine, "sweep": [], "ripple": [], "ramp": {}}
    for scale in (1.0, 0.1):
        for rpm in range(250, 901, 50):
            r = run_master_case_c(suite, TrackingCase(controller, scale, long_cycles=LONG), constant(float(rpm)),
                                  target=target)
            out["sweep"].append({"scale": scale, "rpm": rpm, "reason": r["reason"], **r["metrics"],
                                 "long": r.get("long", {})})
            print("sweep", scale, rpm, round(r["metrics"].get("rms_um", float("nan")), 2),
                  {k: round(v, 3) for k, v in r.get("long", {}).items()}, flush=True)
    steady = next(row for row in out["sweep"] if row["scale"] == 1.0 and row["rpm"] == 600)
    for hz in (1.0, 2.0, 5.0):
        r = run_master_case_c(suite, TrackingCase(controller, 1.0, long_cycles=LONG),
                              parse_master(f"ripple:600:0.02:{hz:g}"), target=target)
        lg = r.get("long", {})
        out["ripple"].append({"hz": hz, "reason": r["reason"], **r["metrics"], "long": lg,
                              "ratio_to_steady": lg.get("rms_um_mean", float("nan")) / steady["long"]["rms_um_mean"]})
        print("ripple", hz, out["ripple"][-1].get("rms_um"), {k: round(v, 3) for k, v in lg.items()}, flush=True)
    prof = parse_master(RAMP)
    run = MasterRun(suite, TrackingCase(controller, 1.0), prof, target=target)
    rms, mx = [], []
    for _ in range(sum(RAMP_REVS)):
        e, why = run.run_revs(1)
        if why:
            out["ramp"]["reason"] = why
            break
        rms.append(float(np.sqrt(np.mean(e ** 2)) * 1e6))
        mx.append(float(np.abs(e).max() * 1e6))
    end = float(prof.rev(np.array([prof.t0_s + prof.duration_s]))[0])
    out["ramp"].update({"profile": RAMP, "rms_um": rms, "max_um": mx, "ramp_start_rev": float(prof.rev(np.array([prof.t0_s]))[0]),
                        "ramp_end_rev": end, "steady_600_rms_um": steady["long"]["rms_um_mean"]})
    return out


def figures(doc: dict, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    for scale, mark in ((1.0, "o-"), (0.1, "s--")):
        rows = [r for r in doc["sweep"] if r["scale"] == scale and "rms_um" in r]
        rpm = [r["rpm"] for r in rows]
        ax.semilogy(rpm, [r["rms_um"] for r in rows], mark, label=f"RMS, scale {scale:g}")
        ax.semilogy(rpm, [r["max_um"] for r in rows], mark, alpha=0.4, label=f"max, scale {scale:g}")
    ax.set_xlabel("master speed (r/min)")
    ax.set_ylabel("tracking error (um)")
    ax.set_title(f"{doc['controller']}, fb+rc+ff, {doc.get('engine', 'c')} engine: error against master speed")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    p = out / "camming_speed_sweep.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    ramp = doc["ramp"]
    fig, ax = plt.subplots(figsize=(7, 4))
    rev = np.arange(len(ramp["rms_um"]))
    ax.plot(rev, ramp["rms_um"], label="RMS a revolution")
    ax.plot(rev, ramp["max_um"], alpha=0.5, label="max a revolution")
    ax.axvspan(ramp["ramp_start_rev"], ramp["ramp_end_rev"], color="0.9", label="300 -> 600 r/min in 10 s")
    ax.axhline(1.1 * ramp["steady_600_rms_um"], color="k", ls=":", label="1.1 x steady RMS at 600 r/min")
    ax.set_xlabel("master revolution")
    ax.set_ylabel("tracking error (um)")
    ax.set_yscale("log")
    ax.set_title(f"{doc['controller']}, full scale, {doc.get('engine', 'c')} engine: error through the master ramp")
    ax.legend(fontsize=8)
    p = out / "camming_ramp.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", required=True)
    ap.add_argument("--out", default="build/camming")
    ap.add_argument("--reuse", action="store_true", help="redraw from an existing camming.json")
    ap.add_argument("--engine", choices=sorted(TARGETS), default="c-f32")
    a = ap.parse_args()
    from generator.core.suitefile import load_suite
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    js = out / "camming.json"
    if not (a.reuse and js.exists()):
        js.write_text(json.dumps(measure(load_suite(a.suite), engine=a.engine), indent=1))
    for p in figures(json.loads(js.read_text()), out):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

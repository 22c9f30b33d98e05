"""Electronic camming figures of docs/camming.md (issue 29), measured on the C engine.

    nice .venv/bin/python tools/camming_eval.py --suite build/demo/suite.json [--out build/camming] [--engine c-f32] [--jobs 1]

The same store cells as the tests and the demo's report (sim.experiments.camming): F (seed 0,
default rig) on the build that ships (--engine c-f32, the float32 generic-f32 build the
Cortex-M4F runs bit for bit; c: the double host build), the speed sweep on the tests' grid
(250-900 r/min in 50 r/min steps) at full and 1/10 scale, the 300 -> 600 r/min ramp in 10 s
(10 s at 300 first), and the +-2 % ripple at 1/2/5 Hz around 600 r/min; writes camming.json and
the report's two figures (generator.reporting.camfigures) drawn from it.  About 1.5 min of CPU
from a cold store, seconds from a warm one.
"""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def measure(suite_path, controller: str = "F", engine: str = "c-f32", jobs: int = 1) -> dict:
    from generator.core.master import parse_master
    from generator.core.suitefile import load_suite
    from sim.boards.emulator import run_master_case_c
    from sim.experiments.camming import LONG, SWEEP_RPM, TARGETS, camming_doc
    from sim.experiments.tracking import TrackingCase

    doc = camming_doc(suite_path, SWEEP_RPM, controller=controller, engine=engine, jobs=jobs)
    steady = doc["steady_600"]["long"]["rms_um_mean"]
    suite = load_suite(suite_path)
    doc["ripple"] = []
    for hz in (1.0, 2.0, 5.0):
        r = run_master_case_c(suite, TrackingCase(controller, 1.0, long_cycles=LONG),
                              parse_master(f"ripple:600:0.02:{hz:g}"), target=TARGETS[engine])
        lg = r.get("long", {})
        doc["ripple"].append({"hz": hz, "reason": r["reason"], **r["metrics"], "long": lg,
                              "ratio_to_steady": lg.get("rms_um_mean", float("nan")) / steady})
        print("ripple", hz, {k: round(v, 3) for k, v in lg.items()}, flush=True)
    return doc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", required=True)
    ap.add_argument("--out", default="build/camming")
    ap.add_argument("--reuse", action="store_true", help="redraw from an existing camming.json")
    ap.add_argument("--engine", choices=("c-f32", "c"), default="c-f32")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--docs", action="store_true", help="copy the figures to docs/figures/camming_*.png")
    a = ap.parse_args()
    from generator.reporting import camfigures
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    js = out / "camming.json"
    if not (a.reuse and js.exists()):
        js.write_text(json.dumps(measure(a.suite, engine=a.engine, jobs=a.jobs), indent=1))
    doc = json.loads(js.read_text())
    for rec, docs_name in ((camfigures.fig_speed_sweep(out, doc), "camming_speed_sweep.png"),
                           (camfigures.fig_ramp(out, doc), "camming_ramp.png")):
        print(rec.path, *rec.checks, sep="\n  ")
        if a.docs:
            shutil.copy(rec.path, Path(__file__).resolve().parents[1] / "docs" / "figures" / docs_name)
    print(camfigures.sweep_md(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`hydracam demo`: the whole workflow a user runs on a rig, on the embedded default.

measure -> design (Table I) -> validate (Table I col. 2, Table II) -> generate + compile firmware
for every target -> Table III through the emulator -> camming (F at other master speeds and
through a speed ramp, issue 29) -> report.md / report.html with the figures.
Each stage is the same code as its own subcommand; this module only sequences them, shows one
progress line over all stages, and writes the report from this run's data.  Every stage's output
is an artefact of the store (generator.core.store): a second `hydracam demo` reuses what is still
valid (same rig, seed, cam and code) and says so, one line per reused stage.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

STAGES = ("measure", "design", "validate", "firmware", "table3", "camming", "report")


def register(sub) -> None:
    p = sub.add_parser("demo", help="measure -> design -> firmware -> Table III -> report, end to end",
                       description="Run the whole pipeline on the rig (simulated by default) and write a "
                                   "report with Tables I-III and the analogues of the paper's Figs. 2-10.")
    p.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    p.add_argument("--cam", help="cam profile CSV with header angle_deg,lift_mm (default: the synthesised lobe)")
    p.add_argument("--out", default="build/demo", help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all cores)")
    p.add_argument("--engine", choices=("c-f32", "c", "python"), default="c-f32",
                   help="Table III through the emulator on the float32 build the Cortex-M4F target runs "
                        "(c-f32, default: what ships), on the double host build (c), or the Python reference loop")
    p.set_defaults(func=run)


class StageProgress:
    """One line per stage over the whole run: '[3/6] validate ... done in 12.1 s'."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.times: dict[str, float] = {}

    def start(self, name: str, what: str) -> None:
        self._name, self._t = name, time.perf_counter()
        i = STAGES.index(name) + 1
        self.stream.write(f"[{i}/{len(STAGES)}] {name}: {what}\n")
        self.stream.flush()

    def done(self, note: str = "", entries=None) -> None:
        """The stage's last line; with the store entries it used (generator.core.store.record),
        'reused ...' when it made none of them."""
        from generator.core import store
        dt = time.perf_counter() - self._t
        self.times[self._name] = dt
        head = f"[{STAGES.index(self._name) + 1}/{len(STAGES)}] {self._name}:"
        if entries and all(e.reused for e in entries):
            self.stream.write(f"{head} reused from the store in {dt:.1f} s - {store.summary(entries)}"
                              f"{'; ' + note if note else ''}\n")
        else:
            self.stream.write(f"{head} done in {dt:.1f} s{' - ' + note if note else ''}\n")
        self.stream.flush()


def _measure(args, out: Path, prog: StageProgress):
    from generator.core import store
    from generator.core.frf import read_csv, write_csv
    from sim.measure import measure_rig
    from sim.rigparams import load_rig

    prog.start("measure", "swept sine at 0.5, 1, 2, 3, 4, 5 mm")
    params = load_rig(args.rig)
    with store.record() as used:
        frf = measure_rig(params, (0.5, 1, 2, 3, 4, 5), seed=args.seed, jobs=args.jobs)
    write_csv(frf, out / "frf.csv")
    prog.done(f"{out / 'frf.csv'}", used)
    # the design reads the file, as `hydracam design --frf` does: the same suite, bit for bit
    return params, read_csv(out / "frf.csv")


def _design(args, frf, out: Path, prog: StageProgress):
    from generator.core import store
    from generator.core.suitefile import write_suite
    from generator.design.suite import build_suite

    prog.start("design", "nominal models, W_r, H-infinity robust performance A-F")
    with store.record() as used:
        doc = build_suite(frf, seed=args.seed)
    doc = write_suite(doc, out / "suite.json")
    prog.done(f"{out / 'suite.json'}", used)
    return doc


def _validate(args, out: Path, prog: StageProgress):
    from generator.core import store
    from sim.experiments.validate_suite import validate_suite

    prog.start("validate", "measured sensitivity (Table I col. 2) and step responses (Table II)")
    suite = json.loads((out / "suite.json").read_text())
    names = list(suite["controllers"])
    with store.record() as used:
        res = validate_suite(out / "suite.json", names, args.rig, args.seed, args.jobs)
    (out / "validation.json").write_text(json.dumps({"suite_hash": suite.get("content_hash"), "controllers": res},
                                                    default=float))
    prog.done("", used)
    return res


def _firmware(args, doc, out: Path, prog: StageProgress) -> list[dict]:
    from generator.core import cam as cam_mod, store
    from generator.codegen import render as firmware, fwmodel, toolchain

    prog.start("firmware", "generate and compile host, generic-f32 and cortex-m4f")
    n = cam_mod.points_per_rev(600.0)
    profile = cam_mod.load_cam_csv(args.cam, n) if args.cam else None
    table = cam_mod.CamReference(profile).samples
    validation = json.loads((out / "validation.json").read_text()) if (out / "validation.json").exists() else None
    src = store.source_digest("generator.codegen.render")
    results = []
    with store.record() as used:
        model, _ = store.make_json(
            "fwmodel", store.digest("fwmodel", doc["content_hash"], list(map(float, table)), validation, src),
            lambda: fwmodel.build_firmware_model(doc, fwmodel.controller_order(doc["controllers"]), table,
                                                 suite_hash=doc["content_hash"], validation=validation),
            {"suite_hash": doc["content_hash"]})
        for target in ("host", "generic-f32", "cortex-m4f"):
            tree = out / f"fw-{target}"
            if tree.exists():
                shutil.rmtree(tree)
            spec = firmware.TARGETS[target]
            cc = spec["cc"] if shutil.which(spec["cc"]) else ("gcc" if target == "generic-f32" and shutil.which("gcc") else None)
            goal = ["hc.elf"] if target == "cortex-m4f" else []

            def build(tmp: Path, target=target, cc=cc, goal=goal) -> None:
                written = firmware.render(model, target, tmp)
                (tmp / "rendered.json").write_text(json.dumps(sorted(Path(w).name for w in written)))
                if cc is not None:
                    toolchain.make(tmp, goal, cc=cc, what=f"the {target} firmware")
            entry = store.make("firmware", store.digest("firmware", model, target, cc, src), build,
                               {"target": target, "cc": cc, "suite_hash": doc["content_hash"]})
            shutil.copytree(entry.path, tree, ignore=shutil.ignore_patterns(store.MANIFEST, "rendered.json"))
            files = json.loads((entry.path / "rendered.json").read_text())
            result = {"target": target, "path": str(tree), "files": len(files), "compiled": cc is not None}
            if cc is None:
                result["note"] = f"not built: {spec['cc']} missing (make toolchain)"
            else:
                result.update(firmware_size(tree, target))
            results.append(result)
    (out / "firmware.json").write_text(json.dumps(results, indent=1))
    prog.done(", ".join(f"{r['target']} {'ok' if r['compiled'] else 'skipped'}" for r in results), used)
    return results


def firmware_size(tree: Path, target: str) -> dict:
    """Flash (text + data) and RAM (data + bss) of what the target's Makefile built: the linked
    image hc.elf on the board, the controller library libhc.a (its objects summed) elsewhere;
    {} when no size tool is found."""
    from generator.codegen.toolchain import size_of
    tool = "arm-none-eabi-size" if target == "cortex-m4f" else "size"
    what = tree / ("hc.elf" if target == "cortex-m4f" else "libhc.a")
    if not what.exists() or shutil.which(tool) is None:
        return {}
    size = size_of(what, tool)
    return {"flash_bytes": size["flash"], "ram_bytes": size["ram"], "size_of": what.name}


def _table3(args, doc, out: Path, prog: StageProgress) -> dict:
    from generator.core import store
    from sim.experiments.table3 import run_table3_cases, table3_cases, write_traces

    prog.start("table3", f"six controllers x five scales, baseline, ablations ({args.engine} engine)")
    cases = table3_cases(list(doc["controllers"]), (0.1, 0.3, 0.5, 0.75, 1.0), args.seed)
    t0 = time.perf_counter()
    traces: dict = {}
    with store.record() as used:
        rows = run_table3_cases(out / "suite.json", cases, args.rig, args.cam, args.engine, args.jobs, traces=traces)
    res = {"engine": args.engine, "wall_time_s": time.perf_counter() - t0, "rows": rows}
    (out / "table3.json").write_text(json.dumps(res, default=float, indent=1))
    write_traces(out / "table3_traces.npz", rows, traces)     # Figs. 9-10 of the report
    prog.done("", used)
    return res


def _camming(args, out: Path, prog: StageProgress) -> dict | None:
    """F through the generated C at the coarse sweep's master speeds (sim.experiments.camming.DEMO_RPM,
    full and 1/10 scale) and through the 300 -> 600 r/min ramp: camming.json for the report.  The
    cells are the store artefacts tests/test_camming.py asserts on (its grid holds these speeds)."""
    from generator.core import store
    from sim.experiments.camming import DEMO_RPM, camming_doc

    engine = args.engine if args.engine in ("c-f32", "c") else "c-f32"
    suite = json.loads((out / "suite.json").read_text())
    if "F" not in suite["controllers"]:
        return None
    prog.start("camming", f"F at {len(DEMO_RPM)} master speeds {DEMO_RPM[0]}-{DEMO_RPM[-1]} r/min, x1 and x0.1, "
                          f"and a 300 -> 600 r/min ramp ({engine} engine)")
    with store.record() as used:
        doc = camming_doc(out / "suite.json", DEMO_RPM, rig=args.rig, cam_path=args.cam, engine=engine,
                          seed=args.seed, jobs=args.jobs)
    (out / "camming.json").write_text(json.dumps(doc, indent=1))
    prog.done(str(out / "camming.json"), used)
    return doc


def run(args: argparse.Namespace) -> int:
    from sim.rigparams import load_rig

    from generator.core import cam as cam_mod
    from generator.reporting import report
    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    load_rig(args.rig)                                   # bad inputs fail before minutes of work
    if args.cam:
        cam_mod.load_cam_csv(args.cam, cam_mod.points_per_rev(600.0))
    prog = StageProgress()
    params, frf = _measure(args, out, prog)
    doc = _design(args, frf, out, prog)
    val = _validate(args, out, prog)
    fw = _firmware(args, doc, out, prog)
    t3 = _table3(args, doc, out, prog)
    _camming(args, out, prog)
    prog.start("report", "figures and report.md / report.html")
    paths = report.write_report(out, args, prog.times)
    prog.done(str(paths["md"]))
    print(report.console_summary(doc, val, t3))
    print(f"\nreport: {paths['md']}  and  {paths['html']}")
    for r in fw:
        print(f"firmware {r['target']:12s} {r['path']}  "
              + ("compiled" if r["compiled"] else r.get("note", "not compiled"))
              + (f"  (flash {r['flash_bytes']} B, RAM {r['ram_bytes']} B)" if "flash_bytes" in r else ""))
    print(f"\nsupervise this suite on the emulated rig:\n  hydracam supervise --emulator --suite {out / 'suite.json'}")
    print(f"total {time.perf_counter() - prog.t0:.0f} s")
    return 0

"""Fingerprint of the generated firmware's numbers: run before and after a firmware refactoring
that must not change a number (issue 27 item 4), and compare the two JSON files.

What it records, on the suite designed from the default rig (seed 0) and the default cam:
  * through the C emulator (sim.boards.emulator.run_case_c, double host build): the Table III metrics
    and the SHA-256 of the recorded error trace (float64 bytes) of F x1 fb+rc+ff, A x0.5 fb+rc+ff,
    C x1 fb+rc, E x0.1 fb+rc+ff;
  * a switching schedule F -> A -> F on the host firmware around the Python rig, one tick at a
    time (tests/test_firmware_switch_rig.py's schedule, shortened): SHA-256 of e and of v_3m;
  * the float32 generic-f32 build (sim.boards.pil.float32_host_case) on F x1: its Table III metrics;
  * the QEMU lock-step PIL (sim.boards.pil.run_case_pil) on F x1 with 10 settling cycles: SHA-256 of the
    target's commands and of its error trace (skipped, and said so, without the ARM tools).

    HYDRACAM_CACHE=build/cache nice -n 10 .venv/bin/python tools/fw_fingerprint.py --out before.json
    ... change the templates ...
    HYDRACAM_CACHE=build/cache nice -n 10 .venv/bin/python tools/fw_fingerprint.py --out after.json \
        --compare before.json

The suite is designed once and kept at --suite (default build/fingerprint-suite.json), so the
second run compares the firmware alone.  Exit 1 when --compare finds a difference.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

EMU_CASES = (("F", 1.0, ("fb", "rc", "ff")), ("A", 0.5, ("fb", "rc", "ff")),
             ("C", 1.0, ("fb", "rc")), ("E", 0.1, ("fb", "rc", "ff")))


def sha(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def suite_at(path: Path) -> dict:
    from generator.core.suitefile import load_suite, write_suite
    if not path.exists():
        from generator.design.suite import build_suite
        from sim.measure import measure_rig
        from sim.rigparams import load_rig
        print("designing the default suite (seed 0) ...", file=sys.stderr, flush=True)
        frf = measure_rig(load_rig(), (0.5, 1, 2, 3, 4, 5), seed=0, show_progress=False)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_suite(build_suite(frf, log=lambda m: None), path)
    return load_suite(path)


def emulator_cases(suite: dict) -> dict:
    from sim.boards.emulator import run_case_c
    from sim.experiments.tracking import TrackingCase
    out = {}
    for name, scale, plugins in EMU_CASES:
        case = TrackingCase(name, scale, plugins)
        res = run_case_c(suite, case)
        out[case.label()] = {"metrics": res["metrics"], "error_sha256": sha(res["error_m"]),
                             "settle_cycles": res["settle_cycles"]}
        print(f"  emulator {case.label()}: {res['metrics']}", file=sys.stderr, flush=True)
    return out


def switching(suite: dict, tmp: Path) -> dict:
    from generator.codegen import fwmodel, render as fw
    from generator.core import wire as pr
    from generator.core.cam import CamReference
    from sim.rig import Rig
    n, settle = 200, 20 * 200
    t0 = settle + 95
    t1 = t0 + 10 * n
    t_end = t1 + 10 * n
    w = fw.DEFAULT_CONFIG["switch_warmup_ticks"]
    m_per_count = fw.DEFAULT_CONFIG["encoder_m_per_count"]
    names = sorted(suite["controllers"])
    model = fwmodel.build_firmware_model(suite, names, CamReference().samples, suite_hash=suite["content_hash"])
    lib = fw.build_host_library(model, tmp / "switch")
    h = fw.HostFirmware(lib)
    h.command(pr.encode_set_controller(1, names.index("F")))
    events = {t0 - w: pr.encode_set_controller(2, names.index("A")),
              t1 - w: pr.encode_set_controller(3, names.index("F"))}
    rig = Rig(seed=0)
    master = (np.arange(t_end, dtype=np.int64) * 64 % 12800).astype(np.uint32)
    e, v = np.zeros(t_end), np.zeros(t_end)
    enc = 0
    for k in range(t_end):
        if k in events:
            h.command(events[k])
        h.set_inputs(enc, int(master[k]))
        v[k] = h.step()
        e[k] = h.signals()["e_m"]
        enc = int(round(rig.step(v[k]).encoder_m / m_per_count))
        if k % 256 == 255:
            h.read_tx()
    print(f"  switching F->A->F: max |e| {np.abs(e[settle:]).max():.6g} m", file=sys.stderr, flush=True)
    return {"F->A->F": {"error_sha256": sha(e), "v3m_sha256": sha(v), "max_abs_e_m": float(np.abs(e[settle:]).max())}}


def float32_case(suite: dict) -> dict:
    from sim.boards.pil import float32_host_case
    from sim.experiments.tracking import TrackingCase
    case = TrackingCase("F", 1.0)
    res = float32_host_case(suite, case)
    print(f"  float32 {case.label()}: {res['metrics']}", file=sys.stderr, flush=True)
    return {case.label(): {"metrics": res["metrics"], "settle_cycles": res["settle_cycles"]}}


def pil_case(suite: dict) -> dict:
    from sim.boards import pil
    from sim.experiments.tracking import TrackingCase
    why = pil.missing_tools()
    if why:
        return {"skipped": why}
    case = TrackingCase("F", 1.0, settle_cycles=10)
    res = pil.run_case_pil(suite, case, timeout_s=20.0)     # a loaded machine answers late
    print(f"  PIL {case.label()}: {res['metrics']}", file=sys.stderr, flush=True)
    return {case.label(): {"metrics": res["metrics"], "v_target_sha256": sha(res["v_target"]),
                           "error_sha256": sha(res["error_all_m"]), "ticks": res["ticks"]}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--suite", type=Path, default=ROOT / "build" / "fingerprint-suite.json")
    ap.add_argument("--compare", type=Path, help="a fingerprint JSON to compare with (exit 1 on a difference)")
    ap.add_argument("--no-pil", action="store_true")
    a = ap.parse_args(argv)
    import tempfile
    suite = suite_at(a.suite)
    doc = {"suite_hash": suite["content_hash"]}

    def save() -> None:                    # after every part: a late failure keeps the rest
        a.out.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    with tempfile.TemporaryDirectory() as tmp:
        for key, part in (("emulator", lambda: emulator_cases(suite)),
                          ("switching", lambda: switching(suite, Path(tmp))),
                          ("float32", lambda: float32_case(suite)),
                          ("pil", lambda: {"skipped": "--no-pil"} if a.no_pil else pil_case(suite))):
            doc[key] = part()
            save()
    print(f"wrote {a.out}", file=sys.stderr)
    if a.compare:
        old = json.loads(a.compare.read_text())
        bad = [k for k in doc if doc[k] != old.get(k)]
        if bad:
            print(f"differs from {a.compare}: {', '.join(bad)}", file=sys.stderr)
            return 1
        print(f"identical to {a.compare}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

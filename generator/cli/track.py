"""`hydracam track`: one cam-tracking run on the rig with one controller, Table III metrics."""
from __future__ import annotations

import argparse
import json

from generator.core.paper import SCALES as PAPER_SCALES
from generator.reference.controllers import BASELINE

from generator.core.errors import InputError

from .common import (add_inputs, master_profile, read_inputs, tracking_case, unstable_label, warn_cam,
                     warn_saturation, whole_ticks)

def register(sub) -> None:
    t = sub.add_parser("track", help="one cam-tracking run on the rig, Table III metrics",
                       description="Track the cam with one controller of the suite and print the paper's "
                                   "metrics (max, RMS, cycle-to-cycle error, um).")
    add_inputs(t)
    t.add_argument("--controller", required=True, help=f"A-F, or {BASELINE} for the pure repetitive baseline")
    t.add_argument("--scale", type=float, default=1.0, help=f"cam scale in (0, 1]; the paper uses {PAPER_SCALES}")
    t.add_argument("--plugins", default="fb,rc,ff", help="fb, plus rc (repetitive) and/or ff (ZPETC)")
    t.add_argument("--engine", choices=("python", "c"), default="python",
                   help="python reference loop, or the generated C through the emulator")
    t.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    t.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.experiments.table3 import METRIC_KEYS, run_one

    suite, params, cam = read_inputs(args)
    case = tracking_case(args, suite, "--controller is required")
    master = master_profile(args, suite)
    if not whole_ticks(master):
        if args.engine != "c":
            raise InputError(f"--engine python runs revolutions of a whole number of ticks only (120000 / rpm an integer); "
                             f"use --engine c for {master.label()}")
        if case.controller == BASELINE:
            raise InputError(f"the baseline {BASELINE} runs on the Python engine: give a whole-tick --rpm")
    from generator.codegen.fwmodel import speed_range
    warn_cam(cam, master.speed_bounds(master.t0_s + master.duration_s + 1.0)[1], case.scale, params,
             rpm_max=speed_range(suite)[1])
    if whole_ticks(master):
        res = run_one(suite, case, params, cam, args.engine)
    else:
        from sim.boards.emulator import run_master_case_c
        res = run_master_case_c(suite, case, master, params, cam)
    warn_saturation(res, case.label())
    if res["unstable"]:
        if args.json:
            print(json.dumps({"unstable": True, "reason": res["reason"],
                              "saturation": res.get("saturation")}))
        else:
            print(f"{case.label()}: {unstable_label(res['reason'])}")
        return 1
    m = res["metrics"]
    if args.json:
        print(json.dumps({**{k: round(float(m[k]), 4) for k in METRIC_KEYS},
                          "saturation": res.get("saturation")}))
    else:
        print(f"{case.label()}: max {m['max_um']:.1f} ({m['max_std_um']:.1f}) um, "
              f"RMS {m['rms_um']:.2f} ({m['rms_std_um']:.2f}) um, "
              f"cycle-to-cycle {m['c2c_um']:.2f} ({m['c2c_std_um']:.2f}) um"
              f"{_settled_note(res)}")
    return 0


def _settled_note(res: dict) -> str:
    """', recorded after N settling cycles' and whether the steady-state rule was met."""
    n = res.get("settle_cycles")
    if n is None:
        return ""
    steady = res.get("steady")
    tag = "" if steady is None else (" (steady state)" if steady else " (NOT steady: limit reached)")
    return f", recorded after {n} settling cycles{tag}"

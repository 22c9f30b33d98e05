"""Master-ripple figures of docs/camming.md "A speed-aware correction under ripple" (issue 29):
F x1 on the float32 build (engine c-f32) under a +-2 % ripple at 1, 2 and 5 Hz around 600 r/min,
the 50-revolution mean RMS after settling, with the firmware configuration's keys overridden.

    HYDRACAM_CACHE=build/cache nice -n 10 .venv/bin/python tools/ripple_eval.py SUITE.json \\
        [--seed 1] [--rig sim/rigs/valve38.toml] [--set rc_speed_quad=0 --set rc_speed_tau_q_s=0.02] \\
        [--master ripple:600:0.02:2 --master 540]

Prints one line per master profile: its RMS mean and standard error, max, and the ratio to the
steady 600 r/min figure of the same seed, rig and configuration.  The overrides enter the
emulator's configuration, so the store keys each build apart.  A few seconds a profile.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite")
    ap.add_argument("--seed", type=int, default=0, help="rig noise seed")
    ap.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    ap.add_argument("--settle", type=int, default=None,
                    help="settle this many revolutions before the 50 recorded (default: the steady-state rule, "
                         "sim.steady, which under ripple can stop on the speed memories' learning tail)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="firmware configuration override (generator.codegen.render.DEFAULT_CONFIG key)")
    ap.add_argument("--master", action="append", default=[], help="master profiles (default: ripple 1, 2, 5 Hz)")
    a = ap.parse_args(argv)
    from generator.codegen.overrides import parse_overrides
    from generator.core.errors import InputError
    from generator.core.master import parse_master
    from generator.core.suitefile import load_suite
    from sim.boards import emulator as em
    from sim.experiments.tracking import TrackingCase
    from sim.rigparams import load_rig
    try:
        over = parse_overrides(a.set)
    except InputError as exc:
        raise SystemExit(f"ripple_eval: --set {exc}") from None
    suite = load_suite(a.suite)
    rig = load_rig(a.rig) if a.rig else None
    specs = a.master or [f"ripple:600:0.02:{hz}" for hz in (1, 2, 5)]
    steady = None
    for spec in ["600", *specs]:
        with em.config_overrides(over):
            r = em.run_master_case_c(suite, TrackingCase("F", 1.0, long_cycles=50, seed=a.seed, settle_cycles=a.settle),
                                     parse_master(spec), rig, target="generic-f32")
        if r["reason"]:
            print(f"{spec}: {r['reason']}", flush=True)
            continue
        lg = r["long"]
        if steady is None:
            steady = lg["rms_um_mean"]
        print(f"{spec}: RMS {lg['rms_um_mean']:.3f} +- {lg['rms_um_se']:.3f} um, max {lg['max_um_mean']:.2f} um, "
              f"{lg['rms_um_mean'] / steady:.3f}x steady", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The relearn schedule's figures on the 300 -> 600 r/min ramp (docs/camming.md "The relearn
schedule"): for each relearn_revs R and relearn_speed_rel, per rig noise seed, the peak RMS a
revolution through the ramp and the mean RMS of revolutions 15-20 after it over the seed's own
50-revolution steady mean at 600 r/min (sim.experiments.camming.ramp_settling), on the c-f32 build.

    HYDRACAM_CACHE=build/cache nice -n 10 .venv/bin/python tools/relearn_sweep.py SUITE.json \\
        --revs 10 20 30 --rel 0.03 0.05 --seeds 0 1 2

The schedule's numbers enter the emulator's configuration (so the store keys each build apart).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def ramp(suite: dict, seed: int, revs: int, rel: float, after: int = 0, over: dict | None = None,
         rig=None) -> list[float]:
    from generator.core.master import parse_master
    from sim.boards import emulator as em
    from sim.experiments.camming import RAMP, RAMP_REVS, TARGETS
    from sim.experiments.tracking import TrackingCase
    from sim.rigparams import load_rig
    with em.config_overrides({"relearn_revs": revs, "relearn_speed_rel": rel, **(over or {})}):
        run = em.MasterRun(suite, TrackingCase("F", 1.0, seed=seed), parse_master(RAMP), load_rig(rig),
                           target=TARGETS["c-f32"])
        out = []
        for _ in range(int(sum(RAMP_REVS[:2])) + max(int(RAMP_REVS[2]), after)):
            e, why = run.run_revs(1)
            if why:
                raise SystemExit(f"revs {revs}, rel {rel:g}, seed {seed}: {why}")
            out.append(float(np.sqrt(np.mean(e ** 2)) * 1e6))
        return out


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    from generator.core.master import parse_master
    from generator.core.suitefile import load_suite
    from sim.experiments.camming import RAMP, ramp_settling, speed_sweep
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--revs", type=int, nargs="+", default=[20])
    ap.add_argument("--rel", type=float, nargs="+", default=[0.05])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--after", type=int, default=0,
                    help="run this many revolutions after the ramp (default the report's 25) and print the mean RMS "
                         "of each 5-revolution block after it over the steady mean")
    ap.add_argument("--rig", type=Path, help="a rig TOML to run the suite on (default: the default rig)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="another firmware configuration override (a render.DEFAULT_CONFIG key), e.g. rc_speed=0")
    a = ap.parse_args(argv)
    from generator.codegen.overrides import parse_overrides
    from generator.core.errors import InputError
    try:
        over = parse_overrides(a.set)
    except InputError as exc:
        raise SystemExit(f"relearn_sweep: --set {exc}") from None
    suite = load_suite(a.suite)
    prof = parse_master(RAMP)
    start = float(prof.rev(np.array([prof.t0_s]))[0])
    end = float(prof.rev(np.array([prof.t0_s + prof.duration_s]))[0])
    steady = {s: speed_sweep(a.suite, (600,), (1.0,), engine="c-f32", seed=s, show_progress=False, jobs=1,
                         rig=a.rig)[0]
              ["long"]["rms_um_mean"] for s in a.seeds}
    print("| R | rel | seed | steady um | peak um | ratio 15-20 |")
    print("|---|---|---|---|---|---|")
    for revs in a.revs:
        for rel in a.rel:
            for s in a.seeds:
                doc = {"rms_um": ramp(suite, s, revs, rel, a.after, over, a.rig), "ramp_start_rev": start, "ramp_end_rev": end}
                r = ramp_settling(doc, steady[s])
                print(f"| {revs} | {rel:g} | {s} | {steady[s]:.3f} | {r['through_max_rms_um']:.2f} | "
                      f"{r['ratio_to_steady']:.3f} |", flush=True)
                if a.after:
                    blocks = [ramp_settling(doc, steady[s], after=(b, b + 5))["ratio_to_steady"]
                              for b in range(0, a.after - 4, 5)]
                    print("  blocks of 5 revolutions after the ramp (ratio to steady): "
                          + " ".join(f"{b * 5}-{b * 5 + 5}: {x:.3f}" for b, x in enumerate(blocks)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

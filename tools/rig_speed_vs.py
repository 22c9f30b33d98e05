"""The bench's `rig model` call on this tree and on a reference commit, timed alternately on this
machine (issue 28 item 3: "at least 3x faster, same machine, same call").

A recorded bench from another day may come from another CPU (machines of this kind are not all
the same), so a speed-up is only meaningful against the reference built and timed here, now.
The reference commit is checked out into a temporary git worktree (its own store, so its C is
built from its own sources), and each side runs in its own process:

    .venv/bin/python tools/rig_speed_vs.py --ref a23f594 [--rounds 4] [--repeats 5]

Per round it times the reference's default rig, this tree's default rig (integrator scheme 1)
and this tree's default rig with scheme 2 (RK4, 3 continuous sub-steps), each 10 simulated
seconds of the bench's 1 mm, 10 Hz sine, best of --repeats after one warm-up run; it prints
each side's simulated seconds per wall second (median over rounds) and the ratios. The machine's
load average is printed beside them: a shared machine slows both sides, but not equally.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIM_SECONDS = 10.0

# The timed call, exactly bench_rig's (generator/cli/bench.py), as a script each side runs.
PROBE = r"""
import json, sys, time
import numpy as np
from sim.rig import Rig
if sys.argv[1] == "scheme2":
    from sim.rigparams import load_rig
    rig = Rig(load_rig().with_values(integrator_scheme=2.0, integrator_substeps=3.0), seed=0)
else:
    rig = Rig(seed=0)
n = int(%(sim)r / rig.dt)
u = 1e-3 * np.sin(2 * np.pi * 10.0 * rig.dt * np.arange(n))
rig.reset(0)
rig.run(u)
best = float("inf")
for _ in range(int(sys.argv[2])):
    rig.reset(0)
    t0 = time.perf_counter()
    rig.run(u)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({"speed": %(sim)r / best}))
""" % {"sim": SIM_SECONDS}


def _run(tree: Path, cache: Path, mode: str, repeats: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), HYDRACAM_CACHE=str(cache))
    proc = subprocess.run([sys.executable, "-c", PROBE, mode, str(repeats)], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"rig_speed_vs: the {mode} run in {tree} failed: "
                         + (proc.stderr.strip().splitlines() or ["no output"])[-1])
    return json.loads(proc.stdout.strip().splitlines()[-1])["speed"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", required=True, help="the reference commit (e.g. a23f594)")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.repeats < 1:
        print("rig_speed_vs: --rounds and --repeats must be at least 1", file=sys.stderr)
        return 2
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", args.ref + "^{commit}"],
                         capture_output=True, text=True)
    if rev.returncode != 0:
        print(f"rig_speed_vs: {args.ref} is not a commit of {ROOT}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="rig-speed-") as tmp:
        ref_tree = Path(tmp) / "ref"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(ref_tree),
                        rev.stdout.strip()], check=True, capture_output=True)
        try:
            rows = {"ref": [], "scheme1": [], "scheme2": []}
            load0 = os.getloadavg()
            for i in range(args.rounds):
                rows["ref"].append(_run(ref_tree, Path(tmp) / "ref-cache", "default", args.repeats))
                rows["scheme1"].append(_run(ROOT, Path(tmp) / "cache", "default", args.repeats))
                rows["scheme2"].append(_run(ROOT, Path(tmp) / "cache", "scheme2", args.repeats))
                print(f"round {i + 1}/{args.rounds}: " + ", ".join(f"{k} {v[-1]:.1f}" for k, v in rows.items()),
                      flush=True)
            load1 = os.getloadavg()
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(ref_tree)],
                           capture_output=True)
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"simulated s / wall s (median of {args.rounds} rounds, best of {args.repeats} each): "
          f"{args.ref} {med['ref']:.1f}, this tree scheme 1 {med['scheme1']:.1f}, scheme 2 {med['scheme2']:.1f}")
    print(f"scheme 2 / {args.ref}: {med['scheme2'] / med['ref']:.2f}x; scheme 1 / {args.ref}: "
          f"{med['scheme1'] / med['ref']:.2f}x; load average {load0[0]:.2f} -> {load1[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The bench's `rig model` call on this tree and on a reference commit, timed alternately on this
machine (issue 28 item 3: "at least 3x faster, same machine, same call"); `make bench` has the
same figure as its row "rig model: scheme 2 speed-up over a23f594's build".

A recorded bench from another day may come from another CPU (machines of this kind are not all
the same), so a speed-up is only meaningful against the reference built and timed here, now.
The reference commit is checked out into a temporary git worktree (its own store, so its C is
built from its own sources), and each side runs in its own process
(generator.cli.bench.rig_speed_against):

    .venv/bin/python tools/rig_speed_vs.py --ref a23f594 [--rounds 4] [--repeats 5]

Per round it times the reference's default rig, this tree's default rig (integrator scheme 1)
and this tree's default rig with scheme 2 (RK4, 3 continuous sub-steps), each 10 simulated
seconds of the bench's 1 mm, 10 Hz sine, best of --repeats after one warm-up run; it prints
each side's simulated seconds per wall second (median over rounds) and the ratios, with the
machine's load average: a shared machine slows both sides, but not equally.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from generator.cli.bench import REFERENCE_COMMIT, rig_speed_against  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", default=REFERENCE_COMMIT, help=f"the reference commit (default {REFERENCE_COMMIT})")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.repeats < 1:
        print("rig_speed_vs: --rounds and --repeats must be at least 1", file=sys.stderr)
        return 2
    load0 = os.getloadavg()

    def progress(i, n, rows):
        print(f"round {i}/{n}: " + ", ".join(f"{k} {v[-1]:.1f}" for k, v in rows.items()), flush=True)

    try:
        rows = rig_speed_against(args.ref, args.rounds, args.repeats, progress=progress)
    except RuntimeError as exc:
        print(f"rig_speed_vs: {exc}", file=sys.stderr)
        return 2
    load1 = os.getloadavg()
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"simulated s / wall s (median of {args.rounds} rounds, best of {args.repeats} each): "
          f"{args.ref} {med['ref']:.1f}, this tree scheme 1 {med['scheme1']:.1f}, scheme 2 {med['scheme2']:.1f}")
    print(f"scheme 2 / {args.ref}: {med['scheme2'] / med['ref']:.2f}x; scheme 1 / {args.ref}: "
          f"{med['scheme1'] / med['ref']:.2f}x; load average {load0[0]:.2f} -> {load1[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where the error under master ripple sits (docs/camming.md "A speed-aware correction under
ripple", issue 29): F x1 on the float32 build (engine c-f32), a fixed number of revolutions of
`--master` (a ripple R:FRAC:HZ), the RMS a revolution in blocks (is it still learning?) and the
spectrum of the per-tick error split by the ripple's sidebands: the error of block b is FFT'd over
a whole number of revolutions and ripple periods, and each line at f = h f0 + j f_r is filed
under |j| (j = 0: periodic in the master's angle; |j| = 1: linear in the speed's deviation, what
m1 and m2 can represent; |j| >= 2: its square and higher) or under "off" (not on the ripple's grid:
sensor noise, the pump's 225 Hz and its sidebands).

    HYDRACAM_CACHE=build/cache nice -n 10 .venv/bin/python tools/ripple_spectrum.py SUITE.json \\
        --master ripple:600:0.02:2 --seed 1 --revs 300 --block 40 [--set rc_speed=0 --set rc_speed_quad=0] \\
        [--rig sim/rigs/valve38.toml] [--lines 8]

Prints, per block of --block revolutions: the RMS, and the RMS of each class (their squares add
up to the block's mean square), and for the last block the largest lines.  A few seconds.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def classify(e_rev: np.ndarray, m: int, ratio: float, tol: float = 1e-6):
    """Mean square of e_rev (a whole number of revolutions on m angle points each) by class: the
    spectrum over the master's angle, each order o = h + j ratio (ratio = f_r / f0) filed under
    |j|, the rest "off".  Each on-grid line also carries the sensor noise of its bin: "floor" is
    the part of the on-grid classes that the off-grid bins within one order predict (so the class
    minus its share of the floor is the line's own).  Returns (classes, lines (order, um-amplitude
    in m, class))."""
    n = e_rev.size
    p = np.abs(np.fft.rfft(e_rev) / n) ** 2
    p[1:] *= 2.0                                    # one-sided: the classes add up to mean(e^2)
    if n % 2 == 0:
        p[-1] /= 2.0
    order = np.arange(p.size) * m / n
    jmax = int(math.floor(1.0 / ratio / 2 + 1e-9))
    if abs(1.0 / ratio / 2 - jmax) < 1e-9:
        jmax -= 1 if jmax > 1 else 0                # j and 1/ratio - j are the same line: keep the lower
    cls = np.empty(p.size, dtype=object)
    for i, o in enumerate(order):
        h = round(o)
        j = (o - h) / ratio
        cls[i] = (f"|j|={min(abs(round(j)), 3)}" if abs(j - round(j)) < tol and abs(round(j)) <= max(jmax, 1)
                  else "off")
    cls = np.array([c.replace("|j|=3", "|j|>=3") for c in cls], dtype=object)
    out = {c: float(p[cls == c].sum()) for c in set(cls)}
    off = cls == "off"
    csum = np.concatenate([[0.0], np.cumsum(np.where(off, p, 0.0))])
    cnt = np.concatenate([[0], np.cumsum(off)])
    w = int(round(n / m))                           # bins an order
    lo = np.clip(np.arange(p.size) - w, 0, p.size)
    hi = np.clip(np.arange(p.size) + w + 1, 0, p.size)
    floor = (csum[hi] - csum[lo]) / np.maximum(cnt[hi] - cnt[lo], 1)
    out["floor"] = float(floor[~off].sum())
    lines = sorted(zip(order, np.sqrt(2 * p), cls), key=lambda x: -x[1])
    return out, lines


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite")
    ap.add_argument("--master", default="ripple:600:0.02:2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--revs", type=int, default=300)
    ap.add_argument("--block", type=int, default=40, help="revolutions a block (a whole number of ripple periods)")
    ap.add_argument("--rig")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--lines", type=int, default=8)
    ap.add_argument("--fr", type=float, help="with a constant --master: the ripple frequency whose grid to use")
    ap.add_argument("--band", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                    help="also the RMS of each class within LO-HI Hz")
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
        raise SystemExit(f"ripple_spectrum: --set {exc}") from None
    prof = parse_master(a.master)
    parts = a.master.split(":")
    if parts[0] == "ripple":
        rpm, fr = float(parts[1]), float(parts[3])
    elif len(parts) == 1 and a.fr:
        rpm, fr = float(parts[0]), a.fr             # a constant speed, split on the grid of a ripple at --fr
    else:
        raise SystemExit("ripple_spectrum: --master must be a ripple:R:FRAC:HZ (or a constant R/MIN with --fr HZ)")
    f0 = rpm / 60.0
    with em.config_overrides(over):           # the library is built (with them) in MasterRun
        run = em.MasterRun(load_suite(a.suite), TrackingCase("F", 1.0, seed=a.seed), prof,
                           load_rig(a.rig) if a.rig else None, target="generic-f32")
    _, why = run.run_revs(a.revs)
    if why:
        raise SystemExit(f"ripple_spectrum: {why}")
    e, rev = run.error_and_angle()
    m = 400                                         # angle points a revolution (about 2 a tick)
    ratio = fr / f0
    if abs(a.block * ratio - round(a.block * ratio)) > 1e-9:
        raise SystemExit(f"ripple_spectrum: {a.block} revolutions are not a whole number of ripple periods")
    grid = np.arange(0.0, math.floor(rev[-1]), 1.0 / m)
    e_rev = np.interp(grid, rev, e)
    print(f"{a.master}, seed {a.seed}, {over or 'shipped'}: RMS um by block of {a.block} revolutions, the "
          f"spectrum over the master's angle (orders h + j {ratio:g}; floor: the noise the on-grid bins carry)")
    cols = ["|j|=0", "|j|=1", "|j|=2", "|j|>=3", "off", "floor"]
    print("| revs | RMS | " + " | ".join(cols) + " |" + (f" {a.band[0]:g}-{a.band[1]:g} Hz |j|=0/1/2/off |" if a.band else ""))
    print("|---|---|" + "---|" * len(cols) + ("---|" if a.band else ""))
    lines = []
    nb = a.block * m
    for b0 in range(grid.size // nb):
        seg = e_rev[b0 * nb:(b0 + 1) * nb]
        cl, lines = classify(seg, m, ratio)
        row = [f"{b0 * a.block}-{(b0 + 1) * a.block}", f"{math.sqrt(np.mean(seg ** 2)) * 1e6:.2f}"]
        row += [f"{math.sqrt(cl.get(c, 0.0)) * 1e6:.2f}" for c in cols]
        if a.band:
            inb = [x for x in lines if a.band[0] <= x[0] * f0 <= a.band[1]]
            row.append("/".join(f"{math.sqrt(sum(x[1] ** 2 / 2 for x in inb if x[2] == c)) * 1e6:.2f}"
                                for c in ("|j|=0", "|j|=1", "|j|=2", "off")))
        print("| " + " | ".join(row) + " |", flush=True)
    print("largest lines of the last block (order, Hz at f0, um amplitude, class): "
          + ", ".join(f"{o:.3f} {o * f0:.1f} {amp * 1e6:.2f} {c}" for o, amp, c in lines[:a.lines]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

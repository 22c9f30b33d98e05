"""`hydracam calibrate`: fit the rig model's physical parameters to a measured FRF family.

    hydracam calibrate --frf FILE [--rig START.toml] [--free NAMES|auto] [--scheduler ADDR]
                       [--workers N] [--starts N] [--seed N] [--out RIG.toml]

Prints each fitted parameter's estimate and standard error, the groups the data cannot separate,
and the residual per amplitude against the file's standard error; writes a rig TOML that every
command's --rig accepts (sim.experiments.calibrate).
"""
from __future__ import annotations

import argparse
import hashlib
from datetime import datetime, timezone
from pathlib import Path

from generator.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="fit the rig model's physical parameters to a measured FRF family",
                       description="Bounded least squares (log coordinates, seeded multi-start on Dask) of the "
                                   "rig model's parameters to every amplitude of an FRF file.")
    p.add_argument("--frf", required=True, help="measured FRF family (.csv with std_err, or .uff)")
    p.add_argument("--rig", help="start rig TOML (default: the embedded default rig)")
    p.add_argument("--free", default="auto", help="comma-separated parameters (section.key) or auto")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: all cores)")
    p.add_argument("--starts", type=int, default=2, help="multi-start count (start 0 is the start rig)")
    p.add_argument("--max-nfev", type=int, default=40, help="model evaluations per start, at most")
    p.add_argument("--seed", type=int, default=0, help="seed of the multi-start")
    p.add_argument("--out", default="build/rig-calibrated.toml")
    p.set_defaults(func=run)


def read_frf(path: Path):
    from generator.core.uff import read_frf as read_any
    if not path.exists():
        raise InputError(f"{path}: no such FRF file")
    frf = read_any(path)
    if frf.freqs_hz.size < 8:
        raise InputError(f"{path}: needs >= 8 frequency points, found {frf.freqs_hz.size}")
    return frf


def run(args: argparse.Namespace) -> int:
    from generator.core.progress import Progress
    from sim.experiments.calibrate import (CalibrationInputError, calibrate, identifiable, parse_free, rig_toml,
                               write_atomic)
    from sim.rigparams import load_rig
    path = Path(args.frf)
    frf = read_frf(path)
    start = load_rig(args.rig)
    try:
        names = parse_free(args.free, start)
    except CalibrationInputError as exc:
        raise InputError(str(exc)) from None
    if args.starts < 1 or args.max_nfev < 2 or (args.workers is not None and args.workers < 1):
        raise InputError("--starts and --workers must be >= 1, --max-nfev >= 2")
    digest = "sha256 " + hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    print(f"calibrate: {path} ({digest}): {frf.amplitudes_mm.size} amplitudes x {frf.freqs_hz.size} "
          f"frequencies; start rig '{start.name}' {start.digest()}; free {', '.join(names)}; "
          f"{args.starts} start(s), seed {args.seed}", flush=True)
    prog = Progress("calibrate", args.starts, eta=True)
    cal = calibrate(frf, start, names, n_starts=args.starts, seed=args.seed, scheduler=args.scheduler,
                    workers=args.workers, max_nfev=args.max_nfev, progress=prog)
    prog.finish(f"(best cost {cal.runs[0]['cost']:.4g}, {sum(r['nfev'] for r in cal.runs)} fits' evaluations)")
    free_ok = set(identifiable(cal))
    print(f"{'parameter':<28} {'start':>12} {'estimate':>12} {'+- SE':>10}  note")
    for k in names:
        note = "" if k in free_ok else "not separable (see groups)"
        print(f"{k:<28} {start.values[k]:12.5g} {cal.estimate[k]:12.5g} {cal.se[k]:10.2g}  {note}")
    for g in cal.groups:
        what = g.get("combination") or " / ".join(f"{k}^{c:+.2f}" for k, c in g["direction"].items())
        print(f"group the data cannot separate: {', '.join(g['members'])} (singular value ratio "
              f"{g['singular_ratio']:.1e}); determined: {what}")
    print(f"reduced chi-square {cal.chi2_red:.3g} (1 = residuals at the file's standard error)")
    for row in cal.per_amplitude:
        print(f"  {row['amplitude_mm']:4g} mm: residual rms {row['rms_over_se']:.2f} SE, "
              f"largest below 200 Hz {row['max_db']:.3f} dB / {row['max_deg']:.2f} deg")
    date = datetime.now(timezone.utc).date().isoformat()
    text = rig_toml(cal, path.name, digest, date)
    out = Path(args.out)
    write_atomic(out, text)
    load_rig(out)                      # what it wrote is a rig every command accepts
    print(f"wrote {out}")
    return 0

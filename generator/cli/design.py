"""`hydracam design`: FRF file -> suite A-F (Table I printed, JSON written, optional plots)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from generator.core.errors import InputError
from generator.core.frf import read_csv

from generator.core.suitefile import write_suite
from generator.design.suite import build_suite


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("design", help="robust-performance design of controllers A-F from FRF data")
    p.add_argument("--frf", action="append", default=[],
                   help="FRF CSV (amplitude_mm,frequency_hz,real,imag); give it once per operating condition "
                        "(`hydracam measure --condition`) and every range covers every response at every "
                        "condition in M(w) and W_r (the file's name labels its condition)")
    p.add_argument("--bands", default=None,
                   help="band spec TOML (schema hydracam-bands/1, examples/bands-drift.toml): one set of "
                        "controllers per band of oil temperature and tool mass, each designed from its own "
                        "FRF files; writes a banded suite (schema hydracam-suite/2). Instead of --frf")
    p.add_argument("--out", default="build/suite.json", help="suite JSON to write")
    p.add_argument("--plots", default=None, help="directory for PNG figures (Figs. 2-4, sensitivity)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fit's multi-start")
    p.set_defaults(func=run)
    return p


def read_one(path: Path):
    if path.suffix.lower() != ".csv":
        raise InputError(f"{path}: expected an FRF .csv file")
    frf = read_csv(path)
    if frf.freqs_hz.size < 16:
        raise InputError(f"{path}: needs >= 16 frequency points, found {frf.freqs_hz.size}")
    from generator.design.ranges import RANGES
    missing = sorted({a for r in RANGES.values() for a in r} - set(np.round(frf.amplitudes_mm, 9)))
    if missing:
        raise InputError(f"{path}: no response at {', '.join(f'{a:g}' for a in missing)} mm "
                         f"(ranges A-F need 0.5, 1, 2, 3, 4, 5 mm)")
    return frf


def run(args) -> int:
    from generator.core.frf import family
    if args.bands:
        return run_bands(args)
    if not args.frf:
        raise InputError("design: give --frf FILE (once per operating condition) or --bands SPEC")
    paths = [Path(p) for p in args.frf]
    if len({p.stem for p in paths}) != len(paths):
        raise InputError("--frf: two files with the same name; the name labels each file's operating condition")
    frf = family([read_one(p) for p in paths], [p.stem for p in paths])
    doc = build_suite(frf)
    doc = write_suite(doc, args.out)
    from generator.reporting.tables import table_i
    print(table_i(doc))
    print(f"design time {doc['timing']['design_time_s']:.1f} s; suite written to {args.out}")
    if args.plots:
        from generator.reporting.figures import write_plots
        write_plots(frf, doc, Path(args.plots))
        print(f"plots written to {args.plots}")
    return 0


def run_bands(args) -> int:
    from generator.design.bands import build_banded_suite, load_band_spec
    if args.frf:
        raise InputError("design: --bands takes each band's FRF files from the band spec; give no --frf")
    spec = load_band_spec(args.bands)
    doc = write_suite(build_banded_suite(spec, read_one, seed=args.seed), args.out)
    for b in doc["bands"]:
        f = doc["controllers"][b["controllers"][spec["ranges"][-1]]]
        rng = ", ".join(f"{k} {lo:g}-{hi:g}" for k, (lo, hi) in b["ranges"].items())
        brk = ", ".join(f"{r} 1/tau {doc['controllers'][k]['break_frequency_rad_s']:.4g} rad/s"
                        for r, k in sorted(b["controllers"].items()))
        print(f"band {b['name']} ({rng}): {brk}; {spec['ranges'][-1]} repetitive Q "
              f"{f['plugins']['rc'].get('q_name', '')}")
    print(f"{len(doc['bands'])} bands x {len(spec['ranges'])} ranges; banded suite written to {args.out}")
    return 0

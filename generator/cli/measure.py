"""`hydracam measure`: swept-sine frequency responses of the rig at several drive amplitudes."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sim.analyzer import DEFAULT_AMPLITUDES_MM, SweepSettings
from generator.core.errors import InputError
from generator.core.frf import write_csv
from sim.measure import bandwidth_hz, measure_rig
from sim.rigparams import load_rig


def parse_amplitudes(text: str) -> list[float]:
    try:
        amps = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError(f"--amplitudes-mm: expected numbers separated by commas, found {text!r}") from None
    if len(amps) < 2 or len(set(amps)) != len(amps):
        raise InputError("--amplitudes-mm: give two or more distinct amplitudes")
    if any(not 0.01 <= a <= 20.0 for a in amps):
        raise InputError("--amplitudes-mm: each amplitude must lie in 0.01..20 mm")
    return amps


def register(sub) -> None:
    p = sub.add_parser("measure", help="swept-sine frequency responses of the rig (paper Fig. 2)",
                       description="Measure x_amLVDT / v_3m by swept sine at several drive amplitudes.")
    p.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    p.add_argument("--amplitudes-mm", default=",".join(f"{a:g}" for a in DEFAULT_AMPLITUDES_MM))
    p.add_argument("--out", default="build/frf.csv", help="output file: .csv, or .uff for UFF 58")
    p.add_argument("--n-freq", type=int, default=SweepSettings.n_freq, help="log-spaced frequencies, >= 60")
    p.add_argument("--condition", default="",
                   help="operating condition the sweeps are taken at, e.g. oil_temp_c=60,mass_kg=8.1,p_supply_pa=17e6 "
                        "(sim/conditions.py; default the rig file's reference condition)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all cores)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim import conditions
    params = load_rig(args.rig)
    cond = conditions.parse(args.condition)
    params = conditions.apply(params, cond)
    amps = parse_amplitudes(args.amplitudes_mm)
    if args.n_freq < 60:
        raise InputError("--n-freq: at least 60 frequencies (1-500 Hz) are required")
    settings = SweepSettings(n_freq=args.n_freq)
    frf = measure_rig(params, amps, settings, seed=args.seed, jobs=args.jobs)
    out = Path(args.out)
    if out.suffix.lower() in (".uff", ".unv"):
        from generator.core.uff import write_uff
        write_uff(frf, out)
    else:
        write_csv(frf, out)
    print(f"wrote {out}: {len(amps)} amplitudes x {frf.freqs_hz.size} frequencies "
          f"({frf.freqs_hz[0]:g}-{frf.freqs_hz[-1]:g} Hz), rig '{params.name}' {params.digest()}"
          + (f", condition {conditions.label(cond)}" if cond else ""))
    mag = 20 * np.log10(np.abs(frf.response))
    for i, a in enumerate(frf.amplitudes_mm):
        bw = bandwidth_hz(frf.freqs_hz, frf.response[i])
        print(f"  {a:4g} mm: |H(1 Hz)| = {abs(frf.response[i, 0]):.3f}, peak {mag[i].max():+.2f} dB, "
              f"-3 dB bandwidth {bw:.1f} Hz")
    return 0

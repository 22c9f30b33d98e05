"""Where the pump's supply ripple reaches the tracking error (docs/camming.md, "How the pump
reaches the error"): F x1 on the float32 build at one master speed, on the default rig and on the
same rig with its pump ripple set to 0 (same noise seed); the spectrum of the difference over four
revolutions, by its offset from the master's harmonics (0, 1/4, 1/2, 3/4 of f0), and its largest
lines.

    nice .venv/bin/python tools/pump_sidebands.py --suite build/demo/suite.json [--rpm 400]
"""
from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", required=True)
    ap.add_argument("--rpm", type=float, default=400.0, help="a speed of a whole number of ticks a revolution")
    a = ap.parse_args()
    from generator.core.suitefile import load_suite
    from sim.boards.emulator import run_case_c
    from sim.experiments.tracking import TrackingCase
    from sim.rigparams import load_rig

    suite, rig = load_suite(a.suite), load_rig()
    n = 120000.0 / a.rpm
    if abs(n - round(n)) > 1e-9:
        raise SystemExit(f"--rpm {a.rpm:g}: not a whole number of ticks a revolution")
    n = int(round(n))
    err = {}
    for name, params in (("pump", rig), ("no pump", rig.with_values(hydraulics_ripple_rel=0.0))):
        r = run_case_c(suite, TrackingCase("F", 1.0, settle_cycles=60, rpm=a.rpm), params, target="generic-f32")
        err[name] = np.asarray(r["error_m"])[:4 * n]
        print(f"{name}: RMS {r['metrics']['rms_um']:.2f} um (five revolutions)")
    m = 4 * n
    f = np.fft.rfftfreq(m, 0.5e-3)
    frac = (np.arange(f.size) % 4) / 4                     # bin k is (k / 4) f0
    for name, e in (*err.items(), ("difference", err["pump"] - err["no pump"])):
        amp = np.abs(np.fft.rfft(e)) / m * 2 * 1e6
        by = {q: float(np.sqrt(np.sum(amp[frac == q] ** 2) / 2)) for q in (0, 0.25, 0.5, 0.75)}
        top = np.argsort(amp)[::-1][:6]
        print(f"{name}: RMS {np.sqrt(np.mean(e ** 2)) * 1e6:.2f} um; at offset " +
              ", ".join(f"{q:g} f0 {v:.2f}" for q, v in by.items()) + " um; largest lines " +
              ", ".join(f"{f[i]:.1f} Hz {amp[i]:.2f}" for i in top) + " um")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Re-run rigs of a banded verify campaign to find what sets their error (issue 25, docs/robust.md
"Margin on the principal criterion").

    PYTHONPATH=. python tools/band_probe.py SUITE RESULTS.parquet [--worst N] [--cases I,J]
        [--controller F] [--scale 1] [--k-r 0.25]

For each chosen rig (the N with the largest cycle-to-cycle error of that controller and scale, or
the listed case indices), with its band's controller on the generic-f32 build: the campaign's
noise seed and seeds 1 and 2; without the repetitive memory; without the pump ripple; without the
LVDT noise; and, with --k-r, the band's memory at that learning gain (M scales with k_r, Q kept:
the memory's gain at the half-integer harmonics, 2 / (2 - k_r), is what it changes).  One JSON
line per run.  Diagnostic only: the rig edits (ripple 0, noise 0) are not a rig anyone has.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys

import numpy as np
import pyarrow.parquet as pq

from generator.core.suitefile import band_of, band_suite, bands, load_suite
from sim.conditions import condition_model, sensed
from sim.boards.emulator import run_case_c
from sim.rigparams import load_rig
from sim.experiments.tracking import TrackingCase

KEYS = ("hydraulics_p_supply", "hydraulics_beta", "actuator_mass", "actuator_b_viscous")
FULL = ("fb", "rc", "ff")


def with_k_r(suite: dict, k_r: float) -> dict:
    """The one-band suite with every controller's repetitive memory at learning gain k_r."""
    out = copy.deepcopy(suite)
    for entry in out["controllers"].values():
        rc = entry["plugins"]["rc"]
        rc["m_taps"] = (np.asarray(rc["m_taps"], float) * (k_r / rc["k_r"])).tolist()
        rc["k_r"] = float(k_r)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite")
    ap.add_argument("results")
    ap.add_argument("--worst", type=int, default=5)
    ap.add_argument("--cases", default="")
    ap.add_argument("--controller", default="F")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--k-r", type=float, default=None)
    a = ap.parse_args(argv)
    if a.k_r is not None and not 0 < a.k_r < 2:
        print("band_probe: --k-r must be in (0, 2)", file=sys.stderr)
        return 2
    rig = load_rig()
    suite = load_suite(a.suite)
    rows = pq.read_table(a.results).to_pylist()
    if a.cases:
        want = {int(c) for c in a.cases.split(",")}
        pick = [x for x in rows if x["case"] in want]
    else:
        pick = sorted((x for x in rows if x["controller"] == a.controller and x["scale"] == a.scale
                       and x["c2c_um"] is not None), key=lambda x: -x["c2c_um"])[: a.worst]
    for x in pick:
        rp = rig.with_values(**{k: x[k] for k in KEYS})
        band = band_of(bands(suite), sensed(condition_model(rig), rp.values))
        one = band_suite(suite, band)
        variants = [("full", FULL, x["noise_seed"], {}, one), ("full", FULL, 1, {}, one),
                    ("full", FULL, 2, {}, one), ("no-rc", ("fb", "ff"), x["noise_seed"], {}, one),
                    ("no-ripple", FULL, x["noise_seed"], {"hydraulics_ripple_rel": 0.0}, one),
                    ("no-noise", FULL, x["noise_seed"], {"lvdt_noise_rms": 0.0}, one)]
        if a.k_r is not None:
            low = with_k_r(one, a.k_r)
            variants += [(f"k_r {a.k_r:g}", FULL, s, {}, low) for s in (x["noise_seed"], 1, 2)]
        for name, plugins, seed, extra, st in variants:
            rq = rp.with_values(**extra) if extra else rp
            r = run_case_c(st, TrackingCase(x["controller"], x["scale"], plugins, seed, 600), rq, None,
                           target="generic-f32")
            m = r.get("metrics") or {}
            print(json.dumps({"case": x["case"], "band": band["name"], "controller": x["controller"],
                              "scale": x["scale"], "variant": name, "seed": "case" if seed == x["noise_seed"] else seed,
                              "unstable": bool(r["unstable"]), "reason": r.get("reason") or "",
                              **{k: round(m[k], 2) for k in ("max_um", "rms_um", "c2c_um") if m.get(k) is not None},
                              "campaign_c2c_um": round(x["c2c_um"], 2) if x["c2c_um"] is not None else None}),
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

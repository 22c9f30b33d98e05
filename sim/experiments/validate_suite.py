"""The suite's controllers on the rig (paper Sec. IV), each on its own fresh rig, in parallel.

Table I, second column: the largest reference amplitude for which the measured closed-loop
sensitivity meets condition (11), |W_p S| < 1 at every swept frequency (Figs. 5-6).
Table II: RMS differences between normalised step responses and the 0.1 mm one (Fig. 7).
The command is generator.cli.validate; the tables are printed by generator.reporting.tables.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from generator.core.progress import Progress
from sim.experiments.validate import SENSITIVITY_AMPLITUDES_MM, STEP_AMPLITUDES_MM


def wp_magnitude(break_rad_s: float, dt: float):
    """|W_p| of eq. (15) at physical frequency f (Hz), through the w-plane map of the design."""
    from generator.design.hinf import K_WP, nu_of_omega

    def mag(f_hz):
        nu = nu_of_omega(2 * np.pi * np.asarray(f_hz, float), dt)
        return K_WP / np.abs(1j * nu / break_rad_s + 1.0)
    return mag


def validate_controller(entry: dict, params, seed: int = 0, sensitivity_mm=SENSITIVITY_AMPLITUDES_MM,
                        steps_mm=STEP_AMPLITUDES_MM, freqs_hz=None) -> dict:
    """Both measurements for one suite entry (the paper's amplitudes by default; fewer for a
    quick run, e.g. the report's test)."""
    from sim.experiments.validate import max_allowable_amplitude, step_response, step_rms_differences

    dt = entry["kfb_z"]["dt"]
    best, detail = max_allowable_amplitude(params, entry["kfb_sos"],
                                           wp_magnitude(entry["break_frequency_rad_s"], dt),
                                           sensitivity_mm, freqs_hz, seed=seed,
                                           designed_mm=entry.get("range_amplitudes_mm"))
    steps = [step_response(params, entry["kfb_sos"], a, seed) for a in steps_mm]
    table2 = step_rms_differences(steps, dt)
    return {"max_allowable_amplitude_mm": best, "sensitivity": {str(k): v for k, v in detail.items()},
            "table2": {str(k): v for k, v in table2.items()},
            "steps": {str(r.amplitude_mm): {"normalised": np.nan_to_num(r.normalised, nan=0.0).tolist(),
                                            "unstable": r.unstable, "reason": r.reason,
                                            "saturation": r.saturation} for r in steps}}


def _worker(job):
    suite_path, name, rig_path, seed = job
    from generator.core.suitefile import load_suite

    from sim.rigparams import load_rig
    suite = load_suite(suite_path)
    return name, validate_controller(suite["controllers"][name], load_rig(rig_path), seed)


def validation_key(entry: dict, params, seed: int) -> str:
    """Store key of one controller's validation: its suite entry, the rig (file and values), the
    seed and the source digest of the validation code."""
    from generator.core import store
    from sim.measure import rig_key
    return store.digest("validation", entry, rig_key(params), int(seed), store.source_digest("sim.experiments.validate_suite"))


def validate_suite(suite_path, names, rig_path=None, seed=0, jobs=None, show_progress=True,
                   reuse: bool = True) -> dict:
    """validate_controller for each name, each on its own fresh rig, in parallel.  Each result is
    an artefact of the store (kind "validation", validation_key): reused when valid, unless
    reuse=False (or HYDRACAM_REUSE=0); made or reused, the result is the stored JSON."""
    import json
    from generator.core import store
    from generator.core.suitefile import load_suite

    from sim.rigparams import load_rig
    suite, params = load_suite(suite_path), load_rig(rig_path)
    keys = {n: validation_key(suite["controllers"][n], params, seed) for n in names}
    reuse = reuse and store.reuse_enabled()
    hits = {n: store.lookup("validation", keys[n]) for n in names} if reuse else {n: None for n in names}
    todo = [n for n in names if hits[n] is None]
    prog = Progress("validate", len(todo)) if show_progress and todo else None
    if show_progress and len(todo) < len(names) and not store.quiet():
        print(f"validate: reused {', '.join(n for n in names if hits[n] is not None)} "
              f"({store.kind_dir('validation')})", file=sys.stderr, flush=True)
    made = {}
    if todo:
        with ProcessPoolExecutor(max_workers=jobs or os.cpu_count() or 1, mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(_worker, (str(suite_path), n, rig_path, seed)) for n in todo]
            for f in futs:
                name, res = f.result()
                made[name] = store.make_json("validation", keys[name], lambda r=res: r,
                                             {"controller": name, "seed": int(seed), "rig": str(params.path)},
                                             reuse=False)[0]
                if prog:
                    prog.advance(1, f"controller {name}")
    if prog:
        prog.finish()
    return {n: made[n] if n in made else json.loads((hits[n].path / "value.json").read_text()) for n in names}

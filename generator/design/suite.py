"""Suite A-F: the whole design pipeline from one FRF set to the suite document.

The document's file format (schema, hash, load and write) is generator.core.suitefile; this
module only computes the content."""
from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.signal import zpk2sos

from generator.core.errors import NumericalError
from generator.core.frf import FrfSet
from generator.core.suitefile import SCHEMA

from . import fitting, hinf, measured_error, nominal, plugins
from .ranges import RANGES

PLUGIN_N = 200   # repetitive memory length of the stored plug-ins: the paper's 200 points a cycle


class SectionsError(NumericalError, ArithmeticError):
    """The float32-friendly sections do not reproduce K(z): one line, exit status 1."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _list(a) -> list:
    return [float(x) for x in np.ravel(np.real_if_close(np.asarray(a)))]


def ss_to_zpk(S: hinf.Ss) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros (invariant zeros of the realisation), poles and gain of a SISO discrete system."""
    import control
    sysc = S.to_control()
    z = np.asarray(control.zeros(sysc), complex)
    p = np.linalg.eigvals(S.A)
    z0 = -1.37 + 0.11j  # a point away from the controller's poles and zeros
    ref = S.freqresp(np.array([z0]))[0]
    shape = np.prod(z0 - z) / np.prod(z0 - p)
    k = (ref / shape).real
    return z, p, float(k)


def controller_record(Kz: hinf.Ss) -> tuple[dict, list]:
    """kfb_z (descending powers of z) and float32-friendly second-order sections.

    Sections: scipy zpk2sos, pairing 'nearest' (each pole pair with its nearest zeros, poles
    closest to the unit circle last), which keeps every section's own gain moderate."""
    z, p, k = ss_to_zpk(Kz)
    num = np.real(k * np.poly(z)) if z.size else np.array([k])
    den = np.real(np.poly(p))
    sos = zpk2sos(z, p, k, pairing="nearest")
    # Check both forms against the state-space controller.
    zz = np.exp(1j * np.linspace(1e-4, np.pi * 0.999, 400))
    ref = Kz.freqresp(zz)
    h = np.ones_like(zz)
    for sec in sos:
        h *= np.polyval(sec[:3], zz) / np.polyval(sec[3:], zz)
    err = np.max(np.abs(h / ref - 1))
    if not err < 1e-4:  # zpk -> sos round-off; K has poles within 1e-4 of z = 1
        raise SectionsError(f"second-order sections do not reproduce K(z) (rel. error {err:.3g})")
    return ({"num": _list(num), "den": _list(den), "dt": Kz.dt}, [_list(s) for s in sos])


SMALL_SIGNAL_FRACTION = 0.0
"""Amplitude of the small-signal plant, as a fraction of the smallest sweep's (0: the limit)."""


def small_signal_response(frf: FrfSet) -> np.ndarray:
    """The plant below the smallest sweep: the two smallest sweeps extrapolated linearly in
    amplitude to SMALL_SIGNAL_FRACTION of the smallest (to zero amplitude by default).

    A scaled-down cam moves the valve less than the smallest sweep does: deeper in the spool's
    null, where the flow gain is lower and the hydraulic mode less damped, so a repetitive loop
    checked only at the measured amplitudes can still ring there.  On the default rig the
    extrapolation is within 17 % of the measured 0.25 mm response where |P| > 0.1 (the 0.5 mm
    response is 33 % off); at 0.1 mm both are far off (65 % and 83 %), so it is an estimate of
    the direction the plant moves, not a model of it."""
    a1, a2 = frf.amplitudes_mm[0], frf.amplitudes_mm[1]
    p1, p2 = frf.response[0], frf.response[1]
    return p1 - (1.0 - SMALL_SIGNAL_FRACTION) * a1 * (p2 - p1) / (a2 - a1)


def plant_deviations(frf: FrfSet, sub: FrfSet, p_fit: np.ndarray) -> np.ndarray:
    """P_i / P_o - 1 for every measured response of the range, plus the small-signal plant."""
    rows = sub.response
    for _, one in frf.condition_sets():        # the small-signal plant at each operating condition
        if one.amplitudes_mm.size > 1:
            rows = np.vstack([rows, small_signal_response(one)[None, :]])
    return rows / p_fit - 1


def _fit_error_note(freqs_hz, rel_error, p_o) -> str:
    """Where the fit's relative error |P_fit/P_o - 1| is large, and how much gain the plant has there."""
    i = int(np.argmax(rel_error))
    small = rel_error <= 0.1
    f_ok = freqs_hz[np.argmin(small)] if not small.all() else freqs_hz[-1]
    gain = np.abs(p_o[i]) / np.abs(p_o).max()
    return (f"rel. error |P_fit/P_o - 1| <= 0.1 below {f_ok:.0f} Hz, max {rel_error[i]:.3f} at "
            f"{freqs_hz[i]:.0f} Hz where |P_o| is {-20 * np.log10(gain):.0f} dB below its peak")


def design_range(frf: FrfSet, name: str, *, seed: int = 0, timeout_s: float = 30.0,
                 log=_log) -> dict:
    """One controller record of the suite (see module doc)."""
    t0 = time.perf_counter()
    amps = RANGES[name]
    sub = frf.select(amps)
    w = 2 * np.pi * frf.freqs_hz
    p_o, m_nom = nominal.nominal_response(sub.response)
    n_cond = len(frf.condition_sets())
    log(f"[{name}] nominal response and M(w) over {len(amps)} amplitude(s)"
        + (f" at {n_cond} operating conditions" if n_cond > 1 else "") + f": max M {m_nom.max():.3f}"
        + (" (one response: it is the nominal, so M = 0 by definition; the fit error below sets M)"
           if sub.amplitudes_mm.size == 1 else ""))
    bad = nominal.degenerate_frequencies(m_nom)
    if bad.size:
        log(f"[{name}] no finite minimax nominal at {', '.join(f'{f:.0f}' for f in frf.freqs_hz[bad])} Hz "
            "(the responses' phases disagree by more than 180 deg): the best measured response is used, "
            "M >= 1 there")
    fit = fitting.fit_nominal(frf.freqs_hz, p_o, m_nom, seed=seed,
                              rel_se=measured_error.nominal_rel_std_err(sub))
    p_fit = fitting.freq_response(fit.num, fit.den, w)
    m_fit = nominal.uncertainty(sub.response, p_fit)
    log(f"[{name}] 8th-order fit: {_fit_error_note(frf.freqs_hz, fit.rel_error, p_o)}; recomputed max M "
        f"{m_fit.max():.3f} (M about the fit, so it includes the fit error, and W_r covers it)")
    m_res, resolved, m_edge = measured_error.resolved_uncertainty(sub, p_fit)
    if not np.all(resolved):
        log(f"[{name}] M within {measured_error.K_RESOLVED:g} standard errors of the measurement at "
            f"{np.count_nonzero(~resolved)} of {resolved.size} points (they do not set W_r); "
            f"max resolved M {m_res.max():.3f}, band-edge level {m_edge:.3f}")
    wr = fitting.fit_wr(frf.freqs_hz, m_res, plant=p_fit, edge_m=m_edge)
    log(f"[{name}] W_r fit: |W_r| above M by a median {np.median(wr.slack_db):.2f} dB over frequency, "
        f"{wr.slack_db.min():.2f} dB where closest")
    Gs = hinf.tf_to_ss(fit.laser_num, fit.laser_den)
    lim = hinf.design_limit(Gs, wr.num, wr.den, timeout_s=timeout_s)
    log(f"[{name}] limit 1/tau = {lim.break_rad_s:.4g} rad/s, rp_peak {lim.rp_peak:.4f}, order "
        f"{lim.order_full} -> {lim.order_kept}, {len(lim.attempts)} syntheses")
    Gz = hinf.zoh(Gs)
    kfb_z, sos = controller_record(lim.K_z)
    cond11 = []
    for i, amp in enumerate(frf.amplitudes_mm):
        peak, f_pk = hinf.condition_11(Gz, lim.K_z, lim.break_rad_s, frf.freqs_hz,
                                       frf.response[i] / p_fit)
        cond11.append({"amplitude_mm": float(amp), "in_range": bool(np.any(np.isclose(amps, amp))),
                       "peak": peak, "peak_freq_hz": f_pk, "met": bool(peak < 1)})
        if frf.conditions is not None:
            cond11[-1]["condition"] = frf.conditions[i]
    bad = [f"{c['amplitude_mm']:g}" + (f" ({c['condition']})" if c.get("condition") else "")
           for c in cond11 if c["in_range"] and not c["met"]]
    log(f"[{name}] condition (11) on measured responses: "
        + ("met for all in range" if not bad else f"NOT met at {bad} mm"))
    import control
    gz_tf = control.tf(Gz.to_control())
    pz_num, pz_den = _list(gz_tf.num[0][0]), _list(gz_tf.den[0][0])
    plugs = plugins.design_plugins(pz_num, pz_den, kfb_z["num"], kfb_z["den"], wr.num, wr.den,
                                   hinf.T_S, PLUGIN_N, m_freqs_hz=frf.freqs_hz, m_values=m_fit,
                                   deltas=plant_deviations(frf, sub, p_fit),
                                   noise=measured_error.output_noise(frf), cam_amp_m=max(amps) * 1e-3)
    log(f"[{name}] plug-ins: repetitive Q = {plugs.q_name} (robust stability level {1 - plugs.q_margin:.3f} < 1), "
        f"ZPETC preview {plugs.ff.preview} samples")
    if plugs.k_r_ranking:
        log(f"[{name}] learning gain: predicted RMS error total (repeatable + non-repeating) "
            + ", ".join(f"k_r {g:g}: {tot * 1e6:.2f} ({rep * 1e6:.2f} + {nr * 1e6:.2f}) um"
                        for g, _, tot, rep, nr in plugs.k_r_ranking) + f"; k_r {plugs.rc.k_r:g} chosen")
    elapsed = time.perf_counter() - t0
    family = {}
    if frf.conditions is not None:            # the family per condition: its largest deviation from P_o
        for lab, one in frf.condition_sets():
            m_c = nominal.uncertainty(one.select(amps).response, p_fit)
            family[lab] = {"max_m": float(m_c.max()), "m": _list(m_c)}
    return {
        "range_amplitudes_mm": [float(a) for a in amps],
        **({"conditions": family} if family else {}),
        "break_frequency_rad_s": lim.break_rad_s,
        "rp_peak": lim.rp_peak,
        "rp_peak_omega_rad_s": lim.rp_peak_omega,
        "gamma": lim.synthesis.gamma,
        "nominal_plant": {
            "continuous": {"num": _list(fit.laser_num), "den": _list(fit.laser_den)},
            "lvdt_output": {"num": _list(fit.num), "den": _list(fit.den)},
            "discrete": {"num": _list(gz_tf.num[0][0]), "den": _list(gz_tf.den[0][0]),
                         "dt": hinf.T_S},
        },
        "wr": {"num": _list(wr.num), "den": _list(wr.den)},
        "uncertainty": {"freqs_hz": _list(frf.freqs_hz), "m_nominal": _list(m_nom),
                        "m_fit": _list(m_fit), "m_resolved": _list(m_res)},
        "kfb_z": kfb_z,
        "kfb_sos": sos,
        "order_full": lim.order_full,
        "order_kept": lim.order_kept,
        "reduction": lim.reduction,
        "regularisation": lim.synthesis.regularisation,
        "condition_11": cond11,
        "stable": True,
        "closed_loop_spectral_radius": lim.cl_spectral_radius,
        "syntheses": len(lim.attempts),
        "plugins": plugs.to_json(),
        "timing": {"synthesis_time_s": lim.elapsed_s, "design_time_s": elapsed},
    }


def build_suite(frf: FrfSet, *, names=tuple(RANGES), seed: int = 0, log=_log, reuse: bool = True) -> dict:
    """All ranges -> the suite document (without its hash; see write_suite).

    An artefact of the store (generator.core.store, kind "suite"): keyed by the FRF's arrays and
    file name, the ranges, the seed and the source digest of the design code; reuse=False (or
    HYDRACAM_REUSE=0) designs again.  A reused suite keeps the timing of the run that made it; made or reused, the
    document is the stored JSON."""
    import json
    from generator.core import store
    names = tuple(names)
    key = store.digest("suite", frf.amplitudes_mm, frf.freqs_hz, frf.response,
                       frf.std_err if frf.std_err is not None else "no std_err",
                       Path(frf.source).name if frf.source else "", list(names), int(seed),
                       store.source_digest("generator.design.suite"))

    def build(tmp: Path) -> None:
        (tmp / "suite.json").write_text(json.dumps(_design_suite(frf, names, seed, log), sort_keys=True))
    entry = store.make("suite", key, build, {"frf_sha256": hashlib.sha256(
        np.ascontiguousarray(frf.response).tobytes()).hexdigest(), "names": list(names), "seed": int(seed)}, reuse)
    if entry.reused and not store.quiet():
        log(f"design: {entry.note('the suite ' + ', '.join(names))}")
    # the stored file, made now or before: the same document either way (JSON types, exact floats)
    return json.loads((entry.path / "suite.json").read_text())


def _design_suite(frf: FrfSet, names, seed: int, log) -> dict:
    t0 = time.perf_counter()
    jobs = max(1, min(len(names), int(os.environ.get("HYDRACAM_JOBS", os.cpu_count() or 1))))
    if jobs == 1:
        controllers = {n: design_range(frf, n, seed=seed, log=log) for n in names}
    else:
        # ranges are independent: one worker per core (each synthesis forks its own bounded child)
        # spawned workers with one BLAS thread each: forked numpy threads oversubscribe the cores
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = {n: pool.submit(design_range, frf, n, seed=seed) for n in names}
            controllers = {n: f.result() for n, f in futs.items()}
    timing = {n: c.pop("timing") for n, c in controllers.items()}
    return {
        "schema": SCHEMA,
        "source": Path(frf.source).name if frf.source else "",
        "frf_sha256": hashlib.sha256(np.ascontiguousarray(frf.response).tobytes()).hexdigest(),
        "sample_time_s": hinf.T_S,
        "k_wp": hinf.K_WP,
        "lvdt": {"num": _list(fitting.LVDT_NUM), "den": _list(fitting.LVDT_DEN)},
        "controllers": controllers,
        "plugin_n_per_rev": PLUGIN_N,
        # wall-clock figures vary run to run: kept out of the hashed content
        "timing": {"design_time_s": time.perf_counter() - t0, "ranges": timing},
    }

"""Identify the rig model's physical parameters from a measured FRF family (`hydracam calibrate`).

The model of a measurement is the measurement itself: the same swept-sine analyzer
(sim.analyzer.sweep_amplitude) run on the rig model at the file's amplitudes and frequencies, with
the LVDT noise and pump ripple off (the fit compares means; the noise is what the file's std_err
describes).  The free parameters are fitted in log coordinates, z = ln(theta / theta_start), by
bounded least squares (scipy.optimize.least_squares, trust-region reflective) within their
plausible ranges (sim.rigparams.PARAMETERS, narrowed to a factor FIT_SPAN either side of the
start), from a seeded multi-start whose starts run in parallel (Dask, as the campaign).

Residuals: for every amplitude and frequency, the log-magnitude and the phase error, each divided
by the point's relative standard error, sigma = sqrt(se_rel^2 + MODEL_REL^2): the file's std_err
(1 % when the file has none) and the rig integrator's stated tolerance (the model cannot be
closer to itself than that).  Standard errors come from the Jacobian at the optimum,
cov = s^2 (J^T J)^+, s^2 the reduced chi-square when above 1; a direction of the Jacobian's SVD
whose singular value is below IDENT_RATIO of the largest is a group the data cannot separate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from generator.core.frf import FrfSet
from sim.rigparams import PARAMETERS, RigParams

# Large-signal parameters that shape the FRF family and are not known from a drawing or a
# data sheet with certainty (`--free auto`).
FREE_AUTO = ("amplifier_k_a", "valve_k_pilot", "valve_w_area", "valve_null_gain_deficit",
             "hydraulics_beta", "hydraulics_v_dead", "actuator_mass", "actuator_b_viscous")
FIT_SPAN = 4.0          # each parameter within [start / FIT_SPAN, start * FIT_SPAN] and its range
START_SPREAD = 1.6      # multi-start: starts log-uniform within start */ START_SPREAD
MODEL_REL = 2.5e-3      # the rig integrator's stated tolerance (tests/test_rig_integrator.py)
FIT_INTEGRATOR = {"integrator_scheme": 2.0, "integrator_substeps": 3.0}   # the fit's model runs
NO_SE_REL = 0.01        # relative standard error assumed where the file has none
IDENT_RATIO = 1e-2      # singular value ratio below which a direction is not identified
REPORT_BELOW_HZ = 200.0  # the largest dB / deg residual per amplitude is reported below this
RANGE = {f"{s}_{k}": (u, lo, hi) for s, k, u, lo, hi in PARAMETERS}


class CalibrationInputError(ValueError):
    """A calibration request that cannot be honoured (unknown or fixed-only parameter)."""


def parse_free(text: str, start: RigParams) -> tuple[str, ...]:
    """`auto` or comma-separated names (``section_key`` or ``section.key``)."""
    if text.strip() == "auto":
        return FREE_AUTO
    names = []
    for t in text.split(","):
        name = t.strip().replace(".", "_")
        if not name:
            continue
        if name not in RANGE:
            raise CalibrationInputError(f"--free: unknown rig parameter {t.strip()!r}")
        if name.startswith("integrator_") or name.startswith("encoder_"):
            raise CalibrationInputError(f"--free: {t.strip()} is a setting, not a physical parameter")
        if start.values[name] <= 0.0:
            raise CalibrationInputError(f"--free: {t.strip()} is 0 in the start rig; give it a start value > 0")
        names.append(name)
    if not names or len(set(names)) != len(names):
        raise CalibrationInputError("--free: give one or more distinct parameter names, or auto")
    return tuple(names)


def bounds(start: RigParams, names) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of z = ln(theta / theta_start) per free parameter."""
    lo, hi = [], []
    for n in names:
        _, rlo, rhi = RANGE[n]
        v = start.values[n]
        lo.append(math.log(max(rlo, v / FIT_SPAN, 1e-300) / v))
        hi.append(math.log(min(rhi, v * FIT_SPAN) / v))
    return np.array(lo), np.array(hi)


def model_frf(params: RigParams, amplitudes_mm, freqs_hz) -> np.ndarray:
    """The analyzer's responses of the noise-free rig model at the given amplitudes and
    frequencies (each amplitude on a fresh rig, settled 50 ms at null first, as measure), with
    integrator scheme 2 whatever the rig file's (its error is within MODEL_REL, in sigma)."""
    from sim.analyzer import SweepSettings, sweep_amplitude
    from sim.rig import Rig
    quiet = params.with_values(lvdt_noise_rms=0.0, hydraulics_ripple_rel=0.0, **FIT_INTEGRATOR)
    out = np.empty((len(amplitudes_mm), len(freqs_hz)), dtype=complex)
    for i, a in enumerate(amplitudes_mm):
        rig = Rig(quiet, seed=0)
        rig.run(np.zeros(int(round(0.05 / rig.dt))))
        out[i] = sweep_amplitude(rig, float(a) * 1e-3, np.array(freqs_hz, float), SweepSettings())
    return out


def sigma_rel(frf: FrfSet) -> np.ndarray:
    se = frf.rel_std_err()
    se = np.full(frf.response.shape, NO_SE_REL) if se is None else np.where(np.isfinite(se), se, NO_SE_REL)
    return np.sqrt(se ** 2 + MODEL_REL ** 2)


def residuals(h_model: np.ndarray, frf: FrfSet, sig: np.ndarray) -> np.ndarray:
    """Log-magnitude and phase errors over their standard errors, amplitude by amplitude."""
    ratio = h_model / frf.response
    return np.concatenate([(np.log(np.abs(ratio)) / sig).ravel(), (np.angle(ratio) / sig).ravel()])


def _values(start: RigParams, names, z) -> RigParams:
    return start.with_values(**{n: start.values[n] * math.exp(float(zi)) for n, zi in zip(names, z)})


def fit_one(frf: FrfSet, start: RigParams, names, z0, max_nfev: int) -> dict:
    """One bounded least-squares run from z0 (runs on a worker)."""
    from scipy.optimize import least_squares
    sig = sigma_rel(frf)
    lo, hi = bounds(start, names)
    z0 = np.clip(np.asarray(z0, float), lo + 1e-9, hi - 1e-9)

    def fun(z):
        return residuals(model_frf(_values(start, names, z), frf.amplitudes_mm, frf.freqs_hz), frf, sig)

    res = least_squares(fun, z0, bounds=(lo, hi), method="trf", diff_step=1e-3, x_scale=1.0,
                        max_nfev=max_nfev, xtol=1e-4, ftol=1e-6)
    return {"z": res.x.tolist(), "cost": float(res.cost), "jac": res.jac.tolist(), "fun": res.fun.tolist(),
            "nfev": int(res.nfev), "status": int(res.status), "z0": z0.tolist()}


def starts(names, n_starts: int, seed: int, lo, hi) -> list[np.ndarray]:
    """Start 0 is the start rig; start j > 0 is drawn from its own seeded stream (seed, j), so
    the starts do not depend on the number of workers."""
    out = [np.zeros(len(names))]
    for j in range(1, n_starts):
        g = np.random.default_rng([seed, j])
        z = g.uniform(-math.log(START_SPREAD), math.log(START_SPREAD), len(names))
        out.append(np.clip(z, lo, hi))
    return out


@dataclass
class Calibration:
    names: tuple[str, ...]
    start: RigParams
    fitted: RigParams
    estimate: dict[str, float]
    se: dict[str, float]                 # standard error, same unit as the estimate
    groups: list[dict] = field(default_factory=list)
    per_amplitude: list[dict] = field(default_factory=list)
    chi2_red: float = float("nan")
    runs: list[dict] = field(default_factory=list)


def analyse(frf: FrfSet, start: RigParams, names, best: dict, runs: list[dict]) -> Calibration:
    """Estimates, standard errors, unseparable groups and residuals per amplitude at the optimum."""
    z = np.array(best["z"])
    jac = np.array(best["jac"])
    r = np.array(best["fun"])
    m, n = jac.shape
    chi2_red = float(r @ r / max(m - n, 1))
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    s_inv2 = np.where(s > s[0] * 1e-12, 1.0 / np.maximum(s, 1e-300) ** 2, 0.0)
    cov = (vt.T * s_inv2) @ vt * max(chi2_red, 1.0)
    fitted = _values(start, names, z)
    est = {k: fitted.values[k] for k in names}
    se = {k: est[k] * math.sqrt(max(cov[i, i], 0.0)) for i, k in enumerate(names)}
    groups = []
    for j in range(n):
        if s[j] >= IDENT_RATIO * s[0]:
            continue
        v = vt[j]
        members = [(names[i], float(v[i])) for i in np.argsort(-np.abs(v)) if abs(v[i]) >= 0.2]
        group = {"members": [k for k, _ in members], "direction": {k: c for k, c in members},
                 "vector": [float(x) for x in v], "singular_ratio": float(s[j] / s[0])}
        if len(members) == 2:
            (a, ca), (b, cb) = members
            # moving along v leaves the data unchanged: what is fixed is a^cb * b^(-ca) (normalised)
            group["combination"] = f"{a} * {b}^{-ca / cb:+.2f}" if abs(cb) > 1e-12 else a
        groups.append(group)
    sig = sigma_rel(frf)
    h = frf.response
    per_amp = []
    na, nf = h.shape
    rm = r[:na * nf].reshape(na, nf)
    rp = r[na * nf:].reshape(na, nf)
    low = frf.freqs_hz < REPORT_BELOW_HZ
    for i, a in enumerate(frf.amplitudes_mm):
        per_amp.append({"amplitude_mm": float(a),
                        "rms_over_se": float(np.sqrt(np.mean(np.r_[rm[i], rp[i]] ** 2))),
                        "max_db": float(np.max(np.abs(rm[i][low] * sig[i][low])) * 20 / math.log(10)),
                        "max_deg": float(np.degrees(np.max(np.abs(rp[i][low] * sig[i][low]))))})
    return Calibration(tuple(names), start, fitted, est, se, groups, per_amp, chi2_red, runs)


def identifiable(cal: Calibration) -> list[str]:
    """Free parameters in no unseparable group."""
    grouped = {k for g in cal.groups for k in g["members"]}
    return [k for k in cal.names if k not in grouped]


def calibrate(frf: FrfSet, start: RigParams, names, n_starts: int = 2, seed: int = 0,
              scheduler: str | None = None, workers: int | None = None, max_nfev: int = 40,
              progress=None, log=print) -> Calibration:
    """Fit, on Dask (a LocalCluster unless scheduler), and analyse the best start."""
    lo, hi = bounds(start, names)
    z0s = starts(names, n_starts, seed, lo, hi)
    from sim.campaign.runner import _client
    client, cluster = _client(scheduler, workers)
    try:
        futs = [client.submit(fit_one, frf, start, names, z0, max_nfev, key=f"hc-calib-{seed}-{j}", pure=False)
                for j, z0 in enumerate(z0s)]
        from distributed import as_completed
        runs = []
        for f in as_completed(futs):
            runs.append(f.result())
            if progress:
                progress.advance(1, f"start cost {runs[-1]['cost']:.4g}")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    runs.sort(key=lambda r: (r["cost"], r["z0"]))
    return analyse(frf, start, names, runs[0], runs)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def rig_toml(cal: Calibration, frf_name: str, frf_digest: str, date: str) -> str:
    """The start rig as a TOML text with each fitted entry's value and source replaced."""
    import tomllib
    doc = tomllib.loads(cal.start.path.read_text(encoding="utf-8"))
    lines = ["# hydracam rig: calibrated by `hydracam calibrate` from " + frf_name,
             f"# start rig: {cal.start.path.name} ({cal.start.digest()}); free: {', '.join(cal.names)}",
             f"schema = {_toml_str(str(doc.get('schema', 'hydracam-rig/1')))}",
             f"name = {_toml_str(str(doc.get('name', cal.start.name)) + '-calibrated')}",
             f"description = {_toml_str('calibrated from ' + frf_name)}"]
    section = None
    for sec, key, unit, _, _ in PARAMETERS:
        name = f"{sec}_{key}"
        if sec != section:
            lines += ["", f"[{sec}]"]
            section = sec
        entry = doc.get(sec, {}).get(key)
        value = cal.fitted.values[name]
        if name in cal.estimate:
            grouped = [g for g in cal.groups if name in g["members"]]
            note = (f" (not separable from {', '.join(k for k in grouped[0]['members'] if k != name)}:"
                    f" only {grouped[0].get('combination', 'their combination')} is determined)") if grouped else ""
            source = (f"calibrated from {frf_name} ({frf_digest}, {date}): "
                      f"{value:.6g} +- {cal.se[name]:.2g} {unit}{note}")
        elif isinstance(entry, dict):
            source = str(entry.get("source", ""))
        else:
            source = "default for rig files without this entry (sim.rigparams.ADDED_DEFAULTS)"
        v = int(value) if unit == "1" and value == int(value) and key in ("substeps", "scheme") else repr(float(value))
        lines.append(f"{key} = {{ value = {v}, unit = {_toml_str(unit)}, source = {_toml_str(source)} }}")
    # other tables of the start file (e.g. [conditions]) are copied as they are
    sections = {s for s, *_ in PARAMETERS}
    for sec, table in doc.items():
        if isinstance(table, dict) and sec not in sections:
            lines += ["", f"[{sec}]"]
            for key, entry in table.items():
                if isinstance(entry, dict):
                    body = ", ".join(f"{k} = {_toml_str(v) if isinstance(v, str) else repr(v)}" for k, v in entry.items())
                    lines.append(f"{key} = {{ {body} }}")
                else:
                    lines.append(f"{key} = {_toml_str(entry) if isinstance(entry, str) else repr(entry)}")
    return "\n".join(lines) + "\n"


def write_atomic(path, text: str) -> None:
    """Write text to path through a temporary file in the same folder (nothing half-written)."""
    import os
    import tempfile
    from pathlib import Path
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise

"""Verdicts a test engineer gives on a closed-loop run: limit cycles and saturation.

Both engines (the Python reference loop and the generated C in the emulator) and the step
responses of Table II take their verdicts from here, so they cannot disagree on what counts as
unstable or saturated.

Limit cycle in tracking.  At steady state the error's repeatable part (its mean over the recorded
cycles) holds the cam's harmonics; what is left is noise, unless the loop oscillates on its own.
A sustained oscillation shows as one spectral line in that remainder: the line (the largest peak
of a Hann-windowed spectrum, +-LINE_HALF_WIDTH_HZ) carries at least LINE_SHARE of the remainder's
power, at least LIMIT_CYCLE_RMS_M RMS, and is there in both halves of the record (each half's line
within a factor SUSTAIN_RATIO of the other's).  Noise amplified by a lightly damped loop is a band,
not a line, and stays far below the amplitude floor on the rigs of this class (2-6 um RMS
non-repeating error).

Step responses (Table II).  A step settles when, from STEP_SETTLE_S after the step to the end of
the record, the response stays within +-STEP_BAND of the step (or +-STEP_BAND_MIN_M, the noise
floor, whichever is larger) of its final mean, and carries no sustained line of more than
LIMIT_CYCLE_RMS_M.  A step that does not settle is unstable: "limit cycle at N Hz" when its
residual has a dominant line, "not settled within ..." otherwise.

Error beyond the nominal model (full-scale honesty).  A bounded run can end with millimetres of
error on a 9.4 mm cam: the limit-cycle test above removes the repeatable part with the mean cycle,
so an oscillation that locks to the cam's period (its frequency a harmonic of the cam's) passes it.
The design's own model says what error to expect: eq. (21), S_nom at each harmonic of the
reference, gives one cycle of predicted error (predicted_error_cycle); predicted_error_rms adds,
harmonic by harmonic, the share of the reference the feedforward leaves when the plant is off
the model by the design's own bound W_r (the ZPETC inverts P_o, so it is the plug-in most exposed
to model error; the repetitive memory learns its share away where Q is near 1).  A run whose recorded error
RMS exceeds ERROR_FACTOR times that prediction, or ERROR_FACTOR times ERROR_FLOOR_M when the
prediction is smaller (the sensor noise and quantisation the linear model does not carry, the
2-4 um RMS null jitter of the paper's 1/10-scale cells), is failed, with the factor
(excess_error).  When one cam harmonic carries LINE_SHARE or more of the power the model does
not predict, the verdict says "oscillation locked to the cam's period at N Hz (harmonic k)".

Saturation.  The rig model counts, at the end of every control period, whether the load pressure
is near supply, a chamber is at the cavitation floor, the coil current is at its limit, or the
spool at its stroke limit (hc_sat_limits in sim/csrc/rig.h).  The share of samples of each is
stored with every tracking and step run; a share of SAT_WARN_SHARE or more prints a warning, so a
cam (or a step) beyond the rig's capacity is reported as such.
"""
from __future__ import annotations

import numpy as np

LIMIT_CYCLE_RMS_M = 10e-6
LINE_SHARE = 0.5
LINE_HALF_WIDTH_HZ = 4.0
SUSTAIN_RATIO = 2.0
MIN_LINE_BIN = 3
STEP_SETTLE_S = 0.2
STEP_BAND = 0.05
STEP_BAND_MIN_M = 15e-6
SAT_WARN_SHARE = 0.01
ERROR_FACTOR = 5.0
ERROR_FLOOR_M = 10e-6
FAILED = "failed"

SAT_KEYS = ("load_pressure", "cavitation", "current", "spool_stroke")
SAT_TEXT = {"load_pressure": "load pressure near supply", "cavitation": "chamber at the cavitation floor",
            "current": "coil current at its limit", "spool_stroke": "spool at its stroke limit"}


def unstable_label(reason: str) -> str:
    """How a table cell or a console line names a run that did not hold: 'unstable (limit cycle at
    144 Hz)', or the failed verdict of excess_error as it stands ('failed: error 475 um RMS, ...')."""
    if reason.startswith(FAILED):
        return reason
    return f"unstable ({reason})" if reason else "unstable"


def is_failed(reason: str) -> bool:
    """The run was bounded but its error is far beyond the model's prediction (excess_error)."""
    return bool(reason) and reason.startswith(FAILED)


def predicted_error_cycle(entry: dict, reference_cycle_m, plugins=("fb", "rc", "ff")) -> np.ndarray:
    """One cycle of the tracking error the nominal model predicts for a periodic reference:
    eq. (21) (S_nom = S_o (1 - P_o K_ff) (1 - Q z^-N) / (1 + Q (M T_o - 1) z^-N)) at each harmonic
    of the cycle, with the plug-ins given (fb alone: S_o)."""
    h = _Harmonics(entry, reference_cycle_m, plugins)
    return np.fft.irfft(np.asarray(h.s_nom(h.use_rc, h.use_ff)) * h.spec, h.n)


class _Harmonics:
    """The cycle's harmonics and the design's loop at them, shared by the two predictions."""

    def __init__(self, entry: dict, reference_cycle_m, plugins):
        from generator.design import plugins as plug
        from generator.reference.controllers import plugin_designs

        r = np.asarray(reference_cycle_m, float)
        self.n = r.size
        self.use_rc, self.use_ff = "rc" in plugins, "ff" in plugins
        rc, self.ff = plugin_designs(entry, self.n) if (self.use_rc or self.use_ff) else (None, None)
        self._plug, self._des = plug, plug.PluginDesign(rc, "", 0.0, self.ff, 0.0)
        self._pz, self._k = entry["nominal_plant"]["discrete"], entry["kfb_z"]
        self.spec = np.fft.rfft(r)
        self.omega = 2 * np.pi * np.arange(self.spec.size) / self.n
        self.omega[0] = 1e-9                # z = 1: the mean; eq. (21) is continuous there

    def s_nom(self, use_rc: bool, use_ff: bool):
        pz, k = self._pz, self._k
        return self._plug.s_nom_response(self._des, pz["num"], pz["den"], k["num"], k["den"], self.omega,
                                         use_rc, use_ff)


def predicted_error_rms(entry: dict, reference_cycle_m, plugins=("fb", "rc", "ff"), dt: float = 5e-4) -> float:
    """RMS (m) of the error the design's model predicts for the periodic reference, with the
    model's own stated uncertainty on the feedforward path: at each cam harmonic k,
    |E_k| = |S_nom R_k| + |S_o| |W_r| |P_o K_ff| |F_rc| |R_k|, where S_nom is eq. (21),
    F_rc = (1 - Q z^-N) / (1 + Q (M T_o - 1) z^-N) the repetitive factor (1 without rc) and W_r
    the design's bound on the plant's relative error (the ZPETC inverts P_o, so a plant off by
    W_r leaves W_r |P_o K_ff| of the reference through S_o).  Without ff this is eq. (21) alone."""
    from generator.design.fitting import freq_response

    h = _Harmonics(entry, reference_cycle_m, plugins)
    n, omega = h.n, h.omega
    mag = np.abs(h.s_nom(h.use_rc, h.use_ff))
    if h.use_ff and entry.get("wr"):
        s_o = h.s_nom(False, False)
        f_rc = h.s_nom(True, False) / s_o if h.use_rc else 1.0
        wr = np.abs(freq_response(entry["wr"]["num"], entry["wr"]["den"], omega / dt))
        mag = mag + np.abs(s_o) * wr * np.abs(h.ff.tracking_response(omega)) * np.abs(f_rc)
    a = mag * np.abs(h.spec)
    a[0] = 0.0                                  # the mean is not tracking error of the cycle
    power = 2 * np.sum(a[1:] ** 2) - (a[-1] ** 2 if n % 2 == 0 else 0.0)
    return float(np.sqrt(power) / n)


def excess_error(error_m, n_per_cycle: int, dt: float, predicted_rms_m: float,
                 predicted_cycle_m=None) -> str:
    """'failed: error X um RMS, F x the Y um ... (eq. 21; failed above ERROR_FACTOR x)' when the
    recorded error's RMS exceeds ERROR_FACTOR x max(prediction, ERROR_FLOOR_M), with "oscillation
    locked to the cam's period at N Hz (harmonic k)" when one harmonic of the error the model does
    not predict carries LINE_SHARE of its power; else ''."""
    e = np.asarray(error_m, float)
    rms = float(np.sqrt(np.mean(e ** 2))) if e.size else 0.0
    base = max(float(predicted_rms_m), ERROR_FLOOR_M)
    if not rms > ERROR_FACTOR * base:
        return ""
    text = (f"{FAILED}: error {rms * 1e6:.0f} um RMS, {rms / base:.0f}x the "
            + (f"{predicted_rms_m * 1e6:.2g} um the nominal model predicts for the cam (eq. 21, W_r on the "
               "feedforward)" if predicted_rms_m >= ERROR_FLOOR_M else
               f"{ERROR_FLOOR_M * 1e6:.0f} um noise floor (the nominal model predicts "
               f"{predicted_rms_m * 1e6:.2g} um, eq. 21 with W_r on the feedforward)")
            + f"; failed above {ERROR_FACTOR:g}x")
    n = int(n_per_cycle)
    k = e.size // n
    if k >= 1:
        mean_cycle = e[-k * n:].reshape(k, n).mean(axis=0)
        if predicted_cycle_m is not None:
            mean_cycle = mean_cycle - np.asarray(predicted_cycle_m, float)
        p = np.abs(np.fft.rfft(mean_cycle)) ** 2
        p[0] = 0.0
        if p.sum() > 0:
            h = int(np.argmax(p))
            if p[h] >= LINE_SHARE * p.sum() and float(np.sqrt(p[h] * 2) / n) >= LIMIT_CYCLE_RMS_M:
                text += (f"; oscillation locked to the cam's period at {h / (n * dt):.0f} Hz "
                         f"(harmonic {h})")
    return text


def spectral_line(x, dt: float) -> tuple[float, float, float]:
    """(frequency Hz, RMS m, share of the signal's power) of the largest line in x (mean removed).

    Hann window; lines of fewer than MIN_LINE_BIN periods in the record are not looked for (a
    drift or creep is not an oscillation); the line is the peak bin +-LINE_HALF_WIDTH_HZ, its frequency refined by a
    parabola through the peak's log magnitudes."""
    x = np.asarray(x, float)
    x = x - x.mean()
    n = x.size
    if n < 16 or not np.any(x):
        return float("nan"), 0.0, 0.0
    w = np.hanning(n)
    spec = np.fft.rfft(x * w)
    power = np.abs(spec) ** 2
    power[0] = 0.0
    df = 1.0 / (n * dt)
    k = MIN_LINE_BIN + int(np.argmax(power[MIN_LINE_BIN:]))   # a line holds a few periods at least
    half = max(1, int(round(LINE_HALF_WIDTH_HZ / df)))
    lo, hi = max(1, k - half), min(power.size, k + half + 1)
    share = float(power[lo:hi].sum() / power.sum())
    rms = float(np.sqrt(share) * np.sqrt(np.mean(x ** 2)))
    f = k * df
    if 0 < k < power.size - 1 and np.all(power[k - 1:k + 2] > 0):
        a, b, c = np.log(power[k - 1:k + 2])
        den = a - 2 * b + c
        if den < 0:
            f += 0.5 * (a - c) / den * df
    return float(f), rms, share


def _sustained_line(x, dt: float) -> tuple[float, float] | None:
    """(frequency, RMS) of a line in x that meets the limit-cycle test, else None."""
    f, rms, share = spectral_line(x, dt)
    if rms < LIMIT_CYCLE_RMS_M or share < LINE_SHARE:
        return None
    half = np.asarray(x, float).size // 2
    r1 = spectral_line(x[:half], dt)[1]
    r2 = spectral_line(x[half:], dt)[1]
    if min(r1, r2) * SUSTAIN_RATIO < max(r1, r2):
        return None
    return f, rms


def tracking_limit_cycle(error_m, n_per_cycle: int, dt: float) -> str:
    """'limit cycle at N Hz' when the recorded cycles carry a sustained oscillation that is not
    at the cam's harmonics (see the module docstring), else ''."""
    e = np.asarray(error_m, float)
    k = e.size // int(n_per_cycle)
    if k < 2:
        return ""
    cycles = e[-k * n_per_cycle:].reshape(k, n_per_cycle)
    rest = (cycles - cycles.mean(axis=0)).ravel()
    hit = _sustained_line(rest, dt)
    return "" if hit is None else f"limit cycle at {hit[0]:.0f} Hz"


def step_verdict(y_m, step_m: float, dt: float, settle_s: float = STEP_SETTLE_S) -> str:
    """'' when the step response y_m (from the step on) settles (module docstring), else the reason."""
    y = np.asarray(y_m, float)
    k0 = int(round(settle_s / dt))
    tail = y[k0:]
    if tail.size < 16:
        raise ValueError(f"step record of {y.size * dt:.3f} s is too short to judge settling at {settle_s:g} s")
    band = max(STEP_BAND * abs(step_m), STEP_BAND_MIN_M)
    dev = tail - tail.mean()
    line = _sustained_line(tail, dt)
    if line is not None:
        return f"limit cycle at {line[0]:.0f} Hz"
    if np.max(np.abs(dev)) > band:
        f, _, share = spectral_line(tail, dt)
        if share >= LINE_SHARE:
            return f"limit cycle at {f:.0f} Hz"
        return (f"not settled within +-{band * 1e6:.0f} um ({STEP_BAND:.0%} of the step) "
                f"{settle_s * 1e3:.0f} ms after it")
    return ""


def saturation_shares(counts) -> dict:
    """Shares of control periods (0-1) per kind from the C model's hc_sat_counts, plus 'samples'."""
    n = int(counts.periods)
    raw = {"load_pressure": counts.load, "cavitation": counts.cavitation,
           "current": counts.current, "spool_stroke": counts.spool}
    out = {k: (float(raw[k]) / n if n else 0.0) for k in SAT_KEYS}
    out["samples"] = n
    return out


def saturation_warning(sat: dict | None, what: str = "") -> str:
    """One line naming each saturation with a share of SAT_WARN_SHARE or more, or ''."""
    if not sat:
        return ""
    hits = [f"{SAT_TEXT[k]} {sat[k]:.1%}" for k in SAT_KEYS if sat.get(k, 0.0) >= SAT_WARN_SHARE]
    if not hits:
        return ""
    head = f"warning: {what + ': ' if what else ''}the rig saturates"
    return f"{head} ({', '.join(hits)} of the samples)"


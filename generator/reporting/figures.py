"""The report's figures, the analogues of the paper's Figs. 2-10, drawn from this run's files.

No figure runs a simulation: each reads the FRF file, the suite, validation.json or the
tracking traces that the table3 stage wrote (table3_traces.npz), and evaluates at most a
transfer function stored in the suite.  Each figure carries its own check where the paper states
one: the bound on the same axes (1/|W_p| on Figs. 5-6, |W_r| on Fig. 4) and a pass/fail mark per
curve.  Families of more than six curves (amplitudes) are coloured along a colour map with a
colour bar instead of a legend.

Every builder returns a FigureRecord with the axis labels read from the matplotlib objects
before the figure is closed, so a test can check units without looking at pixels.

Why one module of more than 400 lines: one short builder per figure (about twenty), all on the
same few helpers (colours, grids, the Bode pair, the save and its FigureRecord); split by figure
group, each part would import those helpers back and the report's list of figures would span files.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from generator.core.timebase import TICK_S as DT_S   # control period of the recorded traces
PASS, FAIL = "✓", "✗"
UNIT_RE = re.compile(r"\(([^()]+)\)\s*$")


@dataclass
class FigureRecord:
    name: str                      # file name, e.g. fig5_sensitivity_A.png
    caption: str                   # with the paper's figure number, or 'no figure in the paper'
    path: Path
    axes: list = field(default_factory=list)    # [{"x": label, "y": label}] or [{"colorbar": label}]
    checks: list = field(default_factory=list)  # one line per pass/fail verdict drawn on the figure

    def to_json(self) -> dict:
        return {"name": self.name, "caption": self.caption, "axes": self.axes, "checks": self.checks}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "legend.fontsize": 8,
                         "axes.grid": True, "grid.alpha": 0.3})
    return plt


def _shared_label(ax, axis: str) -> str:
    own = ax.get_xlabel() if axis == "x" else ax.get_ylabel()
    if own:
        return own
    group = ax.get_shared_x_axes() if axis == "x" else ax.get_shared_y_axes()
    for sib in group.get_siblings(ax):
        lab = sib.get_xlabel() if axis == "x" else sib.get_ylabel()
        if lab:
            return lab
    return ""


def axes_labels(fig) -> list[dict]:
    """Axis labels of every axes that shows data (a shared axis takes its sibling's label) and of
    every colour bar, as drawn."""
    out = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        cb = getattr(ax, "_colorbar", None)
        if cb is not None:
            out.append({"colorbar": ax.get_ylabel() if cb.orientation == "vertical" else ax.get_xlabel()})
            continue
        if not (ax.lines or ax.collections or ax.images):
            continue
        out.append({"x": _shared_label(ax, "x"), "y": _shared_label(ax, "y")})
    return out


def _save(plt, fig, out: Path, name: str, caption: str, checks=()) -> FigureRecord:
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    rec = FigureRecord(name, caption, path, axes_labels(fig), list(checks))
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return rec


def _amp_colours(amps):
    """A colour per amplitude along viridis (ordered: small dark, large bright), and the mappable
    for a colour bar in mm."""
    import matplotlib as mpl
    amps = np.asarray(sorted(amps), float)
    norm = mpl.colors.LogNorm(vmin=amps.min(), vmax=amps.max()) if amps.min() > 0 and amps.size > 1 \
        else mpl.colors.Normalize(vmin=amps.min(), vmax=amps.max() + 1e-9)
    cmap = mpl.colormaps["viridis"]
    sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
    return (lambda a: cmap(0.92 * norm(a))), sm


def _amp_colorbar(fig, sm, ax, amps):
    cb = fig.colorbar(sm, ax=ax, pad=0.02, fraction=0.05)
    cb.set_ticks(list(amps))
    cb.set_ticklabels([f"{a:g}" for a in amps])
    cb.minorticks_off()
    cb.set_label("reference amplitude (mm)")
    return cb


def _freq_z(num, den, omega, dt=DT_S):
    z = np.exp(1j * omega * dt)
    return np.polyval(num, z) / np.polyval(den, z)


def nominal_sensitivity(entry: dict, f_hz) -> np.ndarray:
    """|S_o| = |1 / (1 + P_o K)| of the discrete nominal loop at f_hz."""
    d, k = entry["nominal_plant"]["discrete"], entry["kfb_z"]
    w = 2 * np.pi * np.asarray(f_hz, float)
    return np.abs(1.0 / (1.0 + _freq_z(d["num"], d["den"], w, k["dt"]) * _freq_z(k["num"], k["den"], w, k["dt"])))


def inv_wp(entry: dict, f_hz, dt=DT_S) -> np.ndarray:
    """1/|W_p| of eq. (15) at physical frequency f_hz, through the design's w-plane map."""
    from sim.experiments.validate_suite import wp_magnitude
    return 1.0 / wp_magnitude(entry["break_frequency_rad_s"], dt)(f_hz)


# ---------------------------------------------------------------- Figs. 2-4 and the nominal loop

def _bode(out: Path, f, curves, ylabel: str, legend: tuple[int, str], title: str, name: str,
          caption: str) -> FigureRecord:
    """Magnitude (dB, floored at -60) over phase (deg, unwrapped) of each (response, colour, label)
    at frequencies f (Hz): the shape of Figs. 2 and 3."""
    plt = _plt()
    fig, (am, ap) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    for h, colour, label in curves:
        am.semilogx(f, 20 * np.log10(np.abs(h)), color=colour, label=label)
        ap.semilogx(f, np.degrees(np.unwrap(np.angle(h))), color=colour)
    am.set_ylabel(ylabel)
    ap.set_ylabel("phase (deg)")
    ap.set_xlabel("frequency (Hz)")
    am.set_xlim(f[0], f[-1])
    am.set_ylim(max(-60, am.get_ylim()[0]), None)
    am.legend(ncol=legend[0], title=legend[1])
    am.set_title(title)
    return _save(plt, fig, out, name, caption)


def fig2_frf(out: Path, frf) -> FigureRecord:
    colour, sm = _amp_colours(frf.amplitudes_mm)
    curves = [(frf.response[i], colour(a), f"{a:g} mm") for i, a in enumerate(frf.amplitudes_mm)]
    return _bode(out, frf.freqs_hz, curves, "|x_amLVDT / v_3m| (dB)", (3, "input amplitude"),
                 "Measured frequency responses of the rig, one per input amplitude", "fig2_frf.png",
                 "Fig. 2 analogue: measured frequency responses x_amLVDT / v_3m at 0.5-5 mm input")


def fig3_models(out: Path, frf, doc: dict) -> FigureRecord:
    from generator.design.fitting import freq_response
    f = frf.freqs_hz
    w = 2 * np.pi * f
    cmap = _plt().get_cmap("tab10")
    curves = []
    for i, (name, c) in enumerate(doc["controllers"].items()):
        lv = c["nominal_plant"]["lvdt_output"]
        curves.append((freq_response(lv["num"], lv["den"], w), cmap(i),
                       f"{name} ({', '.join(f'{a:g}' for a in c['range_amplitudes_mm'])} mm)"))
    return _bode(out, f, curves, "|P_o| (dB)", (2, "range (amplitudes)"),
                 "Nominal 8th-order models P_o, LVDT output, one per amplitude range", "fig3_models.png",
                 "Fig. 3 analogue: nominal plant models per amplitude range")


def _label_grid(axes, ylabel: str, xlabel: str = "frequency (Hz)") -> None:
    """Axis labels of a _grid: y on the left column, x on the bottom row."""
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in axes[-1]:
        ax.set_xlabel(xlabel)


def _grid(plt, n: int, figsize):
    cols = 3 if n > 4 else n
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, sharex=True, sharey=True, figsize=figsize, squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.tick_params(labelbottom=True)
    return fig, axes, flat[:n]


def complementary_sensitivity(c: dict, f_hz) -> np.ndarray:
    """|T_o| of the suite entry's nominal discrete loop (P_o, K) at f_hz: the factor |M T_o| < 1 of
    robust stability at a frequency where |W_r| does not bound the measured M."""
    from generator.design.plugins import closed_loop, freq_response_z
    pz, k = c["nominal_plant"]["discrete"], c["kfb_z"]
    t_num, t_den = closed_loop(pz["num"], pz["den"], k["num"], k["den"])
    return np.abs(freq_response_z(t_num, t_den, 2 * np.pi * np.asarray(f_hz, float) * DT_S))


def fig4_uncertainty(out: Path, doc: dict) -> FigureRecord:
    """M(w) (eq. 4, about the fitted nominal) and |W_r| per range, W_r >= M checked per range."""
    from generator.design.fitting import freq_response
    plt = _plt()
    items = list(doc["controllers"].items())
    fig, axes, flat = _grid(plt, len(items), (10, 5.8))
    checks = []
    for ax, (name, c) in zip(flat, items):
        f = np.asarray(c["uncertainty"]["freqs_hz"])
        m = np.asarray(c["uncertainty"]["m_fit"])
        wr = np.abs(freq_response(c["wr"]["num"], c["wr"]["den"], 2 * np.pi * f))
        fd = np.geomspace(f[0], f[-1], 400)
        ax.loglog(f, m, ".", ms=4, color="tab:blue", label="M (measured)")
        ax.loglog(fd, np.abs(freq_response(c["wr"]["num"], c["wr"]["den"], 2 * np.pi * fd)),
                  color="tab:red", label="|W_r|")
        short = wr < m * (1 - 1e-9)
        ok = not short.any()
        if ok:
            verdict = f"{PASS} |W_r| ≥ M at all {f.size} points"
        else:
            verdict = f"{FAIL} |W_r| < M at {int(short.sum())} points (worst {f[np.argmax(m / wr)]:.0f} Hz)"
            ax.loglog(f[short], m[short], "x", color="black")
            mt = float(np.max(m[short] * complementary_sensitivity(c, f[short])))
            verdict += (f"; there max |M T_o| = {mt:.3f} "
                        + ("< 1: robust stability holds at those points" if mt < 1 else "≥ 1: robust stability NOT shown"))
        ax.set_title(f"{name}: {verdict}", color="black" if ok else "tab:red")
        checks.append(f"Fig. 4 {name}: {verdict}")
        ax.set_xlim(f[0], f[-1])
    _label_grid(axes, "multiplicative uncertainty (-)")
    flat[0].legend(loc="upper left")
    fig.suptitle("Multiplicative uncertainty M(ω) of each range and its bound |W_r| (eq. 5)")
    return _save(plt, fig, out, "fig4_uncertainty.png",
                 "Fig. 4 analogue: multiplicative uncertainty M(ω) per range with the weight |W_r| that bounds it",
                 checks)


def fig_nominal_sensitivity(out: Path, doc: dict) -> FigureRecord:
    """|S_o| of each nominal loop under its 1/|W_p|: nominal performance |W_p S_o| < 1."""
    plt = _plt()
    items = list(doc["controllers"].items())
    fig, axes, flat = _grid(plt, len(items), (10, 5.8))
    f = np.geomspace(0.1, 500.0, 800)
    checks = []
    lo = np.inf
    for ax, (name, c) in zip(flat, items):
        s = nominal_sensitivity(c, f)
        iw = inv_wp(c, f)
        peak = float(np.max(s / iw))
        ok = peak < 1
        ax.loglog(f, s, color="tab:blue", label="|S_o| nominal")
        ax.loglog(f, iw, "--", color="tab:red", label="1/|W_p|")
        ax.plot(f[np.argmax(s / iw)], s[np.argmax(s / iw)], "o", mfc="none", color="black")
        verdict = f"{PASS if ok else FAIL} max |W_p S_o| = {peak:.3f}"
        ax.set_title(f"{name}: {verdict}", color="black" if ok else "tab:red")
        checks.append(f"nominal sensitivity {name}: {verdict}")
        lo = min(lo, s.min())
    flat[0].set_ylim(max(lo / 2, 1e-5), 10)
    flat[0].set_xlim(f[0], f[-1])
    _label_grid(axes, "magnitude (-)")
    flat[0].legend(loc="lower right")
    fig.suptitle("Nominal sensitivity |S_o| under 1/|W_p| (circle: where |W_p S_o| is largest)")
    return _save(plt, fig, out, "sensitivity.png",
                 "Nominal sensitivity of each design with 1/|W_p| (no figure in the paper; "
                 "the design's side of Figs. 5-6)", checks)


# ---------------------------------------------------------------- Figs. 5-7 (validation.json)

def fig_measured_sensitivity(out: Path, doc: dict, val: dict, name: str, fig_no: int) -> FigureRecord:
    """Measured |S| per reference amplitude with 1/|W_p| and the nominal |S_o| (Figs. 5-6)."""
    plt = _plt()
    entry = doc["controllers"][name]
    sens = val[name]["sensitivity"]
    amps = sorted(float(a) for a in sens)
    colour, sm = _amp_colours(amps)
    fig, ax = plt.subplots(figsize=(8, 4.8))
    checks, lo, hi = [], np.inf, 0.0
    fmin, fmax = np.inf, 0.0
    for a in amps:
        d = sens[next(k for k in sens if float(k) == a)]
        if d["unstable"]:
            checks.append(f"Fig. {fig_no} {name} {a:g} mm: {FAIL} unstable")
            continue
        f = np.asarray(d["freqs_hz"])
        s = np.asarray(d["s_mag"])
        ratio = s / inv_wp(entry, f)
        k = int(np.argmax(ratio))
        ok = d["peak_wp_s"] < 1
        ax.loglog(f, s, ".-", ms=3, lw=1.0, color=colour(a))
        ax.plot(f[k], s[k], "o" if ok else "X", ms=7, mfc="none" if ok else "tab:red",
                color=colour(a) if ok else "tab:red")
        checks.append(f"Fig. {fig_no} {name} {a:g} mm: {PASS if ok else FAIL} max |W_p S| = "
                      f"{d['peak_wp_s']:.3f} at {f[k]:.0f} Hz")
        lo, hi = min(lo, s.min()), max(hi, s.max())
        fmin, fmax = min(fmin, f[0]), max(fmax, f[-1])
    fd = np.geomspace(fmin, fmax, 600)
    ax.loglog(fd, inv_wp(entry, fd), "--", color="tab:red", lw=1.8, label="1/|W_p| (condition 11 bound)")
    ax.loglog(fd, nominal_sensitivity(entry, fd), ":", color="black", lw=1.4, label="nominal model |S_o|")
    ax.set_xlim(fmin, fmax)
    ax.set_ylim(lo / 2, hi * 2)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|S| = |e / r| (-)")
    _amp_colorbar(fig, sm, ax, amps)
    best = val[name]["max_allowable_amplitude_mm"]
    ax.set_title(f"Controller {name}: measured sensitivity per reference amplitude; condition (11) "
                 f"|W_p S| < 1 met up to {best:g} mm" if best is not None else
                 f"Controller {name}: measured sensitivity; condition (11) met at no amplitude")
    from matplotlib.lines import Line2D
    handles = ax.get_legend_handles_labels()[0] + [
        Line2D([], [], marker="o", ls="", mfc="none", color="grey", label=f"{PASS} worst point, |W_p S| < 1"),
        Line2D([], [], marker="X", ls="", color="tab:red", label=f"{FAIL} worst point, |W_p S| ≥ 1")]
    ax.legend(handles=handles, loc="lower right")
    cap = (f"Fig. {fig_no} analogue: sensitivity measured on the rig (swept sine on the reference), "
           f"controller {name}, at every reference amplitude of the validation, with 1/|W_p| and each curve's worst point of |W_p S| marked")
    return _save(plt, fig, out, f"fig{fig_no}_sensitivity_{name}.png", cap, checks)


def _settling_ms(y: np.ndarray, band: float = 0.05) -> float:
    outside = np.flatnonzero(np.abs(y - 1.0) > band)
    return 0.0 if outside.size == 0 else (outside[-1] + 1) * DT_S * 1e3


def fig7_steps(out: Path, val: dict, names=("A", "F")) -> FigureRecord:
    """Normalised step responses of A and F per amplitude, on a time axis set by their settling."""
    plt = _plt()
    names = [n for n in names if n in val]
    fig, axes = plt.subplots(1, len(names), figsize=(10, 4.2), sharey=True, squeeze=False)
    axes = axes[0]
    amps = sorted({float(a) for n in names for a in val[n]["steps"]})
    colour, sm = _amp_colours(amps)
    t_end, checks = 20.0, []
    for ax, n in zip(axes, names):
        unstable = []
        for a in amps:
            d = val[n]["steps"].get(next((k for k in val[n]["steps"] if float(k) == a), ""), None)
            if d is None:
                continue
            y = np.asarray(d["normalised"])
            t = DT_S * np.arange(y.size) * 1e3
            if d["unstable"]:
                unstable.append(f"{a:g}")
                ax.plot(t, y, "--", color="tab:red", lw=0.8)
                continue
            ax.plot(t, y, color=colour(a), lw=1.0)
            t_end = max(t_end, _settling_ms(y))
        ax.axhspan(0.95, 1.05, color="grey", alpha=0.12, lw=0)
        ax.set_title(f"Controller {n}" + (f": {FAIL} unstable at {', '.join(unstable)} mm" if unstable
                                           else f": {PASS} every step settles"))
        checks.append(f"Fig. 7 {n}: " + (f"unstable at {', '.join(unstable)} mm" if unstable else "all settle"))
        ax.set_xlabel("time after the step (ms)")
    t_end = min(300.0, 1.3 * t_end)
    for ax in axes:
        ax.set_xlim(0, t_end)
    axes[0].set_ylabel("position / step size (-)")
    shown = [np.asarray(d["normalised"])[: int(t_end / 1e3 / DT_S)] for n in names
             for d in val[n]["steps"].values() if not d["unstable"]]
    top = max((float(np.nanmax(y)) for y in shown if y.size), default=1.5)
    axes[0].set_ylim(-0.1, min(2.5, top + 0.1))
    _amp_colorbar(fig, sm, list(axes), amps)
    fig.suptitle(f"Normalised step responses (grey band: ±5 %; time axis to 1.3x the slowest settling, "
                 f"{t_end:.0f} ms of 300 ms recorded)")
    return _save(plt, fig, out, "fig7_steps.png",
                 "Fig. 7 analogue: normalised step responses per reference amplitude, controllers A and F",
                 checks)


# ---------------------------------------------------------------- Figs. 8-10, S_nom

def fig8_cam(out: Path, profile_m=None, rpm: float = 600.0) -> FigureRecord:
    """The cam profile and its speed and acceleration (spectral derivatives of the periodic profile)."""
    from generator.core.cam import CamReference, cam_kinematics
    plt = _plt()
    ref = CamReference(profile_m, rpm=rpm)
    x = ref.samples
    n = x.size
    k = np.fft.rfftfreq(n, 1.0 / n)
    w = 2 * np.pi * ref.rev_per_s * k
    spec = np.fft.rfft(x)
    v = np.fft.irfft(1j * w * spec, n)
    acc = np.fft.irfft(-(w ** 2) * spec, n)
    kin = cam_kinematics(x, ref.rev_per_s)
    ang = 360.0 * np.arange(n) / n
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    axes[0].plot(ang, x * 1e3)
    axes[0].set_ylabel("lift (mm)")
    axes[1].plot(ang, v)
    axes[1].set_ylabel("speed (m/s)")
    axes[2].plot(ang, acc)
    axes[2].set_ylabel("acceleration (m/s²)")
    axes[2].set_xlabel("spindle angle (deg)")
    axes[2].set_xlim(0, 360)
    axes[2].set_xticks(range(0, 361, 45))
    axes[0].set_title(f"Cam profile: {kin.max_disp_m * 1e3:.2f} mm lift, {kin.max_speed_m_s:.3f} m/s, "
                      f"{kin.max_accel_m_s2:.0f} m/s² at {rpm:g} r/min")
    return _save(plt, fig, out, "fig8_cam.png",
                 "Fig. 8 analogue: the reference trajectory (cam profile) with its speed and acceleration")


def fig_snom(out: Path, doc: dict, names=("A", "F")) -> FigureRecord:
    """|S_nom| of eq. (21) per plug-in combination: one panel per controller, in dB."""
    from generator.reference.controllers import plugin_designs

    from generator.design import plugins
    plt = _plt()
    names = [n for n in names if n in doc["controllers"]]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.8 * len(names) + 0.6), sharex=True, squeeze=False)
    axes = axes[:, 0]
    omega = np.linspace(1e-3, np.pi, 20000)
    f = omega / (2 * np.pi * DT_S)
    n_rev = doc.get("plugin_n_per_rev", 200)
    f_cam = 1.0 / (n_rev * DT_S)
    styles = (("fb", "tab:grey", 1.4), ("fb+rc", "tab:blue", 0.7), ("fb+rc+ff", "tab:orange", 0.7))
    checks = []
    for ax, name in zip(axes, names):
        e = doc["controllers"][name]
        rc, ff = plugin_designs(e, n_rev)
        des = plugins.PluginDesign(rc, "", 0.0, ff, 0.0)
        pz, k = e["nominal_plant"]["discrete"], e["kfb_z"]
        for (use_rc, use_ff), (lab, col, lw) in zip(((False, False), (True, False), (True, True)), styles):
            s = np.abs(plugins.s_nom_response(des, pz["num"], pz["den"], k["num"], k["den"], omega, use_rc, use_ff))
            ax.plot(f, 20 * np.log10(np.maximum(s, 1e-12)), color=col, lw=lw, label=lab)
            if use_rc:
                h = np.arange(1, int(0.5 / DT_S / f_cam)) * f_cam
                at = 20 * np.log10(np.maximum(np.abs(plugins.s_nom_response(
                    des, pz["num"], pz["den"], k["num"], k["den"], 2 * np.pi * h * DT_S, use_rc, use_ff)), 1e-12))
                deep = np.flatnonzero(at > -40.0)
                top = h[deep[0] - 1] if deep.size and deep[0] > 0 else (h[-1] if not deep.size else None)
                checks.append(f"S_nom {name} {lab}: " + (f"below -40 dB at every cam harmonic up to {top:g} Hz"
                                                         if top is not None else "above -40 dB at the first cam harmonic"))
        ax.axhline(0, color="black", lw=0.6)
        ax.set_ylim(-60, 15)
        ax.set_ylabel("|S_nom| (dB)")
        ax.set_title(f"Controller {name}: notches at the cam harmonics ({f_cam:g} Hz apart) "
                     "where the repetitive memory learns")
        ax.legend(loc="lower right", ncol=3)
    axes[-1].set_xlabel("frequency (Hz)")
    axes[-1].set_xlim(0, 500)
    return _save(plt, fig, out, "fig_snom.png",
                 "Nominal error transfer S_nom of eq. (21) per plug-in combination, A and F "
                 "(no figure in the paper; the axis is cut at -60 dB, the notches go deeper)", checks)


def _trace(traces, key: str):
    """One run's recorded error (m) from table3_traces.npz (sim.experiments.table3.trace_key), or None."""
    return None if traces is None or key not in traces.files else np.asarray(traces[key])


def fig9_pure_rc(out: Path, traces, n_rev: int = 200, rows=None) -> FigureRecord:
    from generator.reference.controllers import BASELINE
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.4))
    from sim.experiments.table3 import trace_key
    e = _trace(traces, trace_key({"controller": BASELINE, "scale": 1.0, "plugins": ["rc"]}))
    if e is not None:
        e = e.reshape(-1, n_rev) * 1e6
        ang = 360.0 * np.arange(n_rev) / n_rev
        ax.plot(ang, e[0], label="recorded cycle 1")
        ax.plot(ang, e[1], ":", label="recorded cycle 2")
        ax.legend(title=_metrics_label(rows, BASELINE, "rc").strip(" ()") or None)
    ax.set(xlabel="spindle angle (deg)", ylabel="tracking error (µm)", xlim=(0, 360),
           title="Pure repetitive control (repetitive loop on P_o of A, no K_fb), full scale")
    ax.set_xticks(range(0, 361, 45))
    return _save(plt, fig, out, "fig9_pure_rc.png",
                 "Fig. 9 analogue: error with pure repetitive control, two consecutive cycles at steady state")


def _metrics_label(rows, controller: str, plugins: str) -> str:
    """' (Table III: max 14.0 µm, RMS 3.80 µm)' from the run's Table III row (means over the five
    recorded cycles of each cycle's max and RMS), or ''."""
    r = next((r for r in rows or () if r["case"]["controller"] == controller and r["case"]["scale"] == 1.0
              and "+".join(r["case"]["plugins"]) == plugins and not r.get("unstable")), None)
    if r is None:
        return ""
    m = r["metrics"]
    return f" (Table III: max {m['max_um']:.1f} µm, RMS {m['rms_um']:.2f} µm)"


def fig10_errors(out: Path, traces, names=("A", "F"), n_rev: int = 200, rows=None) -> FigureRecord:
    from sim.experiments.table3 import trace_key
    plt = _plt()
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.8 * len(names) + 0.4), sharex=True,
                             sharey=True, squeeze=False)
    axes = axes[:, 0]
    ang = 360.0 * np.arange(n_rev) / n_rev
    for ax, name in zip(axes, names):
        for plugs, style in (("fb+rc", ":"), ("fb+rc+ff", "-")):
            e = _trace(traces, trace_key({"controller": name, "scale": 1.0, "plugins": plugs.split("+")}))
            if e is None:
                continue
            ax.plot(ang, e[:n_rev] * 1e6, style, label=plugs + _metrics_label(rows, name, plugs))
        ax.set(ylabel="tracking error (µm)", title=f"Case {name}, full scale: first recorded cycle "
                                                  "(Table III: means over the five)")
        ax.legend(loc="upper right")
    axes[-1].set_xlabel("spindle angle (deg)")
    axes[-1].set_xlim(0, 360)
    axes[-1].set_xticks(range(0, 361, 45))
    return _save(plt, fig, out, "fig10_errors.png",
                 "Fig. 10 analogue: tracking errors at full scale, H∞ feedback with repetitive control "
                 "(dotted) and with repetitive and feedforward control (solid), A and F")


def write_plots(frf, doc: dict, out_dir) -> list[Path]:
    """`hydracam design --plots`: Figs. 2-4 and the nominal sensitivity with 1/W_p, the report's figures."""
    out_dir = Path(out_dir)
    return [r.path for r in (fig2_frf(out_dir, frf), fig3_models(out_dir, frf, doc),
                             fig4_uncertainty(out_dir, doc), fig_nominal_sensitivity(out_dir, doc))]


def plot_validation(results: dict, out_dir, suite: dict) -> list[Path]:
    """`hydracam validate --plots`: Figs. 5-6 (measured |S| with 1/|W_p|) and Fig. 7, the report's figures."""
    out = Path(out_dir)
    recs = [fig_measured_sensitivity(out, suite, results, n, no) for n, no in (("A", 5), ("F", 6)) if n in results]
    recs.append(fig7_steps(out, results))
    return [r.path for r in recs]

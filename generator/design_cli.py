"""`hydracam design`: FRF file -> suite A-F (Table I printed, JSON written, optional plots)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sim.errors import InputError
from sim.frf import read_csv

from . import suite as suite_mod


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("design", help="robust-performance design of controllers A-F from FRF data")
    p.add_argument("--frf", required=True, help="FRF CSV (amplitude_mm,frequency_hz,real,imag)")
    p.add_argument("--out", default="build/suite.json", help="suite JSON to write")
    p.add_argument("--plots", default=None, help="directory for PNG figures (Figs. 2-4, sensitivity)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fit's multi-start")
    p.set_defaults(func=run)
    return p


def table_i(doc: dict) -> str:
    lines = ["range  amplitudes_mm          1/tau [rad/s]  rp_peak  order  stable"]
    for name, c in doc["controllers"].items():
        amps = ",".join(f"{a:g}" for a in c["range_amplitudes_mm"])
        lines.append(f"{name:5}  {amps:21}  {c['break_frequency_rad_s']:13.4f}  {c['rp_peak']:7.4f}  "
                     f"{c['order_full']:2d}->{c['order_kept']:<2d}  {'yes' if c['stable'] else 'no'}")
    return "\n".join(lines)


def run(args) -> int:
    path = Path(args.frf)
    if path.suffix.lower() != ".csv":
        raise InputError(f"{path}: expected an FRF .csv file")
    frf = read_csv(path)
    if frf.freqs_hz.size < 16:
        raise InputError(f"{path}: needs >= 16 frequency points, found {frf.freqs_hz.size}")
    from .ranges import RANGES
    missing = sorted({a for r in RANGES.values() for a in r} - set(np.round(frf.amplitudes_mm, 9)))
    if missing:
        raise InputError(f"{path}: no response at {', '.join(f'{a:g}' for a in missing)} mm "
                         f"(ranges A-F need 0.5, 1, 2, 3, 4, 5 mm)")
    doc = suite_mod.build_suite(frf)
    doc = suite_mod.write_suite(doc, args.out)
    print(table_i(doc))
    print(f"design time {doc['timing']['design_time_s']:.1f} s; suite written to {args.out}")
    if args.plots:
        write_plots(frf, doc, Path(args.plots))
        print(f"plots written to {args.plots}")
    return 0


def write_plots(frf, doc: dict, out_dir: Path) -> list[Path]:
    """Figs. 2-4 analogues and nominal sensitivity with 1/W_p, as PNGs (matplotlib Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import fitting, hinf
    out_dir.mkdir(parents=True, exist_ok=True)
    f = frf.freqs_hz
    w = 2 * np.pi * f
    written = []

    def bode(ax_m, ax_p, h, label, **kw):
        ax_m.semilogx(f, 20 * np.log10(np.abs(h)), label=label, **kw)
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(h))), **kw)

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig, (am, ap) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for i, a in enumerate(frf.amplitudes_mm):
        bode(am, ap, frf.response[i], f"{a:g} mm")
    am.set_ylabel("|x_amLVDT / v_3m| [dB]"); ap.set_ylabel("phase [deg]"); ap.set_xlabel("Hz")
    am.legend(); am.set_title("Measured frequency responses (Fig. 2)")
    save(fig, "fig2_frf.png")

    fig, (am, ap) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for name, c in doc["controllers"].items():
        lv = c["nominal_plant"]["lvdt_output"]
        bode(am, ap, fitting.freq_response(lv["num"], lv["den"], w), f"model {name}")
    am.set_ylabel("|P_o| [dB]"); ap.set_ylabel("phase [deg]"); ap.set_xlabel("Hz")
    am.legend(); am.set_title("Nominal 8th-order models, LVDT output (Fig. 3)")
    save(fig, "fig3_models.png")

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, c in doc["controllers"].items():
        line, = ax.loglog(f, c["uncertainty"]["m_fit"], ".", label=f"M {name}")
        ax.loglog(f, np.abs(fitting.freq_response(c["wr"]["num"], c["wr"]["den"], w)),
                  color=line.get_color(), label=f"|W_r| {name}")
    ax.set_xlabel("Hz"); ax.set_ylabel("multiplicative uncertainty")
    ax.legend(ncol=2, fontsize=7); ax.set_title("Uncertainty M(w) and W_r (Fig. 4)")
    save(fig, "fig4_uncertainty.png")

    fig, ax = plt.subplots(figsize=(7, 4.5))
    omega = np.logspace(-1, np.log10(0.999 * np.pi / hinf.T_S), 600)
    z = np.exp(1j * omega * hinf.T_S)
    for name, c in doc["controllers"].items():
        d = c["nominal_plant"]["discrete"]
        kz = c["kfb_z"]
        L = np.polyval(d["num"], z) / np.polyval(d["den"], z) * np.polyval(kz["num"], z) / np.polyval(kz["den"], z)
        line, = ax.loglog(omega / 2 / np.pi, np.abs(1 / (1 + L)), label=f"|S_o| {name}")
        wp = hinf.perf_weight(c["break_frequency_rad_s"]).freqresp(1j * hinf.nu_of_omega(omega))
        ax.loglog(omega / 2 / np.pi, 1 / np.abs(wp), "--", color=line.get_color(), label=f"1/|W_p| {name}")
    ax.set_xlabel("Hz"); ax.set_ylabel("magnitude"); ax.legend(ncol=2, fontsize=7)
    ax.set_title("Nominal sensitivity and 1/W_p")
    save(fig, "sensitivity.png")
    return written

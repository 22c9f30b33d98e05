"""The report's camming figures (issue 29, docs/camming.md): error against master speed and error
through the master ramp, drawn from the run's camming.json (sim.experiments.camming.camming_doc,
the same store cells tests/test_camming.py asserts on).  No figure runs a simulation."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import FigureRecord, _plt, _save

STYLE = {1.0: ("o", "-", "C0"), 0.1: ("s", "--", "C1")}


def _grid_note(doc: dict) -> str:
    rpms = doc["rpms"]
    step = sorted({round(b - a) for a, b in zip(rpms, rpms[1:])})
    return (f"{len(rpms)} speeds, {rpms[0]:g}-{rpms[-1]:g} r/min"
            + (f" in steps of {'/'.join(str(s) for s in step)} r/min" if step else ""))


def sweep_checks(doc: dict) -> list[str]:
    """One line per scale: issue 29's criterion (sim.experiments.camming.rises_as_it_slows) on
    this sweep's speeds within the rig's capacity."""
    from sim.experiments.camming import RISE_K_SE, RISE_RATIO, criterion_rows, rises_as_it_slows
    out = []
    for scale in sorted({r["scale"] for r in doc["sweep"]}, reverse=True):
        pairs = criterion_rows(doc["sweep"], scale)
        cap = next(r["capacity_rpm"] for r in doc["sweep"] if r["scale"] == scale)
        bad = rises_as_it_slows(pairs)
        head = (f"scale {scale:g}: RMS at most {RISE_RATIO:g}x the next faster speed's + {RISE_K_SE:g} s.e., "
                f"{len(pairs)} speeds within the rig's capacity ({cap:.0f} r/min)"
                + ("" if doc.get("full_grid") else ", on this coarse grid (the tests assert the 50 r/min one)"))
        if bad:
            out.append(f"✗ {head}: misses at " + "; ".join(f"{r0:g} r/min {m0:.2f} µm against {r1:g} r/min "
                                                             f"{m1:.2f} µm (limit {lim:.2f})"
                                                             for r0, m0, r1, m1, lim in bad))
        else:
            out.append(f"✓ {head}: holds")
    return out


def fig_speed_sweep(out: Path, doc: dict) -> FigureRecord:
    """RMS and max error against master speed, full and 1/10 scale: the 50-revolution means with
    their standard errors as bars; a run over the rig's capacity that failed (no steady state,
    error far beyond eq. 21) is an open marker at its five-revolution figures."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for scale in sorted({r["scale"] for r in doc["sweep"]}, reverse=True):
        mk, ls, col = STYLE.get(scale, ("^", "-.", "C2"))
        rows = sorted((r for r in doc["sweep"] if r["scale"] == scale), key=lambda r: r["rpm"])
        lng = [r for r in rows if r["long"]]
        rpm = np.array([r["rpm"] for r in lng])
        ax.errorbar(rpm, [r["long"]["rms_um_mean"] for r in lng], yerr=[r["long"]["rms_um_se"] for r in lng],
                    fmt=mk + ls, color=col, ms=4, capsize=3, label=f"RMS, scale {scale:g}")
        ax.errorbar(rpm, [r["long"]["max_um_mean"] for r in lng], yerr=[r["long"]["max_um_se"] for r in lng],
                    fmt=mk + ":", color=col, ms=3, capsize=2, alpha=0.55, label=f"max, scale {scale:g}")
        bad = [r for r in rows if not r["long"] and r["metrics"]]
        if bad:
            ax.plot([r["rpm"] for r in bad], [r["metrics"]["rms_um"] for r in bad], mk, mfc="none", color=col,
                    label=f"failed over capacity, scale {scale:g} (5-rev RMS)")
        cap = rows[0]["capacity_rpm"]
        if rpm.size and cap < rpm.max():
            ax.axvline(cap, color=col, lw=0.8, ls="-.", alpha=0.7)
            ax.annotate(f"rig capacity, scale {scale:g}: {cap:.0f} r/min", (cap, 0.98), xycoords=("data", "axes fraction"),
                        rotation=90, va="top", ha="right", fontsize=7, color=col)
    ax.set_yscale("log")
    ax.set(xlabel="master speed (r/min)", ylabel="tracking error (µm)",
           title=f"{doc['controller']}, fb+rc+ff, {doc['engine']} engine, seed {doc['seed']}: "
                 f"{doc['long_cycles']}-revolution means ± s.e.")
    ax.legend(fontsize=7, loc="upper left")
    return _save(plt, fig, out, "fig_camming_speed.png",
                 f"Error against master speed ({_grid_note(doc)}; no figure in the paper, which runs "
                 "600 r/min only)", sweep_checks(doc))


def ramp_checks(doc: dict) -> list[str]:
    from sim.experiments.camming import ramp_settling
    ramp = doc["ramp"]
    if ramp["reason"]:
        return [f"✗ the ramp run stopped: {ramp['reason']}"]
    steady = doc["steady_600"]["long"]["rms_um_mean"]
    s = ramp_settling(ramp, steady)
    a, b = s["after_revs"]
    mark = "✓" if s["ratio_to_steady"] <= 1.1 else "✗"
    return [f"largest RMS a revolution through the ramp: {s['through_max_rms_um']:.1f} µm",
            f"{mark} revolutions {a}-{b - 1} after the ramp: {s['after_rms_um']:.2f} µm RMS, "
            f"{s['ratio_to_steady']:.2f}x the steady 50-revolution mean at 600 r/min ({steady:.2f} µm; within 10 % asked)"]


def fig_ramp(out: Path, doc: dict) -> FigureRecord:
    ramp = doc["ramp"]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    rev = np.arange(len(ramp["rms_um"]))
    ax.plot(rev, ramp["rms_um"], label="RMS a revolution")
    ax.plot(rev, ramp["max_um"], alpha=0.5, label="max a revolution")
    ax.axvspan(ramp["ramp_start_rev"], ramp["ramp_end_rev"], color="0.9", label=f"ramp ({ramp['profile']})")
    steady = doc["steady_600"]["long"]["rms_um_mean"]
    ax.axhline(1.1 * steady, color="k", ls=":", lw=0.8, label="1.1 x steady RMS at 600 r/min")
    ax.set_yscale("log")
    ax.set(xlabel="master angle (rev)", ylabel="tracking error (µm)",
           title=f"{ramp['controller']}, full scale, {ramp['engine']} engine: error through the master ramp")
    ax.legend(fontsize=7)
    return _save(plt, fig, out, "fig_camming_ramp.png",
                 "Error through the master ramp 300 -> 600 r/min in 10 s, after 10 s at 300 r/min "
                 "(no figure in the paper)", ramp_checks(doc))


def sweep_md(doc: dict) -> str:
    """The sweep as a table: per speed, the 50-revolution RMS ± s.e. and max at each scale."""
    from sim.experiments.table3 import whole_ticks

    from .mdtables import md_table
    scales = sorted({r["scale"] for r in doc["sweep"]}, reverse=True)
    by = {(r["scale"], r["rpm"]): r for r in doc["sweep"]}

    def cell(r):
        if r is None:
            return "-"
        if r["long"]:
            return f"{r['long']['rms_um_mean']:.2f} ± {r['long']['rms_um_se']:.2f} / {r['long']['max_um_mean']:.1f}"
        return f"({r['metrics']['rms_um']:.0f} / {r['metrics']['max_um']:.0f}) failed" if r["metrics"] else r["reason"]
    head = ["r/min", *(f"scale {s:g}: RMS ± s.e. / max (µm)" for s in scales)]
    rows = [[f"{rpm:g}" + ("" if whole_ticks(rpm) else "*"),
             *(cell(by.get((s, rpm))) for s in scales)] for rpm in doc["rpms"]]
    return md_table(head, rows, "r" + "r" * len(scales))

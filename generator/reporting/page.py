"""report.md and report.html of a run, from the files its stages wrote.

Reads (all under the run's out dir): frf.csv, suite.json, validation.json, table3.json,
table3_traces.npz, firmware.json, camming.json (the speed sweep and master ramp, if run).  Runs
no simulation.  The Markdown is rendered to HTML by markdown-it-py (CommonMark with GFM tables,
inline HTML allowed for <small> and <br>).
"""
from __future__ import annotations

import json
from pathlib import Path

from . import figures as F
from . import mdtables as T

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;
     color:#222;line-height:1.4}
h1{font-size:1.6em}h2{margin-top:1.8em;border-bottom:1px solid #ddd;padding-bottom:.2em}h3{font-size:1.05em}
table{border-collapse:collapse;font-size:13px;margin:.6em 0}
td,th{border:1px solid #ccc;padding:3px 7px}th{background:#f3f3f3}
td small,th small{font-size:80%;color:#666}
.t3 td:nth-child(2n+3),.t3 th:nth-child(2n+3){color:#777;background:#fafafa}
.t3 td:nth-child(2n+3) small{color:#999}
.t3 td:last-child{color:#222;background:none}
.t3 strong{color:#0a5f1e}
.paper-cols td:nth-child(4),.paper-cols td:nth-child(8){color:#777;background:#fafafa}
figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.92em;color:#333;margin-top:.3em}
.checks{font-size:.85em;color:#444;margin:.2em 0 0 0;padding-left:1.2em}
code{font-size:90%}
"""


def md_to_html(md: str, title: str = "hydracam demo report") -> str:
    from markdown_it import MarkdownIt
    body = MarkdownIt("commonmark", {"html": True}).enable("table").render(md)
    return (f"<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title>"
            f"<style>{CSS}</style></head>\n<body>\n{body}</body></html>\n")


def load_run(out: Path) -> dict:
    """Every result file of the run (missing optional ones as None)."""
    import numpy as np

    from generator.core.frf import read_csv
    out = Path(out)

    def js(name):
        p = out / name
        return json.loads(p.read_text()) if p.exists() else None
    val = js("validation.json")
    traces = out / "table3_traces.npz"
    return {"frf": read_csv(out / "frf.csv"), "suite": js("suite.json"),
            "validation": val["controllers"] if val else None, "table3": js("table3.json"),
            "traces": np.load(traces) if traces.exists() else None, "firmware": js("firmware.json") or [],
            "verification": js("suite.verify.json"), "camming": js("camming.json")}


def make_figures(out: Path, run: dict, cam_profile_m=None) -> list[F.FigureRecord]:
    figs = out / "figures"
    doc, val = run["suite"], run["validation"]
    recs = [F.fig2_frf(figs, run["frf"]), F.fig3_models(figs, run["frf"], doc),
            F.fig4_uncertainty(figs, doc), F.fig_nominal_sensitivity(figs, doc)]
    if val:
        for name, no in (("A", 5), ("F", 6)):
            if name in val and name in doc["controllers"]:
                recs.append(F.fig_measured_sensitivity(figs, doc, val, name, no))
        recs.append(F.fig7_steps(figs, val))
    recs.append(F.fig8_cam(figs, cam_profile_m))
    recs.append(F.fig_snom(figs, doc))
    if run["traces"] is not None:
        n_rev = doc.get("plugin_n_per_rev", 200)
        rows = run["table3"]["rows"] if run["table3"] else None
        recs += [F.fig9_pure_rc(figs, run["traces"], n_rev, rows),
                 F.fig10_errors(figs, run["traces"], n_rev=n_rev, rows=rows)]
    if run.get("camming"):
        from . import camfigures
        recs += [camfigures.fig_speed_sweep(figs, run["camming"]), camfigures.fig_ramp(figs, run["camming"])]
    return recs


def sensitivity_peak_note(val: dict, name: str, explain: bool = False) -> str:
    """Where the measured |S| peaks at each amplitude.  With explain: why one curve can rise above
    its neighbour near the peak (the peak moves down in frequency as the amplitude grows, and the
    sweep's grid samples it at different places), from this run's curves."""
    sens = val[name]["sensitivity"]
    peaks = []
    for a in sorted(sens, key=float):
        d = sens[a]
        if d["unstable"]:
            continue
        k = max(range(len(d["s_mag"])), key=lambda i: d["s_mag"][i])
        peaks.append((float(a), d["s_mag"][k], d["freqs_hz"][k], d["freqs_hz"]))
    head = (f"Peak of the measured |S| per amplitude ({name}): "
            + "; ".join(f"{a:g} mm: {s:.2f} at {f:.0f} Hz" for a, s, f, _ in peaks) + ".")
    if not explain or len(peaks) < 2:
        return head
    a, _, f_pk, grid = peaks[-1]
    near = [f for f in grid if f_pk / 1.3 <= f <= f_pk * 1.3]
    return (head + " With a valve whose flow gain is lower in its null (the default rig's), the "
            "larger the amplitude, the more of each cycle the spool spends outside the null (higher "
            "flow gain) and the more the orifice law lags, so the loop nears -180 deg at a lower "
            f"frequency: the sensitivity peak moves down in frequency. The sweep has {len(grid)} "
            f"points from {grid[0]:.0f} to {grid[-1]:.0f} Hz (the dots), near the peak only "
            f"{', '.join(f'{f:.0f}' for f in near)} Hz: where the peak moves past a point, one curve "
            f"rises above its neighbour there (here the {a:g} mm curve at {f_pk:.0f} Hz), which looks "
            "like a jump but is the peak sampled at a different place. 1/|W_p| is not small there, so "
            "this peak is where condition (11) can fail first at large amplitudes.")


def report_markdown(run: dict, recs: list[F.FigureRecord], meta: dict) -> str:
    doc, val, t3 = run["suite"], run["validation"], run["table3"]
    md = ["# hydracam demo report", "",
          f"Rig: {meta['rig']}, digest `{meta['rig_digest']}`. Cam: {meta['cam']}. Seed {meta['seed']}. "
          f"Suite hash `{doc['content_hash'][:16]}…`."
          + (f" Table III engine: {t3['engine']}." if t3 else ""), ""]
    if meta.get("times"):
        md += ["Stage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in meta["times"].items()) + ".", ""]
    md += ["Numbers labelled *paper* are the paper's own (grey columns); everything else was measured "
           "in this run. Lengths are in µm unless a column says otherwise.", "",
           "## Table I: robust performance design limits", "", T.table1_md(doc, val), ""]
    if val:
        md += ["## Table II: RMS difference of each normalised step response from the 0.1 mm one", "",
               "Ours, with the paper's value in brackets (dimensionless: the responses are divided by "
               "the step size).", "", T.table2_md(val), ""]
    if t3:
        md += ["## Table III: cam tracking error (µm)", "", T.table3_notes(t3), ""]
        for key, _, _, what, letter in T.T3_METRICS:
            md += [f"### Table III{letter}: {what} (µm)", "", T.table3_metric_md(t3, key), ""]
        md += ["### Pure repetitive baseline and the Fig. 10 ablations (full scale)", "", T.ablations_md(t3), ""]
    if run.get("camming"):
        md += ["## Electronic camming at other master speeds", "", camming_md(run["camming"]), ""]
    fam = conditions_md(doc)
    if fam:
        md += ["## The design's data per operating condition", "", fam, ""]
    if run.get("verification"):
        md += ["## Verification against the tolerance spec", "", verification_md(run["verification"]), ""]
    md += ["## Firmware", "", "Flash = text + data, RAM = data + bss, from the size tool on what each "
           "target's Makefile builds (the linked image on the board, the controller library "
           "elsewhere). " + T.ring_note(), "", T.firmware_md(run["firmware"]), "", "## Figures", ""]
    for r in recs:
        md += [f"### {r.caption}", "", f"![{r.caption}](figures/{r.name})", ""]
        if r.name.startswith(("fig5_sensitivity_", "fig6_sensitivity_")):
            md += [sensitivity_peak_note(run["validation"], r.name.rsplit("_", 1)[1][:-4],
                                         explain=r.name.startswith("fig6")), ""]
        if r.checks:
            md += [f"- {c}" for c in r.checks] + [""]
    return "\n".join(md) + "\n"


def camming_md(cm: dict) -> str:
    """The speed sweep's table and what it is (camming.json: sim.experiments.camming.camming_doc)."""
    from .camfigures import sweep_md
    grid = ("the tests' grid" if cm.get("full_grid") else
            "a coarse grid of the tests' 250-900 r/min in 50 r/min steps (tests/test_camming.py asserts the fine one)")
    return (f"{cm['controller']} with fb+rc+ff on the {cm['engine']} engine (the build that ships), seed "
            f"{cm['seed']}, at each master speed of {grid}: after steady state, the means over "
            f"{cm['long_cycles']} revolutions with their standard errors, and the mean of each revolution's "
            "maximum. * a revolution of no whole number of ticks (the master-lag memory on the dense table). "
            "A run over the rig's force or flow capacity that failed shows its five-revolution figures in "
            "brackets. Figures: error against master speed, and through the 300 -> 600 r/min ramp.\n\n"
            + sweep_md(cm))


def conditions_md(doc: dict) -> str:
    """Per controller designed over several operating conditions: the largest deviation M of
    each condition's responses from the nominal model (the family the range covers), or ''."""
    rows = [(n, c) for n, c in doc["controllers"].items() if c.get("conditions")]
    if not rows:
        return ""
    labels = list(dict.fromkeys(k for _, c in rows for k in c["conditions"]))
    head = "| controller | 1/tau (rad/s) | " + " | ".join(f"max M at {k}" for k in labels) + " |"
    out = ["Each range covers every response at every condition in M(w) and W_r.", "", head,
           "|" + "---|" * (len(labels) + 2)]
    for n, c in rows:
        cells = " | ".join(f"{c['conditions'][k]['max_m']:.3f}" if k in c["conditions"] else "-" for k in labels)
        out.append(f"| {n} | {c['break_frequency_rad_s']:.4f} | {cells} |")
    return "\n".join(out)


def verification_md(v: dict) -> str:
    """The verification's table: per controller and scale the stable share, the share meeting the
    paper's figures, the worst rigs; then the corner rigs and the criteria."""
    out = [f"`hydracam verify`: {v['samples']} rigs of `{v['spec']}` (seed {v['seed']}), "
           f"{'**passed**' if v['passed'] else '**failed**'}.", "",
           "| controller | scale | rigs | stable | meets the paper | worst rigs (error RMS, status) |", "|---|---|---|---|---|---|"]
    for g in v["groups"]:
        worst = "; ".join(f"case {w['case']}: {'-' if w['size_rms_um'] is None else format(w['size_rms_um'], '.0f')} um "
                          f"{w['status']} ({', '.join(f'{k} {x:.3g}' for k, x in w['values'].items())})"
                          for w in g.get("worst", []))
        pct = (lambda x: "-" if x is None else f"{100 * x:.0f} %")
        out.append(f"| {g['controller']} | {g['scale']:g} | {g['n']} | {pct(g['stable_fraction'])} | "
                   f"{pct(g['meets_paper_fraction'])} | {worst} |")
    out += ["", "| corner rig | scale | status | max / RMS (um) |", "|---|---|---|---|"]
    for r in v["corners"]:
        size = ("-" if r.get("size_rms_um") is None else f"{r['size_max_um']:.1f} / {r['size_rms_um']:.2f}")
        out.append(f"| {r['row']} ({r['cause']}) | {r['scale']:g} | {r['status']} | {size} |")
    out += [""] + [f"- {'holds' if x['holds'] else '**fails**'}: {x['what']} ({100 * x['figure']:.0f} %)"
                   for x in v["criteria"]]
    return "\n".join(out)


def run_stamp(jobs=None) -> dict:
    """When and on what the run's times were taken (a timing without its machine is no figure);
    jobs: the worker processes the run used (None: one per core)."""
    import os
    import platform
    from datetime import datetime, timezone
    return {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                        "cpus": os.cpu_count(), "python": platform.python_version()},
            "load_average": [round(x, 2) for x in os.getloadavg()], "jobs": jobs or os.cpu_count()}


def write_report(out: Path, *, rig=None, cam=None, seed: int = 0, times=None, jobs=None) -> dict:
    """Figures, report.md, report.html and report.json of the run in out (the result files only)."""
    from sim.rigparams import load_rig

    from generator.core.cam import load_cam_csv, points_per_rev
    out = Path(out)
    run = load_run(out)
    profile = load_cam_csv(cam, points_per_rev(600.0)) if cam else None
    recs = make_figures(out, run, profile)
    meta = {"rig": rig or "embedded default (sim/rigs/default.toml)", "rig_digest": load_rig(rig).digest(),
            "cam": cam or "synthesised lobe", "seed": seed, "times": times or {}}
    md = report_markdown(run, recs, meta)
    md_path, html_path = out / "report.md", out / "report.html"
    md_path.write_text(md)
    html_path.write_text(md_to_html(md))
    (out / "report.json").write_text(json.dumps(
        {"figures": [r.to_json() for r in recs], "times": meta["times"], "run": run_stamp(jobs)},
        indent=1, ensure_ascii=False))
    return {"md": md_path, "html": html_path, "figures": recs}

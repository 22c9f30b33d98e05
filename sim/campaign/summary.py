"""Campaign summary: per controller and scale, stability, the paper's figures, percentiles, the
parameters the error depends on (Spearman rank correlation), PNG figures and an HTML page.

"Meets the paper" compares each case with the paper's Table III cell of the same controller and
scale (generator.core.paper.TABLE3: 26 / 6.8 / 4.6 um max / RMS / cycle-to-cycle for F at full
scale): max, RMS and cycle-to-cycle all at or below the paper's means.  Fractions are of all the
group's cases (an unstable or faulted rig neither stays stable nor meets the figures); the
percentiles and correlations are over the cases that ran to the end ("ok").
"""
from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

PERCENTILES = (5, 50, 95)
FIG_METRICS = ("max_um", "rms_um", "c2c_um")


def paper_target(controller: str, scale: float):
    """(max, rms, c2c) um of the paper's Table III cell, or None where the paper has none."""
    from generator.core.paper import TABLE3 as PAPER_TABLE3
    cell = PAPER_TABLE3.get(scale, {}).get(controller)
    return None if cell is None else (float(cell[0]), float(cell[2]), float(cell[4]))


def hydraulic_frequency_hz(v: dict) -> np.ndarray:
    """Hydraulic natural frequency at mid-stroke (Merritt ch. 6): both chambers of volume
    V0 = v_dead + A half_stroke in series with the mass, omega_h = sqrt(2 beta A^2 / (V0 M)).
    Bulk modulus and mass act on the loop through it, so it is correlated as a derived quantity."""
    a = v["actuator_area"]
    v0 = v["hydraulics_v_dead"] + a * v["actuator_half_stroke"]
    return np.sqrt(2 * v["hydraulics_beta"] * a ** 2 / (v0 * v["actuator_mass"])) / (2 * np.pi)


# derived quantities: name -> (the rig parameters it depends on, function of the values)
DERIVED = {"f_h_hz": (("hydraulics_beta", "actuator_area", "hydraulics_v_dead", "actuator_half_stroke",
                       "actuator_mass"), hydraulic_frequency_hz)}


def _columns(table, manifest: dict) -> tuple[dict, list[str]]:
    """Columns of the table as arrays, plus the derived quantities of the varied parameters;
    the names to correlate (parameters, then derived)."""
    cols = {n: np.asarray(table.column(n).to_pylist(), dtype=object) for n in table.column_names}
    names = [p for p in manifest["parameters"] if p not in DERIVED]
    nominal = manifest.get("rig_values") or {}
    for name, (inputs, fn) in DERIVED.items():
        if nominal and any(i in names for i in inputs):
            vals = {i: (cols[i].astype(float) if i in cols else np.full(table.num_rows, nominal[i]))
                    for i in inputs}
            cols[name] = fn(vals).astype(object)
            names.append(name)
    return cols, names


def _spearman(x: np.ndarray, y: np.ndarray):
    from scipy.stats import spearmanr
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None, None
    r = spearmanr(x, y)
    return float(r.statistic), float(r.pvalue)


def summarize(table, manifest: dict) -> dict:
    """The summary document (JSON-ready) of a results table."""
    cols, params = _columns(table, manifest)
    groups = []
    for ctrl in manifest["controllers"]:
        for scale in manifest["scales"]:
            sel = (cols["controller"] == ctrl) & (cols["scale"].astype(float) == scale)
            n = int(sel.sum())
            status = cols["status"][sel]
            ok = sel & (cols["status"] == "ok")
            stable = ok                      # ran to the end: no divergence, no fault, no error
            target = paper_target(ctrl, scale)
            g = {"controller": ctrl, "scale": scale, "n": n,
                 "status": {s: int((status == s).sum()) for s in sorted(set(status))},
                 "stable_fraction": (float(stable.sum()) / n) if n else None,
                 "paper_target_um": target}
            m = {k: cols[k][ok].astype(float) for k in FIG_METRICS}
            if target is not None and n:
                meets = (m["max_um"] <= target[0]) & (m["rms_um"] <= target[1]) & (m["c2c_um"] <= target[2])
                g["meets_paper_fraction"] = float(meets.sum()) / n
            else:
                g["meets_paper_fraction"] = None
            g["percentiles_um"] = {k: ({str(p): float(np.percentile(v, p)) for p in PERCENTILES} if v.size else None)
                                   for k, v in m.items()}
            corr = {}
            for p in params:
                x = cols[p][ok].astype(float)
                corr[p] = {}
                for k in ("rms_um", "max_um"):
                    rho, pv = _spearman(x, m[k])
                    corr[p][k] = {"rho": rho, "p": pv}
            g["spearman"] = corr
            g["worst"] = _worst(cols, sel, params)
            ranked = sorted((p for p in params if corr[p]["rms_um"]["rho"] is not None),
                            key=lambda p: -abs(corr[p]["rms_um"]["rho"]))
            g["strongest"] = ranked[0] if ranked else None
            groups.append(g)
    return {"schema": "hydracam-campaign-summary/1", "name": manifest["name"], "identity": manifest["identity"],
            "n_cases": int(table.num_rows), "parameters": params, "dists": manifest["dists"],
            "rig_values": manifest.get("rig_values"), "groups": groups}


WORST = 3


def _worst(cols: dict, sel, params) -> list[dict]:
    """The WORST cases of a group by the size of their error (size_rms_um; an unstable case
    without a size, e.g. diverged before a whole cycle, first), with their drawn parameters."""
    idx = np.flatnonzero(sel)
    if "size_rms_um" not in cols or not idx.size:
        return []
    size = np.array([np.inf if v is None else float(v) for v in cols["size_rms_um"][idx]])
    order = idx[np.argsort(-size, kind="stable")][:WORST]
    out = []
    for i in order:
        v = cols["size_rms_um"][i]
        out.append({"case": int(cols["case"][i]), "status": str(cols["status"][i]),
                    "reason": str(cols["reason"][i] or ""),
                    "size_rms_um": None if v is None else float(v),
                    "values": {p: float(cols[p][i]) for p in params if p in cols}})
    return out


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def format_summary(doc: dict) -> str:
    lines = [f"campaign {doc['name']}: {doc['n_cases']} cases"]
    for g in doc["groups"]:
        t = g["paper_target_um"]
        tt = f" (paper {t[0]:g}/{t[1]:g}/{t[2]:g} um)" if t else ""
        p = g["percentiles_um"]["rms_um"]
        rms = f"RMS p5/p50/p95 {p['5']:.2f}/{p['50']:.2f}/{p['95']:.2f} um" if p else "RMS -"
        pm = g["percentiles_um"]["max_um"]
        mx = f"max p50/p95 {pm['50']:.1f}/{pm['95']:.1f} um" if pm else "max -"
        s = g["strongest"]
        strong = (f"; RMS follows {s} (rho {g['spearman'][s]['rms_um']['rho']:+.2f})" if s else "")
        lines.append(f"  {g['controller']} x{g['scale']:g}: {g['n']} cases, stable {_pct(g['stable_fraction'])}, "
                     f"meets the paper{tt} {_pct(g['meets_paper_fraction'])}; {rms}, {mx}{strong}")
        bad = {k: v for k, v in g["status"].items() if k != "ok"}
        if bad:
            lines.append("    " + ", ".join(f"{v} {k}" for k, v in bad.items()))
            for w in g.get("worst", []):
                if w["status"] == "ok":
                    continue
                vals = ", ".join(f"{k} {v:.4g}" for k, v in w["values"].items())
                size = "-" if w["size_rms_um"] is None else f"{w['size_rms_um']:.0f} um RMS"
                lines.append(f"    worst: case {w['case']} {w['status']} ({size}): {vals}")
    return "\n".join(lines)


def _label(g: dict) -> str:
    return f"{g['controller']} x{g['scale']:g}"


def figures(table, doc: dict, out: Path) -> list[Path]:
    """hist_rms.png, scatter.png, correlations.png in out (matplotlib, Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    cols, params = _columns(table, doc)
    groups = doc["groups"]
    nominal = {d["name"]: d["nominal"] for d in doc["dists"]}
    if doc.get("rig_values"):
        for name, (_, fn) in DERIVED.items():
            nominal[name] = float(fn(doc["rig_values"]))

    def sel_ok(g):
        return (cols["controller"] == g["controller"]) & (cols["scale"].astype(float) == g["scale"]) & \
            (cols["status"] == "ok")

    paths = []
    ctrls = list(dict.fromkeys(g["controller"] for g in groups))
    scales = list(dict.fromkeys(g["scale"] for g in groups))
    fig, axes = plt.subplots(len(ctrls), len(scales), figsize=(3.2 * len(scales), 2.4 * len(ctrls)),
                             squeeze=False, constrained_layout=True)
    for g in groups:
        ax = axes[ctrls.index(g["controller"])][scales.index(g["scale"])]
        v = cols["rms_um"][sel_ok(g)].astype(float)
        v = v[v > 0]
        if v.size:                    # log bins: a rig that oscillates is 100x off, not 10 %
            lo, hi = np.log10(v.min()), np.log10(v.max())
            bins = np.logspace(lo - 0.05, hi + 0.05, max(5, min(30, v.size // 3)) + 1)
            ax.hist(v, bins=bins, color="#4878a8")
            ax.set_xscale("log")
        if g["paper_target_um"]:
            ax.axvline(g["paper_target_um"][1], color="#c03030", ls="--", lw=1, label="paper RMS")
            ax.legend(fontsize=7, loc="upper right")
        ax.set_title(f"{_label(g)}: stable {_pct(g['stable_fraction'])}, "
                     f"meets the paper {_pct(g['meets_paper_fraction'])}", fontsize=8)
        ax.set_xlabel("RMS error (um)", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{doc['name']}: RMS tracking error over the drawn rigs", fontsize=10)
    paths.append(out / "hist_rms.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    if params:
        ncol = min(len(params), 4)
        nrow = math.ceil(len(params) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.0 * ncol, 2.5 * nrow), squeeze=False,
                                 constrained_layout=True)
        for i, p in enumerate(params):
            ax = axes[i // ncol][i % ncol]
            for g in groups:
                s = sel_ok(g)
                x = 100 * (cols[p][s].astype(float) / nominal[p] - 1) if nominal.get(p) else cols[p][s].astype(float)
                ax.scatter(x, cols["rms_um"][s].astype(float), s=8, label=_label(g))
            ax.set_xlabel(f"{p} (% off the rig file's value)", fontsize=7)
            ax.set_ylabel("RMS error (um)", fontsize=7)
            ax.set_yscale("log")
            ax.tick_params(labelsize=7)
        for j in range(len(params), nrow * ncol):
            axes[j // ncol][j % ncol].axis("off")
        axes[0][0].legend(fontsize=6, loc="best")
        fig.suptitle(f"{doc['name']}: RMS error against each drawn parameter", fontsize=10)
        paths.append(out / "scatter.png")
        fig.savefig(paths[-1], dpi=90)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(6.4, 0.5 + 0.45 * len(params) * max(1, len(groups)) / 2),
                               constrained_layout=True)
        h = 0.8 / max(len(groups), 1)
        for k, g in enumerate(groups):
            rho = [g["spearman"][p]["rms_um"]["rho"] or 0.0 for p in params]
            ax.barh(np.arange(len(params)) + k * h, rho, height=h, label=_label(g))
        ax.set_yticks(np.arange(len(params)) + 0.4 - h / 2, params, fontsize=7)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-1, 1)
        ax.set_xlabel("Spearman rank correlation with the RMS error", fontsize=8)
        ax.legend(fontsize=7)
        paths.append(out / "correlations.png")
        fig.savefig(paths[-1], dpi=90)
        plt.close(fig)
    return paths


def write_report(table, doc: dict, out: Path, sessions: list[dict] | None = None) -> Path:
    """summary.json, figures/*.png and report.html in out."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    from sim.verdicts import ERROR_FACTOR as VERDICT_FACTOR, ERROR_FLOOR_M
    VERDICT_FLOOR_UM = ERROR_FLOOR_M * 1e6
    pngs = figures(table, doc, out / "figures")
    e = html.escape
    rows = []
    for g in doc["groups"]:
        t = g["paper_target_um"]
        pct = g["percentiles_um"]
        cells = "".join(
            f"<td>{'-' if pct[k] is None else ' / '.join(f'{pct[k][str(p)]:.2f}' for p in PERCENTILES)}</td>"
            for k in FIG_METRICS)
        rows.append(f"<tr><td>{e(g['controller'])}</td><td>{g['scale']:g}</td><td>{g['n']}</td>"
                    f"<td>{_pct(g['stable_fraction'])}</td>"
                    f"<td>{'-' if not t else f'{t[0]:g} / {t[1]:g} / {t[2]:g}'}</td>"
                    f"<td>{_pct(g['meets_paper_fraction'])}</td>{cells}"
                    f"<td>{e(', '.join(f'{v} {k}' for k, v in g['status'].items()))}</td></tr>")
    corr_rows = []
    for p in doc["parameters"]:
        cells = "".join(
            "<td>" + ("-" if g["spearman"][p]["rms_um"]["rho"] is None else
                      f"{g['spearman'][p]['rms_um']['rho']:+.2f} (p {g['spearman'][p]['rms_um']['p']:.2g})") + "</td>"
            for g in doc["groups"])
        corr_rows.append(f"<tr><td>{e(p)}</td>{cells}</tr>")
    def num(v):
        return "" if v is None else f"{v:g}"

    dist_rows = "".join(
        f"<tr><td>{e(d['name'])}</td><td>{e(d['dist'])}</td><td>{e(d['kind'])}</td><td>{num(d['nominal'])}</td>"
        f"<td>{num(d['low'])}</td><td>{num(d['high'])}</td><td>{num(d['mean'])}</td><td>{num(d['std'])}</td>"
        f"<td>{e(d['unit'])}</td></tr>"
        for d in doc["dists"])
    cols = {n: table.column(n).to_pylist() for n in ("case", "controller", "scale", "status", "reason")}
    bad = [i for i, s in enumerate(cols["status"]) if s != "ok"]
    bad_rows = "".join(f"<tr><td>{cols['case'][i]}</td><td>{e(cols['controller'][i])}</td><td>{cols['scale'][i]:g}</td>"
                       f"<td>{e(cols['status'][i])}</td><td>{e(cols['reason'][i])}</td></tr>" for i in bad[:100])
    speed = ""
    if sessions:
        speed = "<h2>Sessions</h2><table><tr><th>finished</th><th>scheduler</th><th>workers</th><th>cases run</th>" \
                "<th>run time (s)</th><th>cases/s</th><th>cases/s per worker</th><th>interrupted</th></tr>" + "".join(
                    f"<tr><td>{e(str(s.get('finished')))}</td><td>{e(str(s.get('scheduler')))}</td><td>{s.get('workers')}</td>"
                    f"<td>{s.get('ran')}</td><td>{s.get('run_s', 0):.1f}</td>"
                    f"<td>{'-' if not s.get('cases_per_s') else format(s['cases_per_s'], '.2f')}</td>"
                    f"<td>{'-' if not s.get('cases_per_s_per_worker') else format(s['cases_per_s_per_worker'], '.2f')}</td>"
                    f"<td>{s.get('interrupted')}</td></tr>" for s in sessions) + "</table>"
    worst_rows = "".join(
        f"<tr><td>{e(_label(g))}</td><td>{w['case']}</td><td>{e(w['status'])}</td>"
        f"<td>{'-' if w['size_rms_um'] is None else format(w['size_rms_um'], '.1f')}</td>"
        f"<td>{e(', '.join(f'{k} {v:.4g}' for k, v in w['values'].items()))}</td><td>{e(w['reason'])}</td></tr>"
        for g in doc["groups"] for w in g.get("worst", []))
    group_heads = "".join(f"<th>{e(_label(g))}</th>" for g in doc["groups"])
    imgs = "".join(f'<p><img src="figures/{p.name}" alt="{e(p.stem)}"></p>' for p in pngs)
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>hydracam campaign {e(doc['name'])}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #bbb;padding:3px 7px;font-size:90%;text-align:right}}th{{background:#eee}}</style></head><body>
<h1>Campaign {e(doc['name'])}</h1>
<p>{doc['n_cases']} cases (identity {e(doc['identity'])}). "Meets the paper": max, RMS and cycle-to-cycle error at or
below the paper's Table III means for the same controller and scale. "Stable": the case ran to the end with no
divergence (|e| &gt; 20 mm), end stop, firmware fault or limit cycle ("unstable"), and its error RMS within
{VERDICT_FACTOR:g}x of what the nominal model predicts for the cam (eq. 21, with a {VERDICT_FLOOR_UM:g} um noise floor;
beyond that it is "failed", an oscillation locked to the cam's period named as such). Every case keeps the size
of its error (size_rms_um), failures included. Percentiles (5 / 50 / 95) and correlations are over the cases that ran to the end; fractions
are of all cases. f_h_hz is derived: the hydraulic natural frequency at mid-stroke of each drawn rig.</p>
<table><tr><th>controller</th><th>scale</th><th>cases</th><th>stable</th><th>paper max / RMS / c2c (um)</th>
<th>meets the paper</th><th>max (um)</th><th>RMS (um)</th><th>c2c (um)</th><th>status</th></tr>{''.join(rows)}</table>
<h2>Rank correlation (Spearman) of each parameter with the RMS error</h2>
<table><tr><th>parameter</th>{group_heads}</tr>{''.join(corr_rows)}</table>
{imgs}
<h2>Distributions drawn (rig file units)</h2>
<table><tr><th>parameter</th><th>dist</th><th>kind</th><th>nominal</th><th>low</th><th>high</th><th>mean</th><th>std</th><th>unit</th></tr>{dist_rows}</table>
<h2>Worst rigs per controller and scale (by error RMS)</h2>
<table><tr><th>group</th><th>case</th><th>status</th><th>error RMS (um)</th><th>drawn values</th><th>reason</th></tr>{worst_rows}</table>
<h2>Cases not stable: unstable, failed, faulted or in error ({len(bad)})</h2>
<table><tr><th>case</th><th>controller</th><th>scale</th><th>status</th><th>reason</th></tr>{bad_rows}</table>
{speed}
</body></html>
"""
    path = out / "report.html"
    path.write_text(page)
    return path

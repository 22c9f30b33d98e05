"""The README and docs/ pages, rendered from one figures file (docs/figures.json).

Two steps, both run by `hydracam docs`:

1. collect: read the artefacts the stages wrote (the demo's frf.csv, suite.json, validation.json,
   table3.json, firmware.json and report.json; build/bench.json; a campaign's summary.json;
   `tools/rig_eval.py`'s criteria.json per rig and seed) and write every figure the text quotes
   into docs/figures.json, each section with its source file, that file's SHA-256 and, for
   timings, the machine and date.  A section whose artefact is not given keeps what the file
   held (its source says when it was made).  docs/src/recorded.json holds the figures of studies
   that no command of this checkout writes as a file (measured once; each entry says how, when and
   on what), copied in unchanged under `recorded`.
2. render: docs/src/*.md.j2 (Jinja2, StrictUndefined) -> README.md and docs/*.md, from the
   figures file only.  A typed figure in a template is the drift this removes: every result the
   text states is a `{{ fig... }}`.

`deterministic()` is the part of collect that takes Tables I-III from the suite, the validation
and the Table III rows; `compare_deterministic()` says which stored figures differ from a fresh
run by more than what is deterministic about them (tests/test_docs_figures.py).
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

SCHEMA = "hydracam-docfigures/1"
PROJECT = Path(__file__).resolve().parents[2]
FIGURES = PROJECT / "docs" / "figures.json"
SRC = PROJECT / "docs" / "src"
RECORDED = SRC / "recorded.json"

# template (under docs/src) -> output (under the project root)
PAGES = {
    "README.md.j2": "README.md",
    "design.md.j2": "docs/design.md",
    "rig.md.j2": "docs/rig.md",
    "results.md.j2": "docs/results.md",
    "firmware.md.j2": "docs/firmware.md",
    "operation.md.j2": "docs/operation.md",
    "pil.md.j2": "docs/pil.md",
    "campaign.md.j2": "docs/campaign.md",
    "benchmarks.md.j2": "docs/benchmarks.md",
    "known-gaps.md.j2": "docs/known-gaps.md",
}
SCALES = (0.1, 0.3, 0.5, 0.75, 1.0)
METRICS = ("max_um", "rms_um", "c2c_um")

# What is deterministic about each figure, used by compare_deterministic():
# 1/tau is the end of a log-bisection that stops when hi/lo <= 1 + rel_tol (rel_tol 0.01,
# generator/design/hinf.py design_limit); a rounding-level change of the FRF or of BLAS can move a
# feasibility verdict at the last step, so 1/tau is defined to one bracket, 1 %.
INV_TAU_REL = 0.011
# rp_peak at that 1/tau is below 1 by construction; one bracket of 1/tau moves it by a few 1e-3.
RP_PEAK_ABS = 0.02
# max |W_p S| on the rig: a controller within one bracket and the same seeded sweep; 3 %.
WPS_REL = 0.03
# Table II: RMS difference of normalised steps (two digits quoted), same controller tolerance.
TABLE2_ABS = 0.02
# Table III 50-cycle means: two runs whose controllers differ within the bracket, or whose loops
# part at one flipped 0.6 um encoder count (BLAS, float rounding), are two realisations of the
# noise from there on: their means differ by about sqrt(se1^2 + se2^2).  Four of those plus 2 %
# for the controller (the bracket) flips with probability below 1e-4 per figure.
T3_SIGMAS = 4.0
T3_REL = 0.02
# The repetitive plug-in's (Q, k_r) is the first candidate whose memory loop contracts with a
# margin (1 - level, generator/design/plugins.py); a candidate passing by less than this may pass
# or fail after a rounding-level change, and then the controller's Table III is another design's.
RC_MARGINAL = 0.02


def _r(x, digits: int = 4):
    """A float to `digits` significant digits (None, bool, int and non-finite kept as they are)."""
    if x is None or isinstance(x, (bool, int)):
        return x
    x = float(x)
    if not math.isfinite(x) or x == 0.0:
        return None if not math.isfinite(x) else 0.0
    return float(f"{x:.{digits}g}")


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _source(path: Path, **extra) -> dict:
    path = Path(path)
    try:
        shown = str(path.resolve().relative_to(PROJECT))
    except ValueError:
        shown = str(path)
    return {"path": shown, "sha256": _sha(path), **extra}


def scale_key(s: float) -> str:
    return f"{float(s):g}"


# --- Tables I-III: the deterministic figures -----------------------------------------------------

def deterministic(doc: dict, val: dict, t3_rows: list[dict]) -> dict:
    """Tables I-III from a suite, its validation and Table III rows (as table3.json holds them)."""
    from sim.experiments.validate import SENSITIVITY_AMPLITUDES_MM

    from .tables import is_table3_cell
    t1, t2 = {}, {}
    for name, c in doc["controllers"].items():
        v = val.get(name, {})
        sens = v.get("sensitivity", {})
        peaks, s_peaks = {}, {}
        for a in SENSITIVITY_AMPLITUDES_MM:
            d = sens.get(str(a)) or sens.get(a) or sens.get(scale_key(a))
            if d:
                peaks[scale_key(a)] = _r(d["peak_wp_s"])
                if d.get("s_mag") and not d.get("unstable"):
                    k = max(range(len(d["s_mag"])), key=lambda i: d["s_mag"][i])
                    s_peaks[scale_key(a)] = {"s": _r(d["s_mag"][k], 3), "hz": _r(d["freqs_hz"][k], 3)}
        t1[name] = {"inv_tau": _r(c["break_frequency_rad_s"]), "rp_peak": _r(c["rp_peak"]),
                    "order_full": c["order_full"], "order_kept": c["order_kept"],
                    "range_mm": [_r(a) for a in c["range_amplitudes_mm"]],
                    "col2_mm": _r(v.get("max_allowable_amplitude_mm")), "wp_s_peaks": peaks,
                    "s_peaks": s_peaks}
        rc = (c.get("plugins") or {}).get("rc") or {}
        if rc:
            t1[name]["q_name"], t1[name]["k_r"] = rc.get("q_name", ""), _r(rc.get("k_r"))
            t1[name]["rc_margin"] = _r(rc.get("q_margin"), 3)
        t2[name] = {scale_key(float(a)): _r(x, 3) for a, x in v.get("table2", {}).items()}
    t3: dict = {}
    ablations = []
    for row in t3_rows:
        c = row["case"]
        cell = _t3_cell(row)
        if is_table3_cell(row):
            t3.setdefault(c["controller"], {})[scale_key(c["scale"])] = cell
        else:
            ablations.append({"controller": c["controller"], "plugins": "+".join(c["plugins"]),
                              "scale": _r(c["scale"]), **cell})
    return {"table1": t1, "table2": t2, "table3": t3, "ablations": ablations}


def _t3_cell(row: dict) -> dict:
    m = row.get("metrics") or {}
    cell = {"unstable": bool(row.get("unstable")), "reason": row.get("reason") or "",
            "settle_cycles": row.get("settle_cycles"), "steady": row.get("steady")}
    for k in METRICS:
        cell[k] = _r(m.get(k), 3)
        cell[k.replace("_um", "_sd_um")] = _r(m.get(k.replace("_um", "_std_um")), 2)
    long = row.get("long") or {}
    if long:
        cell["long"] = {"cycles": long.get("cycles")}
        for k in METRICS:
            cell["long"][k.replace("_um", "_mean")] = _r(long.get(f"{k}_mean"))
            cell["long"][k.replace("_um", "_se")] = _r(long.get(f"{k}_se"), 2)
    sat = row.get("saturation") or {}
    worst = max((v for k, v in sat.items() if k != "samples" and isinstance(v, (int, float))), default=0.0)
    cell["saturation_share"] = _r(worst, 2)
    return cell


def compare_deterministic(stored: dict, fresh: dict, notes: list | None = None) -> list[str]:
    """Figures of `stored` (Tables I-III) that `fresh` does not reproduce within what is
    deterministic about them (the tolerances above); [] when all agree.  What was not compared,
    and why, is appended to `notes`."""
    bad, other_design = [], set()
    notes = [] if notes is None else notes
    for n, s in stored["table1"].items():
        f = fresh["table1"].get(n)
        if f is None:
            bad.append(f"Table I {n}: not in the fresh run")
            continue
        if (s.get("q_name"), s.get("k_r")) != (f.get("q_name"), f.get("k_r")):
            msg = (f"Table I {n} repetitive plug-in: stored {s.get('q_name')} k_r {s.get('k_r')} "
                   f"(margin {s.get('rc_margin')}), now {f.get('q_name')} k_r {f.get('k_r')} (margin {f.get('rc_margin')})")
            margins = [m for m in (s.get("rc_margin"), f.get("rc_margin")) if m is not None]
            if margins and min(margins) < RC_MARGINAL:
                other_design.add(n)
                notes.append(msg + f": a marginal choice (< {RC_MARGINAL}), Table III of {n} not compared")
            else:
                bad.append(msg)
        if abs(f["inv_tau"] - s["inv_tau"]) > INV_TAU_REL * s["inv_tau"]:
            bad.append(f"Table I {n} 1/tau: stored {s['inv_tau']}, now {f['inv_tau']} (> {INV_TAU_REL:.1%})")
        if abs(f["rp_peak"] - s["rp_peak"]) > RP_PEAK_ABS or not f["rp_peak"] < 1.0:
            bad.append(f"Table I {n} rp_peak: stored {s['rp_peak']}, now {f['rp_peak']}")
        for a, p in s["wp_s_peaks"].items():
            q = f["wp_s_peaks"].get(a, "missing")
            if (p is None) != (q is None) or q == "missing" or (p is not None and abs(q - p) > WPS_REL * p):
                bad.append(f"Table I {n} max |W_p S| at {a} mm: stored {p}, now {q}")
        # column 2 is a verdict on those peaks: compared exactly where no peak on its way is
        # within the tolerance of 1 (there a rounding-level change may flip it)
        near = [a for a, p in s["wp_s_peaks"].items() if p is not None and abs(p - 1.0) <= WPS_REL]
        if not near and f["col2_mm"] != s["col2_mm"]:
            bad.append(f"Table I {n} column 2: stored {s['col2_mm']} mm, now {f['col2_mm']} mm")
    for n, s in stored["table2"].items():
        for a, x in s.items():
            y = fresh["table2"].get(n, {}).get(a, "missing")
            if (x is None) != (y is None) or (x is not None and (y == "missing" or abs(y - x) > TABLE2_ABS)):
                bad.append(f"Table II {n} at {a} mm: stored {x}, now {y}")
    for n, cells in stored["table3"].items():
        if n in other_design:
            continue
        for sc, s in cells.items():
            f = fresh["table3"].get(n, {}).get(sc)
            if f is None:
                bad.append(f"Table III {n} x{sc}: not in the fresh run")
                continue
            if f["unstable"] != s["unstable"]:
                bad.append(f"Table III {n} x{sc}: stored unstable={s['unstable']}, now {f['unstable']}")
                continue
            if s["unstable"] or "long" not in s:
                continue
            for k in ("max", "rms", "c2c"):
                a, b = s["long"][f"{k}_mean"], f["long"][f"{k}_mean"]
                tol = T3_SIGMAS * math.hypot(s["long"][f"{k}_se"], f["long"][f"{k}_se"]) + T3_REL * a
                if abs(b - a) > tol:
                    bad.append(f"Table III {n} x{sc} {k} ({s['long']['cycles']}-cycle mean): stored {a}, "
                               f"now {b} um (tolerance {tol:.2f} um)")
    return bad


# --- collect --------------------------------------------------------------------------------------

def frf_figures(frf) -> dict:
    """The rig's measured responses as the rig page quotes them."""
    import numpy as np
    f, amps, h = frf.freqs_hz, frf.amplitudes_mm, frf.response
    mag_db = 20 * np.log10(np.abs(h))
    phase = np.degrees(np.unwrap(np.angle(h), axis=1))
    lf = np.log(f)
    out = {"amplitudes_mm": [_r(a) for a in amps], "points": int(f.size),
           "f_min_hz": _r(f[0]), "f_max_hz": _r(f[-1]),
           "mag_1hz": [_r(float(np.interp(0.0, lf, np.abs(h[i]))), 4) for i in range(amps.size)],
           "peak_db": [_r(float(mag_db[i].max()), 3) for i in range(amps.size)],
           "peak_hz": [_r(float(f[int(np.argmax(mag_db[i]))]), 3) for i in range(amps.size)],
           "phase_100hz_deg": [_r(float(np.interp(np.log(100.0), lf, phase[i])), 4) for i in range(amps.size)]}
    low = mag_db[0]
    below = np.nonzero(low < low[0] - 3.0)[0]
    if below.size and below[0] > 0:       # the -3 dB crossing, interpolated in log frequency
        k = below[0]
        t = (low[0] - 3.0 - low[k - 1]) / (low[k] - low[k - 1])
        out["bw_3db_hz_smallest"] = _r(float(np.exp(lf[k - 1] + t * (lf[k] - lf[k - 1]))), 3)
    else:
        out["bw_3db_hz_smallest"] = None
    band = (f >= 20) & (f <= 200)
    out["spread_20_200_db"] = _r(float(np.max(np.ptp(mag_db[:, band], axis=0))), 2)
    out["spread_20_200_deg"] = _r(float(np.max(np.ptp(phase[:, band], axis=0))), 2)
    return out


def _demo_section(demo: Path) -> dict:
    from generator.core.frf import read_csv
    doc = json.loads((demo / "suite.json").read_text())
    val = json.loads((demo / "validation.json").read_text())
    val = val.get("controllers", val)
    t3 = json.loads((demo / "table3.json").read_text())
    rep = json.loads((demo / "report.json").read_text()) if (demo / "report.json").exists() else {}
    fw = json.loads((demo / "firmware.json").read_text()) if (demo / "firmware.json").exists() else []
    sec = deterministic(doc, val, t3["rows"])
    sec["frf"] = frf_figures(read_csv(demo / "frf.csv"))
    sec["firmware"] = {r["target"]: {k: r.get(k) for k in ("files", "compiled", "flash_bytes", "ram_bytes")}
                       for r in fw}
    times = rep.get("times", {})
    run = rep.get("run", {})
    sec["demo"] = {"times_s": {k: _r(v, 3) for k, v in times.items()}, "total_s": _r(sum(times.values()), 3),
                   "date": run.get("date"), "machine": run.get("machine"), "load_average": run.get("load_average"),
                   "jobs": run.get("jobs"),
                   "table3_wall_s": _r(t3.get("wall_time_s"), 3), "table3_cases": len(t3["rows"]),
                   "engine": t3.get("engine"), "suite_hash": doc.get("content_hash"),
                   "settle_cycles": [min(r["settle_cycles"] for r in t3["rows"] if r.get("settle_cycles")),
                                     max(r["settle_cycles"] for r in t3["rows"] if r.get("settle_cycles"))]}
    sec["sources"] = {"demo": {k: _source(demo / k) for k in
                               ("frf.csv", "suite.json", "validation.json", "table3.json", "firmware.json",
                                "report.json") if (demo / k).exists()}}
    return sec


def _bench_section(path: Path) -> dict:
    b = json.loads(Path(path).read_text())
    rows = {}
    for r in b["rows"]:
        rows[r["name"]] = ({"median": _r(r["median"]), "min": _r(r["min"]), "max": _r(r["max"]), "unit": r["unit"]}
                           if "median" in r else {"skipped": r.get("skipped")})
    return {"date": b.get("date"), "machine": b.get("machine"), "quick": b.get("quick"),
            "load_average": b.get("load_average"), "rows": rows, "order": [r["name"] for r in b["rows"]]}


def _campaign_section(folder: Path) -> dict:
    s = json.loads((Path(folder) / "summary.json").read_text())
    return {"summary": _round_tree(s)}


def _eval_section(folder: Path) -> dict:
    """One `tools/rig_eval.py` folder: its Tables I-III (full and 1/10 scale) and its verdicts."""
    folder = Path(folder)
    doc = json.loads((folder / "suite.json").read_text())
    val = json.loads((folder / "validation.json").read_text())
    t3 = json.loads((folder / "table3.json").read_text())
    sec = deterministic(doc, val.get("controllers", val), t3["rows"])
    sec["derived"] = derived(sec)
    sec["rig"], sec["seed"] = Path(t3.get("rig", "")).name, t3.get("seed")
    sec["criteria"] = json.loads((folder / "criteria.json").read_text())
    return sec


def _round_tree(x):
    if isinstance(x, dict):
        return {k: _round_tree(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_round_tree(v) for v in x]
    return _r(x) if isinstance(x, float) else x


def derived(fig: dict) -> dict:
    """Comparisons the text states (ratios, orderings), computed here, not in prose."""
    t1, t3 = fig["table1"], fig["table3"]
    names = sorted(t1)
    inv = [t1[n]["inv_tau"] for n in names]
    out = {"names": names,
           "table1_strict": all(a > b for a, b in zip(inv, inv[1:])),
           "table1_f_over_a": _r(t1["F"]["inv_tau"] / t1["A"]["inv_tau"], 2),
           "rp_peak_max": max(t1[n]["rp_peak"] for n in names),
           "col2": "/".join("none" if t1[n]["col2_mm"] is None else f"{t1[n]['col2_mm']:g}" for n in names)}
    out["table2_unstable"] = [f"{n} at {a} mm" for n in names for a, x in fig["table2"][n].items() if x is None]
    from generator.core import paper
    out["paper_table1_f_over_a"] = _r(paper.TABLE1_BREAK_RAD_S["F"] / paper.TABLE1_BREAK_RAD_S["A"], 2)
    out["paper_full_a_over_f_rms"] = _r(paper.TABLE3[1.0]["A"][2] / paper.TABLE3[1.0]["F"][2], 2)
    full = {n: t3[n]["1"] for n in names if "1" in t3.get(n, {})}
    tenth = {n: t3[n]["0.1"] for n in names if "0.1" in t3.get(n, {})}
    if "A" in full and "F" in full and not full["A"]["unstable"] and not full["F"]["unstable"]:
        out["full_a_over_f_rms"] = _r(full["A"]["rms_um"] / full["F"]["rms_um"], 3)
    for label, cells in (("full", full), ("tenth", tenth)):
        ok = {n: c for n, c in cells.items() if not c["unstable"] and "long" in c}
        if ok:
            best = min(ok, key=lambda n: ok[n]["long"]["rms_mean"])
            out[f"best_{label}_long_rms"] = best
    if tenth:
        ab = {n: tenth[n] for n in ("A", "B") if n in tenth and "long" in tenth[n]}
        if ab and "F" in tenth and "long" in tenth["F"]:
            b = min(ab, key=lambda n: ab[n]["long"]["rms_mean"])
            lb, lf = ab[b]["long"], tenth["F"]["long"]
            gap = lf["rms_mean"] - lb["rms_mean"]
            out["tenth_check"] = {"best_ab": b, "gap_um": _r(gap, 2),
                                  "sigmas": _r(gap / math.hypot(lb["rms_se"], lf["rms_se"]), 2),
                                  "holds": gap > 2 * math.hypot(lb["rms_se"], lf["rms_se"])}
    return out


def paper_section() -> dict:
    from generator.core import paper
    return {"table1_inv_tau": paper.TABLE1_BREAK_RAD_S, "table1_col2_mm": paper.TABLE1_MAX_AMP_MM,
            "table2": {scale_key(a): list(v) for a, v in paper.TABLE2.items()},
            "table3": {scale_key(s): {n: list(v) for n, v in row.items()} for s, row in paper.TABLE3.items()},
            "baseline": list(paper.BASELINE)}


def collect(old: dict | None, demo: Path | None = None, bench: Path | None = None,
            campaign: Path | None = None, evals: list[Path] = (), recorded: Path = RECORDED) -> tuple[dict, list[str]]:
    """The figures file from the artefacts given; sections not given are kept from `old`.
    Returns (figures, notes on what was kept)."""
    old = old or {}
    fig = {"schema": SCHEMA, "sources": dict(old.get("sources", {}))}
    notes = []
    keys = ("table1", "table2", "table3", "ablations", "frf", "firmware", "demo")
    if demo is not None:
        sec = _demo_section(Path(demo))
        fig["sources"].update(sec.pop("sources"))
        fig.update(sec)
    elif all(k in old for k in keys):
        fig.update({k: old[k] for k in keys})
        notes.append(f"demo: kept from the figures file ({old['sources'].get('demo', {}).get('table3.json', {})})")
    else:
        raise ValueError("no demo run given and none in the figures file: run `hydracam demo` first")
    for name, path, fn in (("bench", bench, _bench_section), ("campaign", campaign, _campaign_section)):
        if path is not None:
            fig[name] = fn(Path(path))
            src = Path(path) / "summary.json" if name == "campaign" else Path(path)
            fig["sources"][name] = _source(src)
        elif name in old:
            fig[name] = old[name]
            notes.append(f"{name}: kept from the figures file")
    fig["evals"] = dict(old.get("evals", {}))
    for folder in evals:
        folder = Path(folder)
        fig["evals"][folder.name] = _eval_section(folder)
        fig["sources"][f"eval {folder.name}"] = {k: _source(folder / k) for k in
                                                 ("suite.json", "validation.json", "table3.json", "criteria.json")}
    rec = json.loads(Path(recorded).read_text()) if Path(recorded).exists() else {}
    fig["recorded"] = rec
    fig["sources"]["recorded"] = _source(recorded) if Path(recorded).exists() else {}
    fig["paper"] = paper_section()
    fig["derived"] = derived(fig)
    return fig, notes


IMAGES = ("fig2_frf.png", "fig5_sensitivity_A.png", "fig6_sensitivity_F.png", "fig10_errors.png")


def copy_images(demo: Path | None, campaign: Path | None = None,
                dest: Path = PROJECT / "docs" / "figures") -> list[str]:
    """The demo's report figures and the campaign's RMS histogram the pages show, next to the
    pages (so pictures and figures are of one run); returns the names copied."""
    import shutil
    pairs = [(Path(demo) / "figures" / name, name) for name in IMAGES] if demo is not None else []
    if campaign is not None:
        pairs.append((Path(campaign) / "figures" / "hist_rms.png", "campaign_rms.png"))
    done = []
    for src, name in pairs:
        if src.exists():
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dest / name)
            done.append(name)
    return done


def dumps(fig: dict) -> str:
    return json.dumps(fig, indent=1, sort_keys=True, ensure_ascii=False) + "\n"


# --- render ---------------------------------------------------------------------------------------

def _fmt(x, digits: int = 1) -> str:
    if x is None:
        return "-"
    return f"{float(x):.{digits}f}"


def _sig(x, digits: int = 3) -> str:
    if x is None:
        return "-"
    return f"{float(x):.{digits}g}"


def _pct(x, digits: int = 0) -> str:
    return "-" if x is None else f"{100 * float(x):.{digits}f} %"


def _col2(x) -> str:
    return "none" if x is None else f"{float(x):g}"


def environment(src: Path = SRC):
    import jinja2
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(src)), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                             autoescape=False)
    env.filters.update(f=_fmt, g=_sig, pct=_pct, col2=_col2)
    env.globals.update(t3_table=_t3_table, t3_long_table=_t3_long_table, bench_table=_bench_table,
                       machine=_machine, scales=[scale_key(s) for s in SCALES])
    return env


def _machine(m: dict | None, load=None) -> str:
    if not m:
        return "machine not recorded"
    txt = f"{m.get('cpus', '?')} cores, {m.get('processor', '?')}, {m.get('platform', '?')}, Python {m.get('python', '?')}"
    if load:
        txt += f", load average {' / '.join(f'{x:g}' for x in load)} (1/5/15 min)"
    return txt


def _t3_table(fig: dict, key: str) -> str:
    """Table III, one metric: ours (five-cycle sd) [paper] per scale and controller."""
    names = fig["derived"]["names"]
    vi = {"max_um": 0, "rms_um": 2, "c2c_um": 4}[key]
    d = 0 if key == "max_um" else 1
    lines = ["| scale | " + " | ".join(names) + " |", "|---:|" + "---:|" * len(names)]
    for s in (scale_key(x) for x in SCALES):
        cells = []
        for n in names:
            c = fig["table3"].get(n, {}).get(s)
            p = fig["paper"]["table3"].get(s, {}).get(n)
            if c is None:
                txt = "-"
            elif c["unstable"]:
                txt = "unstable"
            else:
                txt = f"{c[key]:.{d}f} ({c[key.replace('_um', '_sd_um')]:.{d}f})"
            if p is not None:
                txt += f" [{p[vi]:.{d}f}]"
            cells.append(txt)
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _t3_long_table(fig: dict, key: str) -> str:
    """Table III, one metric: mean +- standard error over the long run, per scale and controller."""
    names = fig["derived"]["names"]
    k = key.replace("_um", "")
    lines = ["| scale | " + " | ".join(names) + " |", "|---:|" + "---:|" * len(names)]
    for s in (scale_key(x) for x in SCALES):
        cells = []
        for n in names:
            c = fig["table3"].get(n, {}).get(s)
            if c is None or c["unstable"] or "long" not in c:
                cells.append("-" if c is None or not c["unstable"] else "unstable")
            else:
                cells.append(f"{c['long'][k + '_mean']:.2f} ± {c['long'][k + '_se']:.2f}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bench_table(bench: dict) -> str:
    lines = ["| figure | median | min | max | unit |", "|---|---:|---:|---:|---|"]
    for name in bench["order"]:
        r = bench["rows"][name]
        if "median" in r:
            lines.append(f"| {name} | {r['median']:.4g} | {r['min']:.4g} | {r['max']:.4g} | {r['unit']} |")
        else:
            lines.append(f"| {name} | - | - | - | skipped: {r['skipped']} |")
    return "\n".join(lines)


def render_all(fig: dict, src: Path = SRC) -> dict[str, str]:
    """Every page's text, keyed by its path relative to the project root."""
    env = environment(src)
    return {out: env.get_template(tpl).render(fig=fig, **fig) for tpl, out in PAGES.items()}


def stale_pages(fig: dict, root: Path = PROJECT, src: Path = SRC) -> list[str]:
    """Pages whose committed text differs from a fresh render of the figures file."""
    out = []
    for rel, text in render_all(fig, src).items():
        p = Path(root) / rel
        if not p.exists() or p.read_text() != text:
            out.append(rel)
    return out

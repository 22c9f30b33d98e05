"""Tables I-III of the report as Markdown (GitHub-flavoured tables with a little inline HTML).

The same Markdown is report.md and, rendered by markdown-it-py, report.html; the only HTML in it
is <small> for a spread, <br> inside a cell and <div class="..."> around a table for its styling.
Every number comes from this run's files; the paper's columns are labelled 'paper'.
"""
from __future__ import annotations

import math
import re

PAPER_TABLE1_BREAK = {"A": 0.167, "B": 0.158, "C": 0.149, "D": 0.125, "E": 0.1, "F": 0.085}

# Table III: (metric key in a row's "metrics", index of the value and of its sd in PAPER_TABLE3,
# digits shown, what it is)
T3_METRICS = (
    ("max_um", 0, 0, "maximum error", "a"),
    ("rms_um", 2, 1, "RMS error", "b"),
    ("c2c_um", 4, 1, "cycle-to-cycle error", "c"),
)


def md_table(header, rows, align=None) -> str:
    """A GitHub-flavoured Markdown table; align: one of 'l', 'r', 'c' per column (default left)."""
    marks = {"l": "---", "r": "---:", "c": ":---:"}
    align = align or "l" * len(header)
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(marks[a] for a in align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def styled(cls: str, table: str) -> str:
    """A Markdown table inside <div class=cls> (CommonMark: the blank lines end the HTML block)."""
    return f'<div class="{cls}">\n\n{table}\n\n</div>'


def _num(x, digits: int) -> str:
    return f"{x:.{digits}f}"


def table1_md(doc: dict, val: dict | None) -> str:
    from generator.core.paper import TABLE1_MAX_AMP_MM as PAPER_TABLE1_MAX_AMP_MM
    rows = []
    for n, c in doc["controllers"].items():
        a = val[n]["max_allowable_amplitude_mm"] if val and n in val else None
        rows.append([n, ", ".join(f"{x:g}" for x in c["range_amplitudes_mm"]),
                     f"{c['break_frequency_rad_s']:.4f}", f"{PAPER_TABLE1_BREAK.get(n, math.nan):.3f}",
                     f"{c['rp_peak']:.4f}", f"{c['order_full']} → {c['order_kept']}",
                     (f"{a:.2f}" if a is not None else "none") if val and n in val else "not validated",
                     f"{PAPER_TABLE1_MAX_AMP_MM.get(n, math.nan):.1f}",
                     c["plugins"]["rc"].get("q_name", "") if c.get("plugins") else ""])
    return styled("paper-cols", md_table(
        ["range", "amplitudes (mm)", "1/τ (rad/s)", "paper 1/τ (rad/s)", "rp_peak (-)", "order",
         "max. ref. amplitude (mm)", "paper (mm)", "repetitive Q"], rows, "llrrrcrrl"))


def table2_md(val: dict) -> str:
    from sim.experiments.validate import STEP_AMPLITUDES_MM
    from generator.core.paper import TABLE2 as PAPER_TABLE2
    names = list(val)
    rows = []
    for a in STEP_AMPLITUDES_MM[1:]:
        row = [f"{a:g}"]
        for n in names:
            t2 = val[n]["table2"]
            v = t2.get(str(a))
            i = "ABCDEF".find(n)
            p = PAPER_TABLE2.get(a, (None,) * 6)[i] if i >= 0 else "-"
            pv = "unstable" if p is None else (p if isinstance(p, str) else f"{p:.2f}")
            ours = "not run" if str(a) not in t2 else ("unstable" if v is None else f"{v:.2f}")
            row.append(f"{ours} <small>({pv})</small>")
        rows.append(row)
    return md_table(["ref. (mm)"] + [f"{n} ours <small>(paper)</small>" for n in names], rows,
                    "r" * (len(names) + 1))


def _cell_value(row: dict, key: str):
    """(value for ranking, 5-cycle value, its sd) of one metric, or None when unstable."""
    if row.get("unstable"):
        return None
    m = row["metrics"]
    long = row.get("long") or {}
    rank = long.get(f"{key}_mean", m[key])
    return rank, m[key], m.get(key.replace("_um", "_std_um"))


def saturation_note(sat) -> str:
    """'command at its limit 1.2 % of samples, ...' for every non-zero share, or ''."""
    if not sat:
        return ""
    hits = [f"{k.replace('_', ' ')} {100 * v:.2g} %" for k, v in sat.items()
            if k != "samples" and isinstance(v, (int, float)) and v > 0]
    return ", ".join(hits)


def unstable_text(row: dict) -> str:
    """The verdict as the report prints it: the console's 'um' (ASCII) as the report's µm."""
    from sim.verdicts import unstable_label
    return re.sub(r"(?<=\d) um\b", " µm", unstable_label((row.get("reason") or "").strip()))


def _ours_cell(row: dict, key: str, digits: int, best: bool) -> str:
    if row.get("unstable"):
        return unstable_text(row)
    _, v, sd = _cell_value(row, key)
    txt = _num(v, digits)
    txt = f"**{txt}**" if best else txt
    if sd is not None:
        txt += f" <small>({_num(sd, digits)})</small>"
    if row.get("steady") is False:
        txt += " \\*"
    if saturation_note(row.get("saturation")):
        txt += " ⚠"
    long = row.get("long") or {}
    if f"{key}_mean" in long:
        se = long.get(f"{key}_se")
        txt += (f"<br><small>{long.get('cycles', '?')} cycles: {_num(long[f'{key}_mean'], digits + 1)}"
                + (f" ± {_num(se, digits + 1)}" if se is not None else "") + "</small>")
    return txt


def table3_rows(t3: dict) -> tuple[list[dict], list[str], list[float]]:
    from .tables import is_table3_cell
    main = [r for r in t3["rows"] if is_table3_cell(r)]
    names = sorted({r["case"]["controller"] for r in main})
    scales = sorted({r["case"]["scale"] for r in main})
    return main, names, scales


def best_per_scale(main: list[dict], names, scale: float, key: str, digits: int) -> list[str]:
    """Controllers with the smallest value of the metric at this scale (ties at the shown
    precision all count); the long-run mean ranks when every row at the scale has one."""
    rows = {r["case"]["controller"]: r for r in main if r["case"]["scale"] == scale}
    use_long = all((r.get("long") or {}).get(f"{key}_mean") is not None for r in rows.values())
    vals = {}
    for n, r in rows.items():
        cv = _cell_value(r, key)
        if cv is not None:
            vals[n] = round(cv[0] if use_long else cv[1], digits + (1 if use_long else 0))
    if not vals:
        return []
    lo = min(vals.values())
    return [n for n in names if vals.get(n) == lo]


def paper_best(scale: float, names, vi: int) -> list[str]:
    from generator.core.paper import TABLE3 as PAPER_TABLE3
    p = PAPER_TABLE3.get(scale, {})
    vals = {n: p[n][vi] for n in names if n in p}
    if not vals:
        return []
    lo = min(vals.values())
    return [n for n in names if vals.get(n) == lo]


def table3_metric_md(t3: dict, key: str) -> str:
    """One metric of Table III: per scale, each controller's value (sd) beside the paper's, the
    best of ours in bold, and a last column with the best controller (ours / paper)."""
    from generator.core.paper import TABLE3 as PAPER_TABLE3
    main, names, scales = table3_rows(t3)
    _, vi, digits, _, _ = next(m for m in T3_METRICS if m[0] == key)
    header = ["scale"]
    for n in names:
        header += [n, "paper"]
    header.append("best: ours / paper")
    rows = []
    for s in scales:
        best = best_per_scale(main, names, s, key, digits)
        row = [f"{s:g}"]
        for n in names:
            r = next((x for x in main if x["case"]["scale"] == s and x["case"]["controller"] == n), None)
            row.append("-" if r is None else _ours_cell(r, key, digits, n in best))
            p = PAPER_TABLE3.get(s, {}).get(n)
            row.append("-" if p is None else f"{_num(p[vi], digits)} <small>({_num(p[vi + 1], digits)})</small>")
        pb = paper_best(s, names, vi)
        row.append(f"{', '.join(best) or '-'} / {', '.join(pb) or '-'}")
        rows.append(row)
    return styled("t3", md_table(header, rows, "r" + "rr" * len(names) + "c"))


def table3_notes(t3: dict) -> str:
    """What the marks mean, the steady-state summary, saturation warnings and long-run means."""
    from .tables import settling_summary
    main, _, _ = table3_rows(t3)
    notes = ["Each cell: our value over the five recorded cycles with its standard deviation over "
             "those cycles in brackets; the paper's beside it. **Bold**: the best of ours at that "
             "scale (the long-run mean decides when every controller has one)."]
    settling = settling_summary(t3["rows"])
    if settling:
        notes.append(f"Each run {settling}; the rule is in sim/steady.py.")
    if any((r.get("long") or {}) for r in main):
        cyc = sorted({(r.get("long") or {}).get("cycles") for r in main if r.get("long")} - {None})
        notes.append(f"Second line in a cell: mean ± standard error over a longer run "
                     f"({', '.join(str(c) for c in cyc)} cycles), which resolves differences the five "
                     "cycles cannot.")
    sat = [(r, saturation_note(r.get("saturation"))) for r in t3["rows"]]
    sat = [(r, s) for r, s in sat if s]
    if sat:
        lines = [f"- {_case_label(r)}: {s} of the samples" for r, s in sat]
        notes.append("⚠ **Warning: the rig saturated** in these runs (share of samples at a limit); "
                     "their errors include the saturation, not only the controller:\n\n" + "\n".join(lines))
    return "\n\n".join(notes)


def _case_label(r: dict) -> str:
    from generator.reference.controllers import BASELINE
    c = r["case"]
    if c["controller"] == BASELINE:
        return "pure repetitive (RC on P_o of A)"
    return f"{c['controller']} at scale {c['scale']:g}, {'+'.join(c['plugins'])}"


def ablations_md(t3: dict) -> str:
    """The pure repetitive baseline and the Fig. 10 ablations (full scale)."""
    from generator.core.paper import BASELINE as PAPER_BASELINE

    from .tables import is_table3_cell
    from generator.reference.controllers import BASELINE
    rows = []
    for r in (x for x in t3["rows"] if not is_table3_cell(x)):
        c, m = r["case"], r["metrics"]
        base = c["controller"] == BASELINE
        label = _case_label(r) if base else f"{c['controller']} {'+'.join(c['plugins'])}"
        if r.get("unstable"):
            vals = [unstable_text(r), "", ""]
        else:
            vals = [f"{m['max_um']:.1f}", f"{m['rms_um']:.2f}", f"{m['c2c_um']:.2f}"]
            if saturation_note(r.get("saturation")):
                vals[0] += " ⚠"
        paper = (" / ".join(f"{PAPER_BASELINE[i]:g}" for i in (0, 2, 4)) if base else "")
        rows.append([label, *vals, paper])
    return md_table(["case (full scale)", "max (µm)", "RMS (µm)", "cycle-to-cycle (µm)",
                     "paper max / RMS / c2c (µm)"], rows, "lrrrr")


def firmware_md(fw: list[dict]) -> str:
    """Flash and RAM of every target built; why not, for the others."""
    rows = []
    for r in fw:
        if r.get("compiled"):
            built = "yes"
            flash = f"{r['flash_bytes']:,}" if r.get("flash_bytes") is not None else "-"
            ram = f"{r['ram_bytes']:,}" if r.get("ram_bytes") is not None else "-"
        else:
            built = r.get("note") or "not built"
            flash = ram = "-"
        rows.append([r["target"], built, flash, ram, r.get("size_of", ""), f"`{r['path']}`"])
    return md_table(["target", "built", "flash (B)", "RAM (B)", "measured on", "tree"], rows, "llrrll")


def ring_note() -> str:
    """Why the host build's RAM is large: its rings are sized for the tests."""
    from generator.codegen.render import TARGETS
    return " ".join(f"The {n} build's RAM includes a {t['sample_ring']:,}-sample ring and a "
                    f"{t['tx_ring']:,}-byte telemetry ring." for n, t in TARGETS.items()
                    if t["tx_ring"] > 64 * 1024)

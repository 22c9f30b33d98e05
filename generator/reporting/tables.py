"""Tables I-III as text, from result documents only (suite, validation and Table III JSON).

Each function takes what a stage wrote and returns lines to print; the paper's own numbers come
from generator.core.paper, labelled as such.
"""
from __future__ import annotations

from generator.core import paper
from generator.core.paper import TABLE1_MAX_AMP_MM as PAPER_TABLE1_MAX_AMP_MM
from generator.core.paper import TABLE2 as PAPER_TABLE2
from generator.core.paper import TABLE3 as PAPER_TABLE3
from generator.reference.controllers import BASELINE


def table_i(doc: dict) -> str:
    lines = ["range  amplitudes_mm          1/tau [rad/s]  rp_peak  order  stable"]
    for name, c in doc["controllers"].items():
        amps = ",".join(f"{a:g}" for a in c["range_amplitudes_mm"])
        lines.append(f"{name:5}  {amps:21}  {c['break_frequency_rad_s']:13.4f}  {c['rp_peak']:7.4f}  "
                     f"{c['order_full']:2d}->{c['order_kept']:<2d}  {'yes' if c['stable'] else 'no'}")
    return "\n".join(lines)



def format_tables(results: dict) -> str:
    names = list(results)
    from sim.experiments.validate import SENSITIVITY_AMPLITUDES_MM

    lines = ["Table I, column 2: largest reference amplitude of the contiguous range meeting condition (11)",
             "on the rig from the designed range's smallest amplitude; then max |W_p S| at each amplitude (* fails)",
             "range  measured  paper   " + "".join(f"{a:>7g}" for a in SENSITIVITY_AMPLITUDES_MM)]
    for n in names:
        a = results[n]["max_allowable_amplitude_mm"]
        sens = results[n].get("sensitivity", {})
        peaks = "".join(_peak_cell(sens.get(str(x)) or sens.get(x)) for x in SENSITIVITY_AMPLITUDES_MM)
        lines.append(f"{n:5s}  {('%.2f mm' % a) if a is not None else 'none':>8s}  "
                     f"{PAPER_TABLE1_MAX_AMP_MM.get(n, float('nan')):.1f} mm  {peaks}")
    lines.append("Table II: RMS difference of normalised step responses from the 0.1 mm one "
                 "(ours / paper)")
    lines.append("ref mm " + "".join(f"{n:>14s}" for n in names))
    for a in (float(k) for k in (results[names[0]]["table2"] if names else ())):
        row = f"{a:6g} "
        for i, n in enumerate(names):
            v = results[n]["table2"][str(a)]
            ours = "unstable" if v is None else f"{v:.2f}"
            paper_row = PAPER_TABLE2.get(a)
            pv = paper_row[i] if paper_row and i < 6 and n in "ABCDEF" else "-"
            pv = "unst." if pv is None else (f"{pv:.2f}" if isinstance(pv, float) else pv)
            row += f"{ours + ' / ' + pv:>14s}"
        lines.append(row)
    lines += step_verdict_lines(results)
    return "\n".join(lines)


def step_verdict_lines(results: dict) -> list[str]:
    """Why each unstable step is unstable ('A at 3 mm: unstable (limit cycle at 144 Hz)'), then
    a saturation warning per step that saturated the rig (sim.verdicts)."""
    from sim.verdicts import saturation_warning, unstable_label
    out, warn = [], []
    for n, res in results.items():
        for a, st in res.get("steps", {}).items():
            if st.get("unstable"):
                out.append(f"  {n} at {float(a):g} mm: {unstable_label(st.get('reason', ''))}")
            line = saturation_warning(st.get("saturation"), f"{n} {float(a):g} mm step")
            if line:
                warn.append(line)
    return out + warn


def _peak_cell(d) -> str:
    import math
    if not d:
        return f"{'-':>7s}"
    peak = d["peak_wp_s"]
    text = "unst." if not math.isfinite(peak) else f"{peak:.2f}"
    return f"{text + ('*' if peak >= 1.0 else ' '):>7s}"


def settling_summary(rows: list[dict]) -> str:
    """'recorded after a-b settling cycles' and whether every run reached steady state ('' when
    the rows do not say); the cells that did not are marked * in the tables."""
    settles = [r["settle_cycles"] for r in rows if r.get("settle_cycles") is not None]
    if not settles:
        return ""
    unsteady = sum(r.get("steady") is False for r in rows)
    fixed = any(r.get("steady") is None for r in rows)
    tail = (f"; steady state not reached in {unsteady} case(s), marked *" if unsteady
            else ("" if fixed else " (steady state)"))
    return f"recorded after {min(settles)}-{max(settles)} settling cycles{tail}"


def is_table3_cell(row: dict) -> bool:
    """A Table III proper case (all plug-ins, a suite controller), not the baseline or an ablation."""
    return tuple(row["case"]["plugins"]) == ("fb", "rc", "ff") and row["case"]["controller"] != BASELINE


def format_table3(rows: list[dict], with_paper: bool = True) -> str:
    """Rows of 'max (sd) rms (sd) c2c (sd)' per scale and controller, the paper's line under ours."""
    from sim.verdicts import unstable_label

    def cell(m, reason=""):
        return (f"{m[0]:5.0f} ({m[1]:3.0f}) {m[2]:5.1f} ({m[3]:3.1f}) {m[4]:4.1f} ({m[5]:3.1f})"
                if m else "      " + unstable_label(reason))

    table = [r for r in rows if is_table3_cell(r)]
    lines = ["Table III: max (sd)  RMS (sd)  cycle-to-cycle (sd), um, over the paper's five cycles; 'paper' is the "
             "paper's; then the means over the long record +- their standard error (generator/core/metrics_long.py)"]
    scales = sorted({r["case"]["scale"] for r in table})
    for s in scales:
        for r in (x for x in table if x["case"]["scale"] == s):
            n = r["case"]["controller"]
            m = r["metrics"]
            vals = None if r["unstable"] else [m[k] for k in ("max_um", "max_std_um", "rms_um",
                                                               "rms_std_um", "c2c_um", "c2c_std_um")]
            line = f"scale {s:4g}  {n}: {cell(vals, r.get('reason', ''))}{' *' if r.get('steady') is False else ''}"
            lg = r.get("long")
            if lg:
                line += (f"   | {lg['cycles']} cycles: RMS {lg['rms_um_mean']:.2f}+-{lg['rms_um_se']:.2f}"
                         f" c2c {lg['c2c_um_mean']:.2f}+-{lg['c2c_um_se']:.2f}")
            if with_paper and s in PAPER_TABLE3 and n in PAPER_TABLE3[s]:
                line += f"   | paper {cell(PAPER_TABLE3[s][n])}"
            lines.append(line)
    settling = settling_summary(rows)
    if settling:
        lines.append(settling)
    extra = [r for r in rows if r not in table]
    if extra:
        lines.append("Baseline and Fig. 10 ablations (full scale):")
        for r in extra:
            c = r["case"]
            m = r["metrics"]
            label = ("pure repetitive (RC on P_o of A)" if c["controller"] == BASELINE
                     else f"{c['controller']} {'+'.join(c['plugins'])}")
            if r["unstable"]:
                lines.append(f"  {label:34s} {unstable_label(r['reason'])}")
            else:
                lines.append(f"  {label:34s} max {m['max_um']:6.1f}  RMS {m['rms_um']:6.2f}  c2c {m['c2c_um']:5.2f}"
                             + (f"   | paper max {paper.BASELINE[0]:g} RMS {paper.BASELINE[2]:g} c2c {paper.BASELINE[4]:g}"
                                if c["controller"] == BASELINE else ""))
    lines += saturation_lines(rows)
    return "\n".join(lines)


def saturation_lines(rows: list[dict]) -> list[str]:
    """One warning per case whose run saturated the rig (sim.verdicts), in case order."""
    from sim.verdicts import saturation_warning
    out = []
    for r in rows:
        c = r["case"]
        line = saturation_warning(r.get("saturation"), f"{c['controller']} x{c['scale']:g} {'+'.join(c['plugins'])}")
        if line:
            out.append(line)
    return out

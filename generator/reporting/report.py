"""The demo's report stage: generator.reporting draws it from the run's result files.

Every number and figure comes from this run's files (frf.csv, suite.json, validation.json,
table3.json, table3_traces.npz, firmware.json); the only numbers from the paper are its own
columns, labelled 'paper'.  Nothing here runs a simulation.
"""
from __future__ import annotations

from pathlib import Path


def write_report(out: Path, args, times: dict) -> dict:
    """report.md / report.html / report.json and the figures of the run in out."""
    from .page import write_report as write
    return write(Path(out), rig=args.rig, cam=args.cam, seed=args.seed, times=times,
                 jobs=getattr(args, "jobs", None))


def console_summary(doc, val, t3) -> str:
    from .tables import format_table3, format_tables, table_i
    return "\n".join(["Table I (design):", table_i(doc), "", format_tables(val), "", format_table3(t3["rows"]),
                      f"Table III: {len(t3['rows'])} cases in {t3['wall_time_s']:.1f} s ({t3['engine']} engine)"])

"""`hydracam generate`: suite JSON -> a self-contained C99 firmware tree for one target."""
from __future__ import annotations

import argparse
from pathlib import Path

from generator.core.errors import InputError

DENSE_TABLE_POINTS = 2048     # 540 r/min: 9.1 um RMS on the 200-point table, 2.9 on 2048 (docs/camming.md)


def register(subparsers) -> None:
    from generator.codegen.render import TARGETS
    p = subparsers.add_parser("generate", help="generate firmware C for a target from a suite",
                              description="Render the controllers of a suite (with their repetitive and "
                                          "ZPETC plug-ins) into a C99 tree: hc_init/hc_step, HAL, "
                                          "telemetry protocol, Makefile and README.")
    p.add_argument("--suite", required=True, help="suite JSON written by `hydracam design`")
    p.add_argument("--controllers", default="all", help="comma-separated names (e.g. A,F) or 'all'")
    p.add_argument("--target", required=True, choices=sorted(TARGETS), help="code generation target")
    p.add_argument("--out", default=None, help="output directory (default build/fw-TARGET)")
    p.add_argument("--cam", default=None, help="cam profile CSV (angle_deg, lift_mm); default the built-in lobe")
    p.add_argument("--rpm", type=float, default=600.0, help="master speed the repetitive period is set for (r/min)")
    p.add_argument("--table-points", type=int, default=0,
                   help="cam table points a revolution (default 0: one a tick at --rpm, the paper's table and "
                        f"the emulator's at that speed; {DENSE_TABLE_POINTS} for a board that runs off --rpm, "
                        "the table the emulator's off-speed runs use)")
    p.add_argument("--validation", default=None,
                   help="validation JSON of this suite (`hydracam validate`): the automatic selection "
                        "uses only the controllers it found valid (default: every generated one)")
    p.add_argument("--verification", default=None,
                   help="verification JSON of this suite (`hydracam verify`; default SUITE.verify.json next to "
                        "the suite): generate refuses a suite whose verification is missing or failed")
    p.add_argument("--unverified", action="store_true",
                   help="generate without a passed verification; the generated README then says so at the top")
    p.set_defaults(func=run)


def load_validation(path, suite: dict) -> dict:
    """The validation results file, checked to belong to this suite."""
    import json
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: cannot read the validation results ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("controllers"), dict):
        raise InputError(f"{p}: expected the JSON of `hydracam validate` with a 'controllers' object")
    if doc.get("suite_hash") not in (None, suite["content_hash"]):
        raise InputError(f"{p}: validation of suite {str(doc['suite_hash'])[:12]}, not of this suite "
                         f"{suite['content_hash'][:12]}")
    return doc


def run(args: argparse.Namespace) -> int:
    from generator.core import cam as cam_mod
    from generator.codegen import render as firmware, fwmodel
    from generator.core.suitefile import load_suite

    suite = load_suite(args.suite)          # refuses a content_hash mismatch
    n = cam_mod.points_per_rev(args.rpm)
    if args.table_points < 0 or 0 < args.table_points < 64:
        raise InputError(f"--table-points {args.table_points}: 0 (one a tick) or at least 64")
    profile = cam_mod.load_cam_csv(args.cam, n) if args.cam else None
    table = cam_mod.CamReference(profile, rpm=args.rpm).samples
    if args.table_points:                   # off --rpm the board interpolates the table: 200 points
        table = cam_mod.fourier_resample(table, args.table_points)   # were 1.5 um off the lobe, 2048 0.001
    names = fwmodel.controller_order(suite["controllers"], args.controllers)
    validation = load_validation(args.validation, suite) if args.validation else None
    model = fwmodel.build_firmware_model(suite, names, table, suite_hash=suite["content_hash"],
                                         validation=validation, n_per_rev=n)
    unverified = check_verification(args, suite)
    out = Path(args.out or f"build/fw-{args.target}")
    files = firmware.render(model, args.target, out)
    if unverified:
        mark_unverified(out / "README.md", unverified)
        print(f"warning: UNVERIFIED firmware ({unverified})")
    print(f"{len(files)} files for {args.target} ({', '.join(names)}) written to {out}")
    return 0


def check_verification(args, suite: dict) -> str:
    """'' when the suite's verification passed; with --unverified, why it is unverified; else an
    InputError naming what is missing or which criterion failed."""
    from sim.campaign.verify import failed_criteria, load_verification, verification_path

    path = Path(args.verification) if args.verification else verification_path(args.suite)
    try:
        doc = load_verification(path, suite)
    except InputError as exc:
        if args.unverified:
            return str(exc).split(" (run ")[0]
        raise
    bad = failed_criteria(doc)
    if not bad:
        return ""
    why = f"{path}: the suite failed its tolerance spec: {'; '.join(bad)}"
    if args.unverified:
        return why
    raise InputError(why + " (pass --unverified to generate it anyway)")


def mark_unverified(readme: Path, why: str) -> None:
    """'UNVERIFIED' at the top of the generated README (after its do-not-edit banner)."""
    lines = readme.read_text().splitlines(keepends=True)
    at = 0
    if lines and lines[0].startswith("<!--"):
        at = next((i + 1 for i, ln in enumerate(lines) if "-->" in ln), 0)
    note = (f"**UNVERIFIED**: this firmware was generated with `--unverified`: {why}. "
            "Run `hydracam verify --suite SUITE` before it drives a machine.\n\n")
    readme.write_text("".join(lines[:at]) + note + "".join(lines[at:]))

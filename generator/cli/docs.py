"""`hydracam docs`: docs/figures.json from the run's artefacts, then README.md and docs/*.md from it.

    hydracam docs                          # collect from build/demo and build/bench.json, render
    hydracam docs --campaign build/campaign/tol --eval build/eval/default-s1 build/eval/default-s2
    hydracam docs --render-only            # the text again from the committed figures file
    hydracam docs --check                  # exit 1 when a committed page differs from a fresh render

A default artefact that does not exist (no `make bench` yet) keeps that section of the figures
file as it was, and says so; a path given explicitly must exist.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("docs", help="figures file from the artefacts, then README.md and docs/ from it",
                       description="Collect every figure the README and docs/ quote into one file from the "
                                   "artefacts the stages wrote, then render the pages from templates.")
    p.add_argument("--demo", help="a `hydracam demo` output folder (default: build/demo)")
    p.add_argument("--bench", help="a `hydracam bench` JSON (default: build/bench.json)")
    p.add_argument("--campaign", help="a campaign output folder holding summary.json")
    p.add_argument("--eval", nargs="+", default=[], metavar="DIR",
                   help="tools/rig_eval.py output folders (build/eval/RIG-sN) holding criteria.json")
    p.add_argument("--figures", help="the figures file (default: docs/figures.json)")
    p.add_argument("--render-only", action="store_true", help="render from the figures file, collect nothing")
    p.add_argument("--check", action="store_true",
                   help="render from the figures file and exit 1 when a committed page differs")
    p.set_defaults(func=run)


def _given(path: str | None, default: str, what: str, required_file: str | None = None):
    from generator.core.errors import InputError
    if path is None:
        p = Path(default)
        return p if (p / required_file if required_file else p).exists() else None
    p = Path(path)
    need = p / required_file if required_file else p
    if not need.exists():
        raise InputError(f"--{what} {path}: {need} does not exist")
    return p


def run(args: argparse.Namespace) -> int:
    from generator.core.errors import InputError
    from generator.reporting import docs

    fig_path = Path(args.figures) if args.figures else docs.FIGURES
    old = None
    if fig_path.exists():
        try:
            old = json.loads(fig_path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{fig_path}: not valid JSON ({exc})") from None
        if old.get("schema") != docs.SCHEMA:
            raise InputError(f"{fig_path}: schema must be {docs.SCHEMA!r}, found {old.get('schema')!r}")
    if args.check or args.render_only:
        if old is None:
            raise InputError(f"{fig_path}: does not exist (run `hydracam docs` to collect it)")
        fig = old
    else:
        demo = _given(args.demo, "build/demo", "demo", "table3.json")
        bench = _given(args.bench, "build/bench.json", "bench")
        campaign = _given(args.campaign, "", "campaign", "summary.json") if args.campaign else None
        evals = [_given(e, "", "eval", "criteria.json") for e in args.eval]
        try:
            fig, notes = docs.collect(old, demo, bench, campaign, evals)
        except (KeyError, ValueError) as exc:
            raise InputError(f"cannot collect the figures: {exc}") from None
        for n in notes:
            print(f"hydracam docs: {n}", file=sys.stderr)
        fig_path.parent.mkdir(parents=True, exist_ok=True)
        fig_path.write_text(docs.dumps(fig))
        print(f"wrote {fig_path}")
        fig = json.loads(fig_path.read_text())          # render what the file holds, as --check does
        for name in docs.copy_images(demo, campaign):
            print(f"copied {name}")
    if args.check:
        stale = docs.stale_pages(fig)
        for rel in stale:
            print(f"hydracam docs: {rel} differs from a fresh render of {fig_path}", file=sys.stderr)
        return 1 if stale else 0
    for rel, text in docs.render_all(fig).items():
        p = docs.PROJECT / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if not p.exists() or p.read_text() != text:
            p.write_text(text)
            print(f"wrote {rel}")
    return 0

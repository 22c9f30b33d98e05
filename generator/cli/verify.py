"""`hydracam verify --suite SUITE`: the suite against its tolerance spec, before firmware ships.

Runs the tolerance campaign (examples/campaign-drift.toml unless --spec) on the suite on a Dask
LocalCluster (--workers, default 1) or a scheduler, then the corner rigs of issue 25 for F, and
writes SUITE's verification file next to it (SUITE.verify.json; sim.campaign.verify), which
`hydracam generate` requires.  Exit 0 when every criterion holds, 1 when one does not (each named
with its figure), 2 on bad input.
"""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("verify", help="run the tolerance campaign and corner rigs on a suite (needed by generate)",
                       description="Prove a suite against its tolerance spec: a seeded Monte-Carlo campaign over "
                                   "oil temperature (bulk modulus, viscous friction), tool mass and supply "
                                   "pressure on the generated C firmware, and the corner rigs of issue 25; "
                                   "writes SUITE.verify.json.")
    p.add_argument("--suite", required=True, help="suite JSON written by `hydracam design`")
    p.add_argument("--spec", default=None,
                   help="tolerance campaign TOML (default examples/campaign-drift.toml; its `suite` is replaced)")
    p.add_argument("--samples", type=int, default=None, help="sample rigs (default: the spec's, 100)")
    p.add_argument("--workers", type=int, default=1, help="LocalCluster worker processes (default 1)")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler (instead of a LocalCluster)")
    p.add_argument("--out", default=None, help="campaign results folder (default: next to the suite)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from generator.core.errors import InputError
    from generator.core.suitefile import load_suite
    from sim.campaign.summary import format_summary
    from sim.campaign.verify import failed_criteria, verify_suite

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: at least 1, got {args.workers}")
    load_suite(args.suite)                      # a bad suite file is one line before any work
    doc = verify_suite(args.suite, args.spec, args.out, args.samples,
                       None if args.scheduler else args.workers, args.scheduler, not args.no_progress)
    print(format_summary({"name": "verify", "n_cases": sum(g["n"] for g in doc["groups"]),
                          "groups": [{**g, "strongest": None} for g in doc["groups"]]}))
    from sim.campaign.verify import format_bands
    for line in format_bands(doc):
        print(line)
    for x in doc["criteria"]:
        print(f"  {'holds' if x['holds'] else 'FAILS'}: {x['what']} ({x['figure']:.0%})")
    print(f"verification written to {doc['path']}; campaign report {doc['report']}")
    bad = failed_criteria(doc)
    if bad:
        print(f"hydracam verify: the suite does not hold its tolerance spec: {'; '.join(bad)}")
        return 1
    return 0

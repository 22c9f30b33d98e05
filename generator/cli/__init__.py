"""hydracam command line: one module per subcommand (parse, call, print), the top of the layers.

The only generator code that imports sim/ and supervisor/.  Every user error (bad file, bad
argument) is one line on stderr and exit status 2, never a traceback; each subcommand module
registers itself from STAGES.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# module:function that adds a subcommand; each later stage appends its own.
STAGES = (
    "generator.cli.measure:register",
    "generator.cli.design:register",
    "generator.cli.validate:register",
    "generator.cli.track:register",
    "generator.cli.table3:register",
    "generator.cli.generate:register",
    "generator.cli.emulate:register",
    "generator.cli.supervise:register",
    "generator.cli.replay:register",
    "generator.cli.demo:register",
    "generator.cli.bench:register",
    "generator.cli.campaign:register",
    "generator.cli.verify:register",
    "generator.cli.pil:register",
    "generator.cli.docs:register",
    "generator.cli.calibrate:register",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own contract)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _command_of(argv: list[str]) -> str | None:
    """The subcommand argv starts with, or None: the top level's own options (-h) come before it,
    and `hydracam -h emulate` lists every subcommand."""
    return argv[0] if argv and not argv[0].startswith("-") else None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every stage, or of the one named `only` (the stage's module name is its
    subcommand: a run imports the module it runs and no other, so `hydracam emulate --serve`
    does not import the design stack's scipy.signal and python-control, 1.8 s of CPU)."""
    parser = _Parser(prog="hydracam",
                     description="Robust performance control of an electrohydraulic cam actuator: "
                                 "measure, design, generate firmware, emulate, supervise.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    specs = [s for s in STAGES if s.split(":")[0].rsplit(".", 1)[-1] == only] or STAGES
    for spec in specs:
        module, func = spec.split(":")
        try:
            getattr(importlib.import_module(module), func)(sub)
        except ImportError as exc:               # listed, and says why, instead of vanishing
            _unavailable(sub, module, exc)
    return parser


def _unavailable(sub, module: str, exc: ImportError) -> None:
    name = module.rsplit(".", 1)[-1]
    why = f"{module} cannot be imported ({type(exc).__name__}: {exc})"
    p = sub.add_parser(name, help=f"UNAVAILABLE: {why}", add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)

    def run(args):
        from generator.core.errors import NumericalError
        raise NumericalError(f"this subcommand is unavailable: {why}")
    p.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    from generator.core.errors import InputError, NumericalError

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"hydracam {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except NumericalError as exc:
        print(f"hydracam {args.command}: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"hydracam {args.command}: interrupted", file=sys.stderr)
        return 130


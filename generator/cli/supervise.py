"""`hydracam supervise`: the operator's screen on a live board, a pty or socket, or an emulator
started in this process (`--emulator`).

Why the emulator is started here and not in supervisor/: the supervisor reads bytes and a suite
file only; starting the emulated board needs the rig and the firmware build (sim), which only the
command line may import.  The emulator runs in-process so that a new user gets a working screen
with one command and nothing to clean up; its tick thread runs in C (cffi releases the GIL), and it
listens on a pty symlinked at a fixed path, so a restarted emulator comes back where the
supervisor looks for it.
"""
from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from generator.core.errors import InputError
from generator.core.suitefile import load_suite

DEFAULT_SUITE = Path("build/suite.json")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "supervise", help="operator's screen: live telemetry, cycle figures, controller switching",
        description="Textual TUI on the board's telemetry link (a serial device or pty path, "
                    "socket://HOST:PORT, or --emulator to start the real-time emulator).  Keys: a-f "
                    "controller, r repetitive, z feedforward, -/+ and k cam scale, s stop, g resume, x clear "
                    "fault, w record, space pause view, q quit; ctrl+p lists every command.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--port", help="serial device, pty path or socket://HOST:PORT")
    src.add_argument("--emulator", action="store_true", help="start the real-time emulator and connect to it")
    p.add_argument("--baud", type=int, default=921600, help="serial baud rate (ignored for pty and socket)")
    p.add_argument("--suite", help="suite JSON the firmware was generated from (hash check; the board "
                                   "tells its controllers' names)")
    p.add_argument("--record-dir", default="recordings", help="where `w` writes recordings")
    p.set_defaults(func=run_supervise)


def suite_hash_of(path) -> str | None:
    """The content hash of the suite file at path (None without one), checked against the board's."""
    return load_suite(path)["content_hash"] if path else None


def run_supervise(args: argparse.Namespace) -> int:
    from supervisor.app import SupervisorApp
    from supervisor.link import SerialLink

    if args.baud <= 0:
        raise InputError(f"--baud: must be positive, got {args.baud}")
    suite_hash = suite_hash_of(args.suite)
    emu = None
    if args.emulator:
        emu = start_emulator(args.suite, args.baud)
        url = emu.url
        suite_hash = emu.suite_hash
    elif args.port:
        url = args.port
        if not url.startswith("socket://") and not Path(url).exists():
            raise InputError(f"--port {url}: no such device (give a serial/pty path or socket://HOST:PORT)")
    else:
        raise InputError("give --port PATH, --port socket://HOST:PORT or --emulator")
    settings = {"port": url, "baud": args.baud, "emulator": bool(args.emulator), "suite": args.suite}
    app = SupervisorApp(SerialLink(url, args.baud), suite_hash=suite_hash,
                        settings=settings, record_dir=args.record_dir)
    try:
        app.run()
    finally:
        if emu is not None:
            emu.stop()
    return 0




@dataclass
class RunningEmulator:
    emu: object
    url: str
    names: list
    suite_hash: str

    def stop(self) -> None:
        self.emu.stop()


def start_emulator(suite_path=None, baud: float | None = None) -> RunningEmulator:
    try:
        from sim.boards.realtime import RealtimeEmulator
    except ModuleNotFoundError as exc:
        raise InputError(f"--emulator: the real-time emulator is not available ({exc})") from None
    path = Path(suite_path) if suite_path else DEFAULT_SUITE
    if not path.exists():
        raise InputError(f"--emulator: no suite at {path} (give --suite FILE, written by `hydracam design`)")
    suite = load_suite(path)
    link = os.path.join(tempfile.mkdtemp(prefix="hydracam-emu-"), "board")
    kw = {} if baud is None else {"baud": baud}
    emu = RealtimeEmulator(suite, port=link, **kw).start()
    return RunningEmulator(emu, emu.port_path, list(emu.controllers), suite["content_hash"])

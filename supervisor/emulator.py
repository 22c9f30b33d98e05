"""`supervise --emulator`: start the real-time emulator (sim.realtime) in this process.

Why in-process: a new user gets a working screen with one command and nothing to clean up; the
emulator's tick thread runs its ticks in C (cffi releases the GIL), so the screen and the board
do not slow each other down.  The emulator listens on a pty symlinked at a fixed path, so a
restarted emulator comes back where the supervisor looks for it.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from sim.errors import InputError

DEFAULT_SUITE = Path("build/suite.json")


@dataclass
class RunningEmulator:
    emu: object
    url: str
    names: list
    suite_hash: str

    def stop(self) -> None:
        self.emu.stop()


def start_emulator(suite_path=None, baud: float | None = None) -> RunningEmulator:
    from generator.suite import load_suite
    try:
        from sim.realtime import RealtimeEmulator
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

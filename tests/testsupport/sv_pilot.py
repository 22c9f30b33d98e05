"""What the supervisor's Pilot tests share (no tests here): the emulated board as a module
fixture, waiting on what the operator would see, and a widget's text.

The board is testsupport.board.start_board: the real-time emulator (`hydracam emulate
--serve`, the host-built firmware closed around the C rig) in a subprocess on a pty symlink.
"""
from __future__ import annotations

import time

import pytest


def realtime_board(controllers=None):
    """A module-scoped `board` fixture: start_board on the default suite (all its controllers, or
    `controllers` in that order), stopped after the module."""
    @pytest.fixture(scope="module")
    def board(default_suite_file):
        from testsupport.board import start_board
        b = start_board(default_suite_file, **({"controllers": tuple(controllers)} if controllers else {}))
        yield b
        b.stop()
    return board


async def until(pilot, cond, timeout=5.0, step=0.05) -> bool:
    """Let the app run until cond() holds (True) or timeout seconds have passed (cond()'s value)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        await pilot.pause(step)
    return cond()


def text(app, wid) -> str:
    """The rendered text of the widget with id `wid` ('#board', ...)."""
    return str(app.query_one(wid).render())

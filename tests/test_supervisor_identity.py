"""The board tells its controllers' names (issue 16): a board generated with `--controllers F,A`
is labelled F, A by the supervisor, whatever the suite's sorted order, and a key for a controller
the board does not carry is refused on screen without changing the active controller.

The board is the real-time emulator (`hydracam emulate --serve --controllers F,A`, the
host-built firmware closed around the C rig) on a pty, as in test_supervisor_app; the app gets no
controller names at all (no suite names, no recording header): only the board's PONG.
"""
from __future__ import annotations

import asyncio

import pytest

from supervisor.app import SupervisorApp
from supervisor.link import SerialLink
from testsupport.sv_pilot import realtime_board, until as _until

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


board = realtime_board(("F", "A"))


def test_board_names_label_the_screen_and_refuse_missing_keys(board):
    async def main():
        app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash)
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).board.controller_names is not None, 10.0)
            snap = st.snapshot(1)
            assert snap.board.controller_names == ["F", "A"] and snap.board.n_controllers == 2
            assert snap.board.controller == 0                     # index 0 is F, not A
            await pilot.pause(0.3)
            text = str(app.query_one("#board").render())
            assert "controller  F" in text and "(index 0 of 2: F, A)" in text
            # B is not on this board: refused at once, with the board's names, nothing sent
            sent = len(app.session.desk.lines())
            await pilot.press("b")
            await pilot.pause(0.3)
            lines = app.session.desk.lines()
            assert "controller B: refused: controller B was not generated (this board has F, A)" in lines[sent:]
            assert "controller B was not generated" in str(app.query_one("#commands").render())
            assert st.snapshot(1).board.controller == 0
            assert not st.snapshot(1).board.status & 32               # no switch in progress
            # A is index 1 on this board (index 0 in the suite's sorted order): the switch goes there
            await pilot.press("a")
            assert await _until(pilot, lambda: st.snapshot(1).board.controller == 1, 5.0)
            await pilot.pause(0.3)
            assert "controller  A" in str(app.query_one("#board").render())
            await pilot.press("q")
    asyncio.run(main())

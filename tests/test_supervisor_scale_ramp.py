"""A scale ramp from the supervisor (issue 17): 'k' and '0.5 at 0.2' send set_scale_rate then
set_cam_scale, so the board ramps (its feedforward's preview knows the ramp); a rate above the
board's build maximum comes back rejected with the board's reason, one outside the protocol's
range is refused before it is sent, and a malformed request names what is wrong.

The board is the real-time emulator on a pty (tests/testsupport/sv_pilot.realtime_board), as in
test_supervisor_identity.
"""
from __future__ import annotations

import asyncio

import pytest

from generator.codegen import render
from supervisor import safety
from supervisor.app import SupervisorApp
from supervisor.link import SerialLink
from testsupport.sv_pilot import realtime_board, until as _until

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")

board = realtime_board(("F",))


def test_scale_requests_parse_or_name_what_is_wrong():
    assert safety.parse_scale_request("0.8") == (0.8, None)
    assert safety.parse_scale_request(0.25) == (0.25, None)
    assert safety.parse_scale_request("0.8 at 0.03") == (0.8, 0.03)
    assert safety.parse_scale_request("0.8@0.03/s") == (0.8, 0.03)
    for bad in ("", "0.8 0.03", "0.8 at", "x at 0.1", "0.8 at fast"):
        with pytest.raises(ValueError):
            safety.parse_scale_request(bad)


async def _ask(pilot, text: str) -> None:
    await pilot.press("k")
    await pilot.pause(0.2)
    for ch in text:
        await pilot.press(ch if ch != " " else "space")
    await pilot.press("enter")


def test_a_ramp_is_sent_as_rate_then_scale_and_the_board_follows(board):
    over = render.DEFAULT_CONFIG["scale_rate_per_s"] * 4        # above the build's maximum

    async def main():
        app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash)
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).board.cam_scale is not None, 10.0)
            desk = app.session.desk
            assert st.snapshot(1).board.cam_scale == pytest.approx(1.0)   # the served board starts at full scale
            await _ask(pilot, "0.5 at 0.2")
            assert await _until(pilot, lambda: desk.pending() == 0, 5.0)
            lines = desk.lines()
            assert lines[-2].startswith("scale rate 0.2/s: acknowledged at sample"), lines
            assert lines[-1].startswith("cam scale 0.5 at 0.2/s: acknowledged at sample"), lines
            # the board says where it is going and how fast (PONG), and the board panel shows it
            assert await _until(pilot, lambda: st.snapshot(1).board.scale_target == pytest.approx(0.5), 5.0)
            assert st.snapshot(1).board.scale_rate == pytest.approx(0.2)
            # 1.0 -> 0.5 at 0.2/s takes 2.5 s of board time
            assert await _until(pilot, lambda: "ramping to 0.500 at 0.2/s" in str(app.query_one("#board").render()), 2.0)
            assert st.snapshot(1).board.cam_scale > 0.5
            assert await _until(pilot, lambda: abs(st.snapshot(1).board.cam_scale - 0.5) < 1e-6, 10.0)
            await pilot.pause(0.5)
            assert "ramping to" not in str(app.query_one("#board").render())
            # faster than the build allows: the board rejects it, with its reason
            await _ask(pilot, f"0.4 at {over:g}")
            assert await _until(pilot, lambda: desk.pending() == 0, 5.0)
            lines = desk.lines()
            assert lines[-2].startswith(f"scale rate {over:g}/s: REJECTED by board (out of range)"), lines
            # outside the protocol's range: refused here, nothing sent
            n = len(desk.lines())
            await _ask(pilot, "0.4 at 1000")
            await pilot.pause(0.3)
            lines = desk.lines()
            assert lines[n:] == ["cam scale 0.4 at 1000/s: refused: scale rate 1000/s is outside [0.0001, 100]/s"], lines[n:]
            await pilot.press("q")
    asyncio.run(main())

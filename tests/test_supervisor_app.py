"""The supervisor end to end: Textual Pilot against an emulated board over a pty (issue 7).

The board is the real-time emulator (sim.boards.realtime) when it is present, else the stand-in of
testsupport.board (the same generated firmware and C rig, paced by a thread).  Each test runs
the app headless and waits on what the operator would see.
"""
from __future__ import annotations

import asyncio
import time

import pytest

from generator.core import wire as protocol
from supervisor.app import SupervisorApp
from supervisor.link import ReplayLink, SerialLink
from supervisor.recording import read_recording
from testsupport.sv_pilot import realtime_board, until as _until, text as _text

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


board = realtime_board()


def _app(board, **kw):
    return SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash, **kw)


def test_screen_shows_telemetry_and_switches_controller_after_ack(board):
    async def main():
        app = _app(board)
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).link.frames_per_s > 150 and app.refreshes > 5)
            assert "LINK OK" in _text(app, "#status")
            assert "frames/s" in _text(app, "#status")
            snap = st.snapshot()
            assert snap.index.size > 1000 and snap.board.n_controllers == len(board.names)
            first = snap.board.controller
            target = board.names[1] if first == 0 else board.names[0]
            desk, seen = app.session.desk, []
            file = desk.file
            desk.file = lambda *a, **k: seen.append(file(*a, **k).line())
            await pilot.press(target.lower())
            desk.file = file
            assert f"controller {target}: pending (try 1)" in seen    # shown as pending when sent
            assert await _until(pilot, lambda: "acknowledged" in " ".join(app.session.desk.lines()), 2.0)
            assert await _until(pilot, lambda: st.snapshot(1).board.controller == board.names.index(target), 3.0)
            await pilot.pause(0.2)
            assert f"controller  {target}" in _text(app, "#board")
            assert app.session.state.link.last_ack_latency_s < 0.5
            # refused at once, with the reason: a controller that was not generated, a bad scale
            missing = next(c for c in "ABCDEF" if c not in board.names)
            await pilot.press(missing.lower())
            await pilot.press("k")
            await pilot.pause(0.1)
            for ch in "1.5":
                await pilot.press(ch)
            await pilot.press("enter")
            await pilot.pause(0.3)
            log = " ".join(app.session.desk.lines())
            assert f"controller {missing} was not generated" in log
            assert "cam scale 1.5: refused: cam scale 1.5 is outside (0, 1]" in log
            # the plots are drawn with data (braille dots, not blanks)
            assert any(ch not in " \u2800" for ch in _text(app, "#track").split("\n", 2)[2])
            await pilot.press("q")
    asyncio.run(main())


def test_recording_round_trips_through_replay(board, tmp_path):
    async def record():
        app = _app(board, record_dir=tmp_path)
        async with app.run_test(size=(160, 48)) as pilot:
            assert await _until(pilot, lambda: app.session.state.snapshot(1).board.n_controllers is not None)
            await pilot.press("w")
            await pilot.pause(1.5)
            await pilot.press("w")
            await pilot.pause(0.1)
        return next(tmp_path.glob("*.hcrec"))
    path = asyncio.run(record())
    header, body = read_recording(path)
    assert header["suite_hash"] == board.suite_hash and header["controllers"] == board.names
    frames = protocol.FrameDecoder().feed(body)
    tlm = [f for f in frames if f.name == "telemetry"]
    n_samples = sum(len(f.records) for f in tlm)
    assert n_samples > 2000                                        # ~1.5 s at 2 kHz
    # a pulled cable mid-frame: readable up to the last whole frame
    cut = path.with_name("cut.hcrec")
    raw = path.read_bytes()
    cut.write_bytes(raw[:len(raw) - 7])
    _, body2 = read_recording(cut)
    assert len([f for f in protocol.FrameDecoder().feed(body2) if f.name == "telemetry"]) >= len(tlm) - 1

    async def replay():
        app = SupervisorApp(ReplayLink(path, speed=4.0), board_names=header["controllers"])
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.link.finished, 5.0)
            await pilot.pause(0.2)
            assert st.total_samples == n_samples
            assert "REPLAY" in _text(app, "#status")
            await pilot.press("c")
            assert "replay is read-only" in " ".join(app.session.desk.lines())
    asyncio.run(replay())


def test_pulled_link_is_shown_at_once_and_recovers(board):
    async def main():
        app = _app(board)
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).link.frames_per_s > 150)
            board.cut(2.0)
            t0 = time.monotonic()
            assert await _until(pilot, lambda: not st.snapshot(1).link.connected, 2.0)
            shown = time.monotonic() - t0
            await pilot.pause(0.1)
            assert "LINK LOST" in _text(app, "#status")
            assert shown < 1.0
            await pilot.press("s")                                 # refused while down
            assert "link is down" in " ".join(app.session.desk.lines())
            # the board's own restart takes as long as the machine's load makes it: wait for it
            # (the emulator says when it serves again), then the supervisor must be back quickly
            if not await _until(pilot, lambda: board.up_since() is not None, 60.0):
                pytest.skip("machine too slow: the emulated board did not restart within 60 s")
            up = board.up_since()
            assert await _until(pilot, lambda: st.snapshot(1).link.connected, 5.0)
            back = time.monotonic() - up
            print(f"\nreconnected {back:.2f} s after the board served again")
            assert back < 3.0                            # RETRY_OPEN_S is 0.25 s
            assert await _until(pilot, lambda: st.link.frames_per_s > 150, 5.0)
            await pilot.pause(0.1)
            assert "LINK OK" in _text(app, "#status")
            assert st.link.lost_count >= 1 and st.link.reconnects >= 1
            # the restart is an event on screen, and the cycle statistics start again
            kinds = [(e.kind, e.text) for e in app.session.events.all()]
            assert any(k == "link" and t.startswith("link lost") for k, t in kinds)
            assert any(k == "link" and t.startswith("reconnected") for k, t in kinds)
            assert any(k == "board" and "board restarted" in t for k, t in kinds)
            assert st.link.board_restarts == 1
            await pilot.pause(0.3)
            assert "board restarted" in "\n".join(line.text for line in app.query_one("#events").lines)
    asyncio.run(main())

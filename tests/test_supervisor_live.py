"""The live view in operation (issue 17): a switch shows as a marker with its letter and opens a
row of the segment table; the recording keeps the command (seq, send time, result, round trip,
applied sample) and the events, and its replay shows them again on the plots and in the log.

Against the real-time emulator of the default rig's designed suite (testsupport.board).
"""
from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import pytest
from textual import events as tx_events

from supervisor.app import SupervisorApp
from supervisor.link import ReplayLink, SerialLink
from supervisor.recording import read_recording, split_events
from testsupport.sv_pilot import realtime_board, until as _until, text as _text

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")
ROOT = Path(__file__).resolve().parents[1]


board = realtime_board()


def _top_row(app, wid) -> str:
    return _text(app, wid).split("\n")[1]


def _drawn_top_row(app, wid) -> str:
    """The plot's first raster row as the compositor gets it (BraillePlot.render_line)."""
    return "".join(seg.text for seg in app.query_one(wid).render_line(1))


def test_switch_marker_segments_and_replay_with_commands(board, tmp_path):
    names = board.names
    target = names[1]

    box = {}

    async def live():
        app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash,
                            record_dir=tmp_path)
        async with app.run_test(size=(170, 52)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).board.n_controllers is not None
                                and st.snapshot(1).link.frames_per_s > 150, 10.0)
            await pilot.press("w")                                    # record from here
            assert await _until(pilot, lambda: len(st.snapshot(1).segments) >= 1
                                and st.snapshot(1).segments[-1]["revolutions"] >= 2, 5.0)
            r0, t0 = app.refreshes, time.monotonic()
            # The key as the terminal delivers it.  Not pilot.press(): it waits until the screen
            # is idle, which at 2 kHz of telemetry took about 2 s, longer than the 1 s the switch
            # stays in view (HISTORY_CYCLES): that, not the screen, was why the live marker
            # "was never drawn" (issue 17's known gap).
            app.post_message(tx_events.Key(target.lower(), target.lower()))
            # the marker: the incoming letter on the top row of the lines the screen draws (the
            # line API's strips), while the switch is in view
            seen = await _until(pilot, lambda: target in _drawn_top_row(app, "#track"), 8.0, step=0.02)
            refresh_hz = (app.refreshes - r0) / (time.monotonic() - t0)
            print(f"\nlive switch marker drawn in view: {seen} (refresh {refresh_hz:.1f} Hz)")
            assert seen, "the live screen did not draw the switch's marker while it was in view"
            if os.environ.get("HYDRACAM_SCREENSHOT"):            # README's picture: marker in view
                await pilot.pause(0.3)
                app.save_screenshot(os.environ["HYDRACAM_SCREENSHOT"])
            sw_idx = [i for i, c in st.snapshot(1).switches if c == names.index(target)]
            assert sw_idx, "the telemetry shows no switch to the incoming controller"
            assert any(letter == target for _, letter, _ in app._w["track"].markers)
            assert await _until(pilot, lambda: st.snapshot(1).board.controller == names.index(target), 5.0)
            box["live_marker"] = seen
            # the segment table: a new row for the incoming controller, with whole revolutions
            assert await _until(pilot, lambda: st.snapshot(1).segments[-1]["revolutions"] >= 3, 5.0)
            seg = st.snapshot(1).segments
            assert [r["controller"] for r in seg[-2:]] == [0, names.index(target)]
            assert seg[-1]["max_um"] is not None and seg[-1]["rms_um"] <= seg[-1]["max_um"]
            await pilot.pause(0.2)
            table = _text(app, "#segments")
            assert f"\n{target} " in table and f"\n{names[0]} " in table
            lines = " ".join(app.session.desk.lines())
            assert f"controller {target}: acknowledged at sample" in lines
            await pilot.pause(0.5)
            await pilot.press("w")
            await pilot.pause(0.1)
            await pilot.press("q")
    asyncio.run(live())
    path = next(tmp_path.glob("*.hcrec"))
    _, body = read_recording(path)
    _, events = split_events(body)
    cmds = [e for _, e in events if e["kind"] == "command" and e["data"]["label"] == f"controller {target}"]
    final = cmds[-1]["data"]
    assert final["status"] == "accepted" and final["applied_index"] > 0 and 0 < final["rtt_s"] < 1.0
    assert final["seq"] >= 1 and final["t_sent"] > 1e9
    assert any(e["kind"] == "switch" for _, e in events)

    sw = next(e for _, e in events if e["kind"] == "switch")

    async def replay():
        link = ReplayLink(path, speed=1.0)
        app = SupervisorApp(link, board_names=names)
        async with app.run_test(size=(170, 52)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).index.size > 0, 10.0)
            # the switch again, slowed down 16x from just before it: its marker on the plot
            first = int(st.snapshot().index[0])
            link.set_speed(1 / 16)
            link.seek(max(0.0, (sw["index"] - first) * 0.0005 - 0.05))
            assert await _until(pilot, lambda: target in _top_row(app, "#track"), 30.0, step=0.05)
            assert "x0.0625" in _text(app, "#status")                    # position, length, speed
            link.set_speed(8.0)
            assert await _until(pilot, lambda: st.link.finished, 30.0)
            await pilot.pause(0.3)
            log = "\n".join(line.text for line in app.query_one("#events").lines)
            assert f"controller {target}: acknowledged at sample {final['applied_index']}" in log
            assert f"controller {names[0]} -> {target}" in log
    asyncio.run(replay())

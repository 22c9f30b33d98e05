"""The master's speed on the live view (issue 29): `emulate --serve --master PROFILE` turns the
master as the profile says, telemetry carries the board's own estimate of its speed, the board
panel shows it, and the segment table splits by speed band as well as by controller
(supervisor.segments)."""
from __future__ import annotations

import asyncio
import re

import numpy as np
import pytest

from supervisor.segments import BAND_HYST_RPM, BAND_RPM, SegmentTracker, speed_band

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


@pytest.mark.unit
def test_speed_band_is_centred_with_hysteresis():
    assert speed_band(600.0) == 600.0 and speed_band(574.0) == 550.0 and speed_band(626.0) == 650.0
    assert speed_band(0.0) is None and speed_band(2.0) is None
    # in force, a band holds to its edge plus the hysteresis, then gives way
    edge = 600.0 + BAND_RPM / 2
    assert speed_band(edge + BAND_HYST_RPM - 0.1, 600.0) == 600.0
    assert speed_band(edge + BAND_HYST_RPM + 0.1, 600.0) == 650.0


def _feed(tr, rpm, ctrl, k0, n, chunk=40):
    """n samples at master speed rpm (array or scalar) under controller ctrl, in frames of chunk."""
    rpm = np.broadcast_to(np.asarray(rpm, float), (n,))
    for a in range(0, n, chunk):
        idx = np.arange(k0 + a, k0 + min(a + chunk, n))
        sp = np.repeat(rpm[a:a + chunk:8] / 60.0, 8)[:idx.size]     # one speed a frame of 8 samples
        tr.feed(idx, np.full(idx.size, 1e-6), np.full(idx.size, ctrl), sp, 1, 0.0)
    return k0 + n


@pytest.mark.unit
def test_segments_split_by_speed_band_and_by_controller_but_not_by_ripple():
    tr = SegmentTracker()
    k = _feed(tr, 500.0, 0, 0, 2000)                                     # 1 s at 500 r/min
    t = np.arange(4000) * 0.5e-3
    k = _feed(tr, 600.0 * (1 + 0.02 * np.sin(2 * np.pi * 5 * t)), 0, k, 4000)   # step, then +-2 % at 5 Hz
    k = _feed(tr, 600.0, 2, k, 2000)                                     # a switch at 600 r/min
    _feed(tr, 0.0, 2, k, 400)                                            # the master stops
    rows = tr.rows()
    assert [(r["controller"], r["band_rpm"]) for r in rows] == [(0, 500.0), (0, 600.0), (2, 600.0), (2, None)]
    assert rows[1]["rpm_lo"] == pytest.approx(588.0, abs=0.1) and rows[1]["rpm_hi"] == pytest.approx(612.0, abs=0.1)
    assert rows[0]["revolutions"] >= 7 and rows[0]["max_um"] == pytest.approx(1.0)      # 8.3 rev/s for 1 s
    assert rows[3]["rpm_lo"] is None


@pytest.mark.integration
def test_served_master_step_shows_its_speed_and_a_new_segment(default_suite_file):
    """A board served with --master step:500:600:T: before the step the panel and the segment
    table say 500 r/min, after it 600 r/min, and the segment table has one row per band for the
    one controller (no switch was made)."""
    from supervisor.app import SupervisorApp
    from supervisor.link import SerialLink
    from testsupport.board import start_board
    from testsupport.sv_pilot import text, until

    board = start_board(default_suite_file, ("F",), extra=("--master", "step:500:600:6"))
    box = {}

    def drawn(app, rpm_at) -> bool:
        # the panels render on their own timer, behind the state under load (a fresh clone at load 5
        # read the table before the board's names and the segment's second revolution were drawn)
        last = text(app, "#segments").splitlines()[-1]
        m = re.search(r"master ([\d.]+) r/min", text(app, "#board"))
        return (last.startswith("F ") and bool(re.search(rf"\s{rpm_at:.0f}(-{rpm_at + 1:.0f})?\s", last))
                and m is not None and abs(float(m.group(1)) - rpm_at) <= 1.0)

    async def live():
        app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash)
        async with app.run_test(size=(170, 52)) as pilot:
            st = app.session.state
            assert await until(pilot, lambda: st.snapshot(1).board.master_speed_rps is not None
                               and (st.snapshot(1).segments or [{}])[-1].get("revolutions", 0) >= 2, 10.0)
            await until(pilot, lambda: drawn(app, 500.0), 5.0)
            snap = st.snapshot(1)
            box["before"] = (snap.board.master_speed_rps * 60, [dict(r) for r in snap.segments], text(app, "#board"),
                             text(app, "#segments"))
            assert await until(pilot, lambda: st.snapshot(1).segments[-1]["band_rpm"] == 600.0
                               and st.snapshot(1).segments[-1]["revolutions"] >= 3, 15.0)
            await until(pilot, lambda: drawn(app, 600.0), 5.0)
            snap = st.snapshot(1)
            box["after"] = (snap.board.master_speed_rps * 60, [dict(r) for r in snap.segments], text(app, "#board"),
                            text(app, "#segments"))
            await pilot.press("q")
    try:
        asyncio.run(live())
    finally:
        board.stop()
    for when, rpm_at in (("before", 500.0), ("after", 600.0)):
        rpm, rows, panel, table = box[when]
        print(panel, table, sep="\n")
        shown = float(re.search(r"master ([\d.]+) r/min", panel).group(1))
        assert rpm == pytest.approx(rpm_at, abs=1.0) and shown == pytest.approx(rpm_at, abs=1.0), (when, panel)
        assert rows[-1]["band_rpm"] == rpm_at and rows[-1]["controller"] == 0
        assert rows[-1]["rpm_lo"] == pytest.approx(rpm_at, abs=1.5) and rows[-1]["rpm_hi"] == pytest.approx(rpm_at, abs=1.5)
        last = table.splitlines()[-1]
        assert last.startswith("F ") and re.search(rf"\s{rpm_at:.0f}(-{rpm_at + 1:.0f})?\s", last), last
    rows = [r for r in box["after"][1] if r["band_rpm"] is not None]  # (a first frame may be the board's first tick)
    assert [(r["controller"], r["band_rpm"]) for r in rows] == [(0, 500.0), (0, 600.0)]      # no switch: one per band
    assert rows[-1]["max_um"] is not None and rows[-1]["rms_um"] <= rows[-1]["max_um"]

"""What the operator sees when a source stops, and in a replay (issue 30, items 4 and 5): Pilot.

A synthetic board (protocol frames made here, paced by the wall clock, answering pings) stands in
for the board where what is checked is the screen's own rule, not the firmware: after a link loss
every live figure is marked stale (none is carried on as if still measured); a replay's every
line carries the recorded time, and its footer lists the replay's keys.
"""
from __future__ import annotations

import asyncio
import re
import time

import pytest

from generator.core import wire as pr
from supervisor.app import SupervisorApp
from supervisor.link import LinkDown, ReplayLink
from supervisor.recording import Recorder
from testsupport.sv_pilot import text as _text, until as _until

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")

DT = 0.0005
N = 200                       # samples a revolution (600 r/min)


def _rec(k: int, controller: int = 0, status: int = 0, faults: int = 0) -> dict:
    return {"ref_m": 1e-3 * ((k % N) / N), "pos_counts": k % N, "err_m": 2e-6 if k % N else -3e-6,
            "v3m_m": 1e-3, "u_rc_m": 0.0, "u_ff_m": 0.0, "controller": controller, "plugins": 3,
            "status": status, "faults": faults, "select": 0}


def _frames(first: int, n: int, at=lambda k: {}) -> bytes:
    out = b""
    for i in range(first, first + n, 8):
        fault = at(i).get("faults", 0)
        out += b"\x00" + pr.encode_telemetry(i // 8 & 0xFF, i, [_rec(k, **at(k)) for k in range(i, i + 8)],
                                            first_fault=fault & -fault)
    return out


class SyntheticBoard:
    """2000 samples/s by the wall clock until `stop_after_s`, then silence and no port."""

    read_only = False
    name = "synthetic board"

    def __init__(self, stop_after_s: float):
        self.stop_after = stop_after_s
        self.t0 = None
        self.sent = 0
        self.out = b""

    def open(self) -> None:
        if self.t0 is not None:
            raise LinkDown("the board is gone")
        self.t0 = time.monotonic()

    def read(self) -> bytes:
        time.sleep(0.01)
        el = time.monotonic() - self.t0
        if el > self.stop_after:
            return b""
        due = int(el / DT) // 8 * 8
        data, self.out = self.out, b""
        if due > self.sent:
            data += _frames(self.sent, due - self.sent)
            self.sent = due
        return data

    def write(self, data: bytes) -> None:
        for fr in pr.FrameDecoder("host").feed(data):
            if fr.name == "ping":
                self.out += b"\x00" + pr.encode("pong", 0, token=fr.values["token"], layout_hash=pr.LAYOUT_HASH,
                                                suite_hash=0, sample_index=self.sent, n_controllers=2,
                                                controller=0, state=0, faults=0, names=pr.encode_names(["A", "F"]))

    def close(self) -> None:
        pass


def test_every_live_figure_goes_stale_when_its_source_stops():
    async def main():
        app = SupervisorApp(SyntheticBoard(stop_after_s=3.0))
        async with app.run_test(size=(170, 52)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.snapshot(1).link.samples_per_s > 1500
                                and st.snapshot(1).figures is not None, 5.0)
            await pilot.pause(0.4)
            live = _text(app, "#status")
            # (LINK OK or, if this loaded machine starves the synthetic board, DEGRADED: not judged)
            assert re.search(r"received +\d+ of 2000 samples/s\n", live) and "STALE" not in live
            assert "STALE" not in _text(app, "#segments")
            assert await _until(pilot, lambda: not st.snapshot(1).link.connected, 5.0)
            await pilot.pause(0.5)
            status, board, metrics, segs = (_text(app, w) for w in ("#status", "#board", "#metrics", "#segments"))
            print(f"\nafter the loss:\n{status}\n{segs}")
            assert "LINK LOST" in status
            # no rate goes on being shown as if measured: "received 2003 of 2000" was (issue 30)
            assert re.search(r"received - of \d+ samples/s \(STALE; no data for", status)
            assert "frames/s       -   samples/s       -   (STALE)" in status
            assert not any(ch.isdigit() for ch in status.split("frames/s")[1].split("\n")[0])
            for panel in (board, metrics, segs):
                assert panel.startswith("STALE: last data"), panel
            await pilot.press("q")
    asyncio.run(main())


T_REC = 1_600_000_000.0          # 2020-09-13: a recorded time no replay's wall clock can be near


def _recording(path) -> dict:
    """A recording made here: a note at T_REC, 8 s of telemetry with a stop (STOPPING at sample
    4000, HOLDING at 6000), a fault at 10000 and a switch to controller 1 at 12000, a command
    event at T_REC + 1 s."""
    STOP, HOLD = pr.STATUS_BITS["STOPPING"], pr.STATUS_BITS["HOLDING"]
    fault = pr.FAULT_BITS["TRACKING"]

    def at(k):
        return {"status": STOP if 4000 <= k < 6000 else HOLD if k >= 6000 else 0,
                "faults": fault if k >= 10000 else 0, "controller": 1 if k >= 12000 else 0}
    rec = Recorder(path, {"controllers": ["A", "F"], "dt_s": DT})
    rec.write_event({"t": T_REC, "kind": "note", "text": "recording to here", "level": "info", "index": None,
                     "data": {}, "seq": 0})
    rec.write(_frames(0, 2000, at))
    rec.write_event({"t": T_REC + 1.0, "kind": "command", "text": "stop (ramp to hold): acknowledged at sample 4000",
                     "level": "info", "index": 4000, "data": {"label": "stop", "status": "accepted"}, "seq": 1})
    rec.write(_frames(2000, 14000, at))
    rec.close()
    return {"state": 4000, "hold": 6000, "fault": 10000, "switch": 12000}


def test_replay_lines_carry_the_recorded_time_and_the_footer_its_keys(tmp_path):
    path = tmp_path / "r.hcrec"
    idx = _recording(path)

    async def main():
        app = SupervisorApp(ReplayLink(path, speed=8.0), board_names=["A", "F"])
        async with app.run_test(size=(170, 52)) as pilot:
            st = app.session.state
            assert await _until(pilot, lambda: st.link.finished, 15.0)
            await pilot.pause(0.3)
            evs = app.session.events.all()
            for kind, i in (("state", idx["state"]), ("state", idx["hold"]), ("fault", idx["fault"]),
                            ("switch", idx["switch"])):
                ev = next(e for e in evs if e.kind == kind and e.index == i)
                # the recorded time of that very sample (ReplayLink.time_of_index)
                assert abs(ev.t - (T_REC + i * DT)) < 1e-6, (kind, ev.t - T_REC)
            cmd = next(e for e in evs if e.kind == "command")
            assert cmd.t == T_REC + 1.0
            # every line of the log: within the recording's 8 s, and shown with that clock
            log = "\n".join(line.text for line in app.query_one("#events").lines)
            assert len(evs) >= 6 and all(T_REC <= e.t <= T_REC + 8.5 for e in evs), [(e.kind, e.t - T_REC) for e in evs]
            assert all(e.clock() in log for e in evs)
            day = time.strftime("%H:%M:%S", time.localtime(T_REC))[:5]     # HH:MM of the recording
            # the fault banner and the segment table's starts: the recorded clock too
            board = _text(app, "#board")
            assert f"FAULT TRACKING at {time.strftime('%H:%M:%S', time.localtime(T_REC + idx['fault'] * DT))}" in board
            segs = _text(app, "#segments")
            assert all(ln.split()[1].startswith(day) for ln in segs.split("\n")[1:] if ln.strip()), segs
            # the footer: the replay's keys, not the board's
            shown = {b.key for _, b, enabled, _ in app.screen.active_bindings.values() if b.show and enabled}
            assert {"p", "left", "right", "left_square_bracket", "right_square_bracket", "q"} <= shown
            assert not shown & {"a", "u", "r", "z", "k", "s", "g", "x", "w", "minus"}, shown
            # a board key still answers, with the reason
            await pilot.press("s")
            assert "replay is read-only" in " ".join(app.session.desk.lines())
            await pilot.press("q")
    asyncio.run(main())


def test_live_footer_keeps_the_board_keys():
    async def main():
        app = SupervisorApp(SyntheticBoard(stop_after_s=30.0))
        async with app.run_test(size=(170, 52)) as pilot:
            await pilot.pause(0.3)
            shown = {b.key for _, b, enabled, _ in app.screen.active_bindings.values() if b.show and enabled}
            assert {"a", "u", "s", "g", "x", "w"} <= shown and "p" not in shown
            await pilot.press("q")
    asyncio.run(main())


class SlowBoard(SyntheticBoard):
    """A healthy board whose clock runs at `rate` of real time (as `pil --free` on a loaded host):
    its index advances `rate` x 2000 a wall second; at connect the port first hands over the end of
    a frame and 800 samples of what it buffered before anyone listened, then a gap (what the board
    dropped meanwhile), then the live stream."""

    def __init__(self, rate: float, backlog_gap: int = 4376):
        super().__init__(stop_after_s=1e9)
        self.rate, self.gap = rate, backlog_gap

    def open(self) -> None:
        super().open()
        self.out = bytes(range(1, 38)) + _frames(0, 800)           # the end of a torn frame first
        self.sent = self.base = 800 + self.gap

    def read(self) -> bytes:
        time.sleep(0.01)
        due = self.base + int((time.monotonic() - self.t0) * self.rate / DT) // 8 * 8
        data, self.out = self.out, b""
        if due > self.sent:
            data += _frames(self.sent, due - self.sent)
            self.sent = due
        return data


def test_a_slow_board_is_shown_slow_not_failing():
    """issue 30 item 3: `pil --free` looked broken (LINK DEGRADED, STALE, 667 of 2000 samples/s,
    empty cycle figures, 4376 samples lost at start-up) while it was only slow."""
    async def main():
        app = SupervisorApp(SlowBoard(rate=1 / 3))
        async with app.run_test(size=(170, 52)) as pilot:
            st = app.session.state
            bad = []

            def watch():
                s = st.snapshot(1)
                if s.link.connected and app.refreshes > 2:
                    status = _text(app, "#status")
                    if "DEGRADED" in status or "STALE" in status or "STALE" in _text(app, "#metrics"):
                        bad.append(status)
                return s.figures is not None and s.link.board_time_rate < 0.5 and time.monotonic() - t0 > 8
            t0 = time.monotonic()
            assert await _until(pilot, watch, 20.0, step=0.1)
            await pilot.pause(0.3)
            status, metrics = _text(app, "#status"), _text(app, "#metrics")
            print(f"\n{status}\n{metrics}")
            # DEGRADED or STALE only where this loaded host starved the read loop itself (the screen
            # says "silent for": no byte read for over 0.3 s), never for the board's slow clock
            print(f"refreshes DEGRADED or STALE with the host's read loop stalled: {len(bad)}")
            assert all("silent for" in b for b in bad), next(b for b in bad if "silent for" not in b)
            assert "DEGRADED" not in status and "STALE" not in status + metrics
            # (the rate as measured from the PONGs on this loaded host: 0.33 or 0.34)
            assert "LINK OK" in status and re.search(r"board clock 0\.3[234]x real time \(6[4-9]\d ticks/s\)", status)
            shown = float(status.split(" samples/s")[0].split(" of ")[-1])
            assert abs(shown - 2000 / 3) < 20                      # the board's own rate, not 2000
            # the backlog of before the connection: explained, not counted as lost, no garbage
            assert "samples lost 0" in status and "garbage 0 B" in status
            assert "at connect: 4376 samples of the board's backlog skipped, 37 B of a frame" in status
            assert "over " in metrics and "cycles of 200" in metrics                 # the cycle figures
            await pilot.press("q")
    asyncio.run(main())


def _qemu_missing() -> str | None:
    from sim.boards import pil
    return pil.missing_tools()


@pytest.mark.acceptance     # issue 30's "Done when" for a free-running PIL board (make test, not make check)
@pytest.mark.skipif(_qemu_missing() is not None, reason=f"the QEMU board cannot run here: {_qemu_missing()}")
def test_a_supervised_pil_free_board_shows_its_own_clock_and_the_cycles(default_suite_file, tmp_path):
    """issue 30 item 3 on the real thing: `hydracam pil --free` (the cortex-m4f-qemu image
    free-running in QEMU, the rig on the host; hold mode: the board runs at the rate this host
    sustains) with the supervisor attached.  Shown: the board's time rate (from the board's own
    sample index in its PONGs), the cycle figures, LINK OK with no DEGRADED or STALE while the
    board is healthy (except where this host's own read loop stalled: "silent for"), and no
    sample counted lost: the backlog of before the connection is reported as such.  Wall time:
    the image build (cached in the store), QEMU's boot, then 12 s."""
    import subprocess
    import sys

    from generator.core.suitefile import load_suite
    from supervisor.link import SerialLink
    port = str(tmp_path / "board")
    p = subprocess.Popen([sys.executable, "-m", "generator.cli", "pil", "--free", "--suite", str(default_suite_file),
                          "--port", port, "--controllers", "A,C,F", "--controller", "F", "--duration", "120"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = p.stdout.readline()
        assert line.startswith("target "), line + p.stdout.read()

        async def main():
            app = SupervisorApp(SerialLink(port), suite_hash=load_suite(default_suite_file)["content_hash"])
            async with app.run_test(size=(170, 52)) as pilot:
                st = app.session.state
                bad = []
                marks = []
                ages = []

                def watch():
                    s = st.snapshot(1)
                    if s.board.sample_index is not None:
                        marks.append((time.monotonic(), s.board.sample_index))
                    if s.link.clock_settled:
                        ages.append(s.link.data_age_s)
                    if s.link.connected and s.link.clock_settled and app.refreshes > 2:
                        status = _text(app, "#status")
                        if "DEGRADED" in status or "STALE" in status or "STALE" in _text(app, "#metrics"):
                            bad.append(status)
                    return False
                assert await _until(pilot, lambda: st.snapshot(1).link.clock_settled, 40.0)
                await _until(pilot, watch, 12.0, step=0.1)
                status, metrics = _text(app, "#status"), _text(app, "#metrics")
                s = st.snapshot(1)
                (ta, ia), (tb, ib) = marks[len(marks) // 4], marks[-1]
                own = (ib - ia) * DT / (tb - ta)            # the board's index over this test's clock
                ages = [a for a in ages if a is not None]
                print(f"\n{status}\n{metrics}\ndata age max {max(ages) * 1e3:.0f} ms over {len(ages)} refreshes; board time rate: supervisor {s.link.board_time_rate:.3f}, "
                      f"index advance over the last 9 s {own:.3f}; refreshes DEGRADED or STALE with the "
                      f"host's read loop stalled: {len(bad)}; samples lost {s.link.samples_lost}")
                assert all("silent for" in b for b in bad), next(b for b in bad if "silent for" not in b)
                assert "LINK OK" in status and "STALE" not in status + metrics
                shown = re.search(r"board clock (\d\.\d\d)x real time", status)
                if own < 0.9:                                 # a board slower than real time says so
                    assert shown, status
                if shown:                                     # and the rate shown is its own
                    assert abs(float(shown.group(1)) - own) <= 0.25 * own + 0.01, (shown.group(0), own)
                assert "over " in metrics and "cycles of 200" in metrics          # the cycle figures
                assert s.link.samples_lost == 0 and "samples lost 0" in status
                await pilot.press("q")
        asyncio.run(main())
    finally:
        p.terminate()
        out = p.communicate(timeout=30)[0]
        print(out.strip().splitlines()[-1] if out.strip() else "(no output)")

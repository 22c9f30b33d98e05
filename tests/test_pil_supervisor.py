"""The supervisor against the firmware on the emulated Cortex-M4 (issue 18): Textual Pilot.

The board is `hydracam pil --free` in a subprocess: the cortex-m4f-qemu image free-running in
qemu-system-arm (SysTick), UART0 on the pty QEMU opened (symlinked), the rig on the host over
UART1.  The app opens the pty as it would a USB-serial board.  Pulling the link stops that process
(QEMU and its pty vanish, as an unplugged board) and starts a new one at the same path.
Rates are not judged (the emulated board runs slower than 2 kHz on a loaded machine); what the
operator sees is: telemetry, a switch acknowledged and then in the telemetry, loss and recovery.
"""
from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import pytest

from sim.boards import pil
from supervisor.app import SupervisorApp
from supervisor.link import SerialLink
from testsupport.sv_pilot import until as _until, text as _text

pytestmark = [pytest.mark.skipif(pil.missing_tools() is not None, reason=f"PIL: {pil.missing_tools()}"),
              pytest.mark.filterwarnings("ignore::ResourceWarning")]

CONTROLLERS = ("A", "C", "F")


class QemuBoard:
    def __init__(self, suite_file):
        self.suite_file = suite_file
        self.path = str(Path(tempfile.mkdtemp(prefix="hcpilsv-")) / "board")
        self.names = sorted(CONTROLLERS)
        from generator.core.suitefile import load_suite
        self.suite_hash = load_suite(suite_file)["content_hash"]
        self._lock = threading.Lock()
        self.proc = None
        self.qemu_pids: list[int] = []
        self.launch()

    def launch(self) -> None:
        p = subprocess.Popen([sys.executable, "-m", "generator.cli", "pil", "--free", "--suite", str(self.suite_file),
                              "--port", self.path, "--controllers", ",".join(CONTROLLERS), "--controller", "F"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = p.stdout.readline()
        if not line.startswith("target "):
            raise RuntimeError(f"the QEMU board did not start: {line}{p.stdout.read()}")
        self.qemu_pids.append(int(line.split("(pid ")[1].split(")")[0]))
        self.proc = p

    def _kill(self) -> None:
        p, self.proc = self.proc, None
        if p is not None:
            p.terminate()
            p.wait(20)
            p.stdout.close()

    def cut(self, seconds: float) -> None:
        with self._lock:
            self._kill()

        def back():
            with self._lock:
                self.launch()
        threading.Timer(seconds, back).start()

    def stop(self) -> None:
        with self._lock:
            self._kill()


@pytest.fixture(scope="module")
def board(default_suite_file):
    b = QemuBoard(default_suite_file)
    yield b
    b.stop()
    for pid in b.qemu_pids:                            # no QEMU left behind by any of the boards
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split(")")[-1].split()[0] == "Z"


def test_supervisor_switches_the_qemu_board_sees_the_ack_and_survives_a_pulled_link(board):
    async def main():
        app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash)
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.session.state
            # telemetry streams, and the board says who it is (PONG: three controllers, F active)
            assert await _until(pilot, lambda: st.snapshot().index.size > 200
                                and st.snapshot(1).board.n_controllers == 3, 20.0)
            assert "LINK OK" in _text(app, "#status")
            # F once the start-up switch's warm-up is done (`pil --free --controller F` sends
            # set_controller in the first ticks; under load the 200 samples can come before it)
            assert await _until(pilot, lambda: st.snapshot(1).board.controller == board.names.index("F"), 30.0)
            i0 = st.total_samples
            await pilot.pause(1.0)
            assert st.total_samples > i0                                  # still streaming
            # switch to A: acknowledged, then A in the telemetry (after the 400-tick warm-up)
            await pilot.press("a")
            assert await _until(pilot, lambda: "acknowledged" in " ".join(app.session.desk.lines()), 5.0)
            assert await _until(pilot, lambda: st.snapshot(1).board.controller == board.names.index("A"), 30.0)
            await pilot.pause(0.3)
            assert "controller  A" in _text(app, "#board")
            # pull the link: shown lost, then back (a new board boots at the same path)
            board.cut(2.0)
            assert await _until(pilot, lambda: not st.snapshot(1).link.connected, 5.0)
            await pilot.pause(0.1)
            assert "LINK LOST" in _text(app, "#status")
            await pilot.press("s")
            assert "link is down" in " ".join(app.session.desk.lines())
            # the new board's samples, not the old board's still in the view: its restart is seen
            # (sample index back to 0), then its own telemetry streams
            assert await _until(pilot, lambda: st.snapshot(1).link.connected and st.link.board_restarts >= 1
                                and st.snapshot(1).board.sample_index > 200, 40.0)
            await pilot.pause(0.2)
            assert "LINK OK" in _text(app, "#status")
            assert st.link.lost_count >= 1 and st.link.reconnects >= 1
            # the new board is started with F: `pil --free --controller F` sends set_controller in
            # its first ticks, and F is in the telemetry once that switch's warm-up is done (under
            # load the 200 samples above can come before it, when the board still runs its default)
            assert await _until(pilot, lambda: st.snapshot(1).board.controller == board.names.index("F"), 30.0)
            await pilot.press("q")
    asyncio.run(main())

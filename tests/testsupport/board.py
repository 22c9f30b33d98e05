"""The board for the supervisor tests (shared set-up, not a test module): the real-time emulator (sim.boards.realtime) on a pty symlink.

`start_board()` returns what the app tests need; `cut(s)` pulls the cable: the emulator is
stopped (its pty vanishes, as a USB-serial board unplugged) and a fresh one is started after s
seconds at the same symlink (plugged back in: the board restarts from sample 0).  No tests here.

The PtyBoard below is the stand-in the supervisor was first developed against, kept as the
fallback for a checkout without sim/boards/realtime.py:

Why: the supervisor was developed while the real-time emulator was being written; this thread
paces sim.boards.emulator.Emulator (the generated firmware closed around the C rig model) at 2 kHz and
moves its UART bytes through a pty pair, which is what the real-time emulator does.  `cut(s)`
pulls the cable: nothing moves either way for s seconds.  No tests here.
"""
from __future__ import annotations

import os
import threading
import time
import tty


def make_emulator(names=("A", "C", "F")):
    from testsupport.fw_fixtures import make_suite
    from sim.boards.emulator import Emulator, case_library
    from sim.rigparams import load_rig

    suite = make_suite(names)
    rig = load_rig()
    lib, _model = case_library(suite, None, 600.0, rig, realtime=True)
    return Emulator(lib, rig), suite


class PtyBoard:
    def __init__(self, emu, rate_hz: float = 2000.0, period_s: float = 0.004):
        self.emu, self.rate, self.period = emu, rate_hz, period_s
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self.master)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._cut_until = 0.0
        self.ticks = 0
        self._th = threading.Thread(target=self._loop, daemon=True)

    def start(self):
        self._th.start()
        return self

    def cut(self, seconds: float) -> None:
        self._cut_until = time.monotonic() + seconds

    def _loop(self) -> None:
        t0 = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            due = int((now - t0) * self.rate) - self.ticks
            cut = now < self._cut_until
            if not cut:
                try:
                    data = os.read(self.master, 65536)
                    if data:
                        self.emu.command(data)
                except BlockingIOError:
                    pass
                except OSError:
                    pass
            if due > 0:
                self.emu.run(due)
                self.ticks += due
            tx = self.emu.read_tx()
            if tx and not cut:
                view = memoryview(tx)
                while view and not self._stop.is_set() and time.monotonic() >= self._cut_until:
                    try:
                        n = os.write(self.master, view)
                        view = view[n:]
                    except BlockingIOError:
                        time.sleep(0.001)
                    except OSError:
                        break
            self._stop.wait(self.period)

    def stop(self) -> None:
        self._stop.set()
        self._th.join(2)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class _Board:
    """What the app tests need: a pty path, controller names, suite hash, cut(), stop()."""

    def __init__(self, path, names, suite_hash, cut, stop):
        self.path, self.names, self.suite_hash = path, names, suite_hash
        self.cut, self.stop = cut, stop


def start_board(suite_path=None, controllers=("A", "C", "F"), extra=()) -> _Board:
    """`hydracam emulate --serve` in a subprocess (its CPU is not the supervisor's), on a symlink.

    suite_path: a designed suite (the default rig's, so its controllers track the default rig);
    without it, the hand-made test suite of fw_fixtures.  extra: further options of
    `emulate --serve` (`--master step:500:600:3`, say)."""
    try:
        import sim.boards.realtime  # noqa: F401
    except ModuleNotFoundError:
        return _start_pty_board()
    import json
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from testsupport.fw_fixtures import make_suite
    tmp = Path(tempfile.mkdtemp(prefix="hcsv-"))
    if suite_path is None:
        suite = make_suite(tuple(controllers))
        (tmp / "suite.json").write_text(json.dumps(suite, sort_keys=True))
    else:
        suite = json.loads(Path(suite_path).read_text())
        (tmp / "suite.json").write_text(Path(suite_path).read_text())
    link = str(tmp / "board")
    box = {}
    lock = threading.Lock()

    def launch():
        if os.path.lexists(link):
            os.unlink(link)
        p = subprocess.Popen([sys.executable, "-m", "generator.cli", "emulate", "--serve",
                              "--suite", str(tmp / "suite.json"), "--port", link,
                              "--controllers", ",".join(controllers), *extra],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = p.stdout.readline()                    # "emulating A,C,F on ...": it is up
        if not line.startswith("emulating"):
            raise RuntimeError(f"emulator did not start: {line}{p.stdout.read()}")
        box["p"] = p
        box["up"] = time.monotonic()

    def kill():
        p = box.pop("p", None)
        if p is not None:
            p.terminate()
            out = p.communicate(timeout=20)[0]
            stop = [ln for ln in out.splitlines() if ln.startswith("stopped after")]
            if stop:
                box["report"] = _pacing(stop[-1])

    def cut(seconds: float) -> None:
        with lock:
            kill()
            box.pop("up", None)

        def back():
            with lock:
                launch()
        threading.Timer(seconds, back).start()

    def stop() -> None:
        with lock:
            kill()
    launch()
    b = _Board(link, list(controllers), suite["content_hash"], cut, stop)     # the order given: the board's
    b.kind = "realtime"
    b.up_since = lambda: box.get("up")            # when the (re)started board was serving
    b.report = lambda: box.get("report")          # the last stopped board's own pacing report
    return b


def _pacing(line: str) -> dict:
    """The emulator's stop line as numbers: its own pacing and what it dropped."""
    import re
    m = re.search(r"\((\d+) ticks\): (\d+) late ticks, worst lag ([\d.]+) ms.*?(\d+) dropped "
                  r"\((\d+) samples in (\d+) frames\)", line)
    if not m:
        raise ValueError(f"emulator report not understood: {line}")
    ticks, late, lag, _b, samples, frames = m.groups()
    return {"ticks": int(ticks), "late_ticks": int(late), "worst_lag_s": float(lag) / 1e3,
            "samples_dropped": int(samples), "frames_dropped": int(frames), "line": line}


def _start_pty_board() -> _Board:
    emu, suite = make_emulator()
    b = PtyBoard(emu).start()
    out = _Board(b.path, sorted(suite["controllers"]), suite["content_hash"], b.cut, b.stop)
    out.kind = "stand-in"
    out.up_since = lambda: None if time.monotonic() < b._cut_until else b._cut_until
    return out

"""A recording survives a kill of the supervisor (issue 17): `hydracam supervise` runs in a
pseudo-terminal as an operator would run it, records (`w`), sends a stop (`s`) and is killed
with SIGKILL; what it wrote replays: every board frame whole, the command with its outcome in
the audit trail, every sample played back."""
from __future__ import annotations

import fcntl
import os
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest

from generator.core import wire as protocol
from supervisor.link import ReplayLink
from supervisor.recording import read_recording, split_events
from supervisor.session import Session

pytestmark = [pytest.mark.filterwarnings("ignore::ResourceWarning"),
              pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="gcc not installed")]
ROOT = Path(__file__).resolve().parents[1]


def test_recording_survives_sigkill_and_replays(tmp_path):
    from test_supervisor_board import start_board
    board = start_board()
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 48, 160, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "generator.cli", "supervise", "--port", board.path,
                             "--record-dir", str(tmp_path)], stdin=slave, stdout=slave, stderr=slave,
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT), "TERM": "xterm-256color"},
                            start_new_session=True)
    os.close(slave)
    screen = bytearray()
    done = threading.Event()

    def drain():                      # a terminal that nobody reads would block the app
        while not done.is_set():
            try:
                data = os.read(master, 65536)
            except OSError:
                return
            if not data:
                return
            screen.extend(data)
    th = threading.Thread(target=drain, daemon=True)
    th.start()
    try:
        t0 = time.monotonic()
        while b"LINK OK" not in screen and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        if b"LINK OK" not in screen:
            pytest.skip("machine too slow: the supervisor did not show a live link within 60 s")
        os.write(master, b"w")
        t0 = time.monotonic()
        while not list(tmp_path.glob("*.hcrec")) and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        time.sleep(1.0)
        os.write(master, b"s")
        time.sleep(1.5)
        os.killpg(proc.pid, signal.SIGKILL)           # no cleanup of any kind
        proc.wait(10)
    finally:
        done.set()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        os.close(master)
        board.stop()
    (path,) = tmp_path.glob("*.hcrec")
    header, body = read_recording(path)
    board_bytes, events = split_events(body)
    dec = protocol.FrameDecoder()
    frames = dec.feed(board_bytes)
    assert dec.stats.crc_errors == 0 and dec.stats.truncated == 0     # only whole frames were written
    n_samples = sum(len(f.records) for f in frames if f.name == "telemetry")
    assert n_samples > 1000
    stops = [e["data"] for _, e in events if e["kind"] == "command" and e["data"].get("label", "").startswith("stop")]
    assert stops and stops[-1]["status"] in ("accepted", "rejected") and stops[-1]["rtt_s"] is not None
    assert stops[-1]["seq"] > 0 and stops[-1]["t_sent"] is not None
    # and it replays, to the last sample
    link = ReplayLink(path, speed=50.0)
    sess = Session(link)
    stop = threading.Event()
    th = threading.Thread(target=sess.run, args=(stop,))
    th.start()
    t0 = time.monotonic()
    while not sess.state.link.finished and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    stop.set()
    th.join(5)
    assert sess.state.link.finished and sess.state.total_samples == n_samples
    assert any(e.kind == "command" and e.text.startswith("stop") for e in sess.events.all())

    # and it exports: every sample to CSV, every event to JSON lines (after a header line)
    import csv
    import json
    out = subprocess.run([sys.executable, "-m", "generator.cli", "replay", str(path), "--csv", str(tmp_path / "s.csv"),
                          "--events", str(tmp_path / "e.jsonl")], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader(open(tmp_path / "s.csv")))
    assert len(rows) == n_samples and rows[0]["sample_index"].isdigit() and "err_m" in rows[0]
    lines = [json.loads(x) for x in open(tmp_path / "e.jsonl")]
    assert lines[0]["kind"] == "recording" and len(lines) == 1 + len(events)
    assert any(e["kind"] == "command" and e["data"]["label"].startswith("stop") for e in lines[1:])

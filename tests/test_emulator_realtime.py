"""Real-time emulator behind a pty / loopback socket: valid frames in sequence, a controller switch
acknowledged and applied, clients that come and go, pacing figures, clean SIGTERM shutdown."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

serial = pytest.importorskip("serial")

from generator.core import wire as pr  # noqa: E402
from sim.boards.realtime import RealtimeEmulator, decimation_for_baud  # noqa: E402

pytestmark = pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="gcc not installed")
ROOT = Path(__file__).resolve().parents[1]


def _read(port, seconds, dec, ping_seq=None):
    """Frames read for `seconds`; pings every 0.25 s keep the board's link watchdog fed."""
    frames, t0, last_ping = [], time.monotonic(), 0.0
    while time.monotonic() - t0 < seconds:
        frames += dec.feed(port.read(65536))
        if ping_seq is not None and time.monotonic() - last_ping > 0.25:
            ping_seq[0] = (ping_seq[0] + 1) % 200
            port.write(pr.encode_ping(ping_seq[0], 0x1234))
            last_ping = time.monotonic()
    return frames


def _telemetry_contiguous(frames):
    tl = [f for f in frames if f.name == "telemetry"]
    for a, b in zip(tl, tl[1:]):
        assert b.values["first_index"] == a.values["first_index"] + a.values["count"] * a.values["decimation"]
    return tl


def test_pty_frames_switch_and_reconnect(default_suite):
    names = sorted(default_suite["controllers"])
    target = names.index("F")
    with RealtimeEmulator(default_suite) as emu:
        assert emu.port_path.startswith("/dev/")
        port = serial.Serial(emu.port_path, 921600, timeout=0.02)
        dec = pr.FrameDecoder()
        seq = [0]
        _read(port, 0.2, dec, seq)                          # whatever was queued before we opened
        before = pr.DecoderStats(**vars(dec.stats))
        frames = _read(port, 0.5, dec, seq)
        assert dec.stats.crc_errors == before.crc_errors and dec.stats.seq_gaps == before.seq_gaps
        tl = _telemetry_contiguous(frames)
        assert len(tl) > 50 and all(f.values["decimation"] == 1 for f in tl)
        assert {r["controller"] for f in tl for r in f.records} == {0}

        port.write(pr.encode_set_controller(201, target))
        frames = _read(port, 1.2, dec, seq)                  # warm-up 0.2 s, then it takes over
        acks = [f.values for f in frames if f.name == "ack" and f.values["cmd_seq"] == 201]
        assert [{k: a[k] for k in ("cmd_id", "cmd_seq", "result", "reason")} for a in acks] == \
            [{"cmd_id": 0x10, "cmd_seq": 201, "result": 0, "reason": 0}]
        assert acks[0]["applied_index"] > 0                  # the tick that applied it
        tl = _telemetry_contiguous(frames)
        assert tl[-1].records[-1]["controller"] == target
        assert dec.stats.seq_gaps == before.seq_gaps and dec.stats.crc_errors == before.crc_errors

        # a client that leaves and comes back finds the rig still running
        last_index = tl[-1].values["first_index"]
        port.close()
        time.sleep(0.3)
        port = serial.Serial(emu.port_path, 921600, timeout=0.02)
        tl = _telemetry_contiguous(_read(port, 0.4, pr.FrameDecoder(), seq))    # nothing lost, order kept
        assert tl and tl[-1].values["first_index"] > last_index + 0.3 / 0.0005
        assert tl[-1].records[-1]["controller"] == target
        port.close()
        st = emu.stats()
    # timing is reported, not asserted (a loaded machine: 5.7 % late ticks seen): what is asserted is
    # exact behaviour, every tick run in order (the telemetry above contiguous, seq without gaps)
    print(f"real time: {st['ticks']} ticks, {st['late_ticks']} late "
          f"({100.0 * st['late_ticks'] / max(st['ticks'], 1):.1f} %), worst lag {st['worst_lag_s'] * 1e3:.1f} ms")
    assert st["ticks"] > tl[-1].values["first_index"]


def test_socket_port_and_decimation_for_slow_link(default_suite):
    assert decimation_for_baud(921600) == 1
    with RealtimeEmulator(default_suite, port="socket://127.0.0.1:0", baud=115200) as emu:
        assert emu.port_path.startswith("socket://127.0.0.1:")
        port = serial.serial_for_url(emu.port_path, timeout=0.02)
        frames = _read(port, 0.8, pr.FrameDecoder(), [0])
        port.close()
        st = emu.stats()
    tl = _telemetry_contiguous(frames)
    assert tl and all(f.values["decimation"] == emu.decimation > 1 for f in tl)
    assert st["bytes_out"] / max(st["running_s"], 1e-9) <= 115200 / 10 * 1.05   # paced to the baud


def test_serve_cli_stops_cleanly_on_sigterm(default_suite_file):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "generator.cli", "emulate", "--suite", str(default_suite_file),
                             "--serve"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=ROOT)
    try:
        line = proc.stdout.readline()
        assert "emulating" in line and "/dev/" in line, line + proc.stderr.read()
        path = line.split(" on ")[1].split(" ")[0]
        with serial.Serial(path, timeout=0.02) as port:
            assert any(f.name == "telemetry" for f in _read(port, 0.3, pr.FrameDecoder()))
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped after" in out and "late ticks" in out

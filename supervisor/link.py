"""Byte sources for the supervisor: a live port (path, pty or socket://) or a recording.

Why one small interface (open / read / write / close): the link worker, the decoder and the screen
are the same for a board, the emulator and a replay; only where the bytes come from differs.
`read` returns what has arrived (possibly b"") within about 20 ms and raises `LinkDown` when the
port is gone, so the worker can report the loss at once and reopen.
"""
from __future__ import annotations

import bisect
import select
import socket
import struct
import threading
import time

from generator.core import wire as protocol
from generator.core.timebase import TICK_S

from .recording import read_recording, split_events


class LinkDown(Exception):
    """The port vanished, was closed by the other end, or cannot be opened."""


class SerialLink:
    """A device or pty path (pyserial), or socket://HOST:PORT (a plain TCP socket).

    Why not pyserial for sockets: its socket handler's `in_waiting` is 0 or 1 (a select, not a
    byte count), so a read loop built on it takes one byte per call; at 2 kHz telemetry (about
    60 kB/s) the supervisor then fell behind the board by the second while the board's TCP send
    queue grew to megabytes.  Here a socket read takes whatever has arrived, up to 64 kB.
    """

    read_only = False

    def __init__(self, url: str, baud: int = 921600):
        self.url, self.baud = url, baud
        self._s = None

    @property
    def name(self) -> str:
        return self.url

    def open(self) -> None:
        if self.url.startswith("socket://"):
            self._s = _Socket(self.url)
            return
        import serial
        try:
            self._s = serial.serial_for_url(self.url, baudrate=self.baud, timeout=0.02, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkDown(f"cannot open {self.url}: {exc}") from None

    def read(self) -> bytes:
        import serial
        s = self._s
        if s is None:
            raise LinkDown("not open")
        try:
            n = s.in_waiting
            return s.read(n if n > 0 else 1)
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            raise LinkDown(f"{self.url}: {exc}") from None

    def write(self, data: bytes) -> None:
        import serial
        try:
            self._s.write(data)
        except (serial.SerialException, OSError, AttributeError) as exc:
            raise LinkDown(f"{self.url}: write failed: {exc}") from None

    def close(self) -> None:
        s, self._s = self._s, None
        if s is not None:
            try:
                s.close()
            except Exception:  # noqa: BLE001 - closing a dead port may fail in many ways
                pass


class _Socket:
    """socket://HOST:PORT with the three calls SerialLink uses (in_waiting, read, write)."""

    def __init__(self, url: str):
        host, sep, port = url[len("socket://"):].rpartition(":")
        if not sep or not port.isdigit():
            raise LinkDown(f"{url}: expected socket://HOST:PORT")
        try:
            self.sock = socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=1.0)
        except OSError as exc:
            raise LinkDown(f"cannot open {url}: {exc.strerror or exc}") from None
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(0.5)                  # writes: a stuck peer is a lost link
        self.url = url

    in_waiting = 0

    def read(self, _n: int) -> bytes:
        ready, _, _ = select.select([self.sock], [], [], 0.02)
        if not ready:
            return b""
        data = self.sock.recv(65536)
        if not data:
            raise OSError("closed by the other end")
        return data

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


class ReplayLink:
    """A recording played back at its own pace (sample index x tick), or `speed` times faster."""

    read_only = True

    def __init__(self, path, speed: float = 1.0, dt_s: float = TICK_S, clock=time.monotonic):
        self.path, self.speed, self.dt_s, self.clock = path, speed, dt_s, clock
        self.header, body = read_recording(path)
        self._body, self._events = split_events(body)     # the audit trail's events, by offset
        self._ev_next = 0
        self._released: list[dict] = []
        self._ends, self._times, self._idx = _segment_times(self._body, dt_s)
        self._last_ip: tuple[int, float] | None = None     # (telemetry index, play time) last released
        self._anchors = self._time_anchors()
        self._pos = 0          # bytes released
        self._seg = 0
        self._t0 = None
        self.finished = False
        self._lock = threading.Lock()
        self._base = 0.0       # play time at the last pause / speed change / seek
        self._since = None     # clock then
        self.paused = False
        self._seeked = False

    # --- transport controls (UI thread) ------------------------------------------------------
    @property
    def duration_s(self) -> float:
        return self._times[-1] if self._times else 0.0

    def position_s(self) -> float:
        with self._lock:
            return min(self._play_time(), self.duration_s)

    def _play_time(self) -> float:
        if self._since is None:
            return self._base
        return self._base if self.paused else self._base + (self.clock() - self._since) * self.speed

    def _rebase(self) -> None:
        self._base, self._since = self._play_time(), self.clock()

    def set_paused(self, paused: bool) -> None:
        with self._lock:
            self._rebase()
            self.paused = bool(paused)

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        with self._lock:
            self._rebase()
            self.speed = float(speed)

    def seek(self, t: float) -> float:
        """Play from time t (clamped to the recording); the screen starts afresh from there."""
        with self._lock:
            t = min(max(0.0, float(t)), self.duration_s)
            seg = bisect.bisect_left(self._times, t)
            self._seg = seg
            self._pos = self._ends[seg - 1] if seg > 0 else 0
            # the log lists every event once: skipped ones are released now, a step back
            # does not repeat the ones already listed
            upto = bisect.bisect_right([o for o, _ in self._events], self._pos)
            while self._ev_next < upto:
                self._released.append(self._events[self._ev_next][1])
                self._ev_next += 1
            self._base, self._since = t, self.clock()
            self.finished = False
            self._seeked = True
            return t

    def _time_anchors(self) -> list[tuple[float, float]]:
        """(play time, recorded wall time) pairs: every recorded event with its host time `t`, at
        the play time of its place in the stream; before the first, the header's start."""
        out = []
        for off, doc in self._events:
            try:
                t_rec = float(doc["t"])
            except (KeyError, TypeError, ValueError):
                continue
            # the play time of the first sample after the event's place in the stream
            seg = bisect.bisect_right(self._ends, off)
            while seg < len(self._idx) and self._idx[seg] is None:
                seg += 1
            play = self._times[seg] if seg < len(self._times) else (self._times[-1] if self._times else 0.0)
            out.append((play, t_rec))
        if not out:
            from datetime import datetime
            try:
                start = datetime.fromisoformat(str(self.header.get("started_utc"))).timestamp()
            except (TypeError, ValueError):
                start = 0.0
            out.append((0.0, start))
        return out

    def _recorded_at(self, play: float) -> float:
        plays = [a[0] for a in self._anchors]
        p0, t0 = self._anchors[max(0, bisect.bisect_right(plays, play) - 1)]
        return t0 + (play - p0)

    def time_of_index(self, index: int) -> float:
        """The recorded host time of sample `index` of what was just played (exact to the tick:
        the last released telemetry index and its play time, then the board's time between)."""
        ip = self._last_ip
        if ip is None:
            return self.recorded_time()
        return self._recorded_at(ip[1] + (int(index) - ip[0]) * self.dt_s)

    def recorded_time(self) -> float:
        """The host wall clock (time.time()) of the recording at the play position: the last
        recorded event before it plus the board's time since (sample index x tick), so that a
        replay's lines (faults, state changes, segment starts, the fault banner) carry the time
        they had when recorded, as its commands do.  Precise to one read of the replay (about
        10 ms of play time, times the speed)."""
        with self._lock:
            play = min(self._play_time(), self.duration_s)
        return self._recorded_at(play)

    def take_seek(self) -> bool:
        with self._lock:
            out, self._seeked = self._seeked, False
            return out

    @property
    def name(self) -> str:
        return f"replay {self.path}"

    def open(self) -> None:
        self._t0 = self.clock()
        with self._lock:
            self._since = self._t0

    def read(self) -> bytes:
        with self._lock:
            out = self._read()
        if not out:
            time.sleep(0.01)
        return out

    def _read(self) -> bytes:
        t = self._play_time()
        seg = self._seg
        while seg < len(self._ends) and self._times[seg] <= t:
            seg += 1
        if seg == self._seg:
            if seg >= len(self._ends):
                self.finished = True
            return b""
        end = self._ends[seg - 1]
        for k in range(seg - 1, self._seg - 1, -1):
            if self._idx[k] is not None:
                self._last_ip = (self._idx[k], self._times[k])
                break
        out = self._body[self._pos:end]
        self._pos, self._seg = end, seg
        while self._ev_next < len(self._events) and self._events[self._ev_next][0] <= end:
            self._released.append(self._events[self._ev_next][1])
            self._ev_next += 1
        return out

    def take_events(self) -> list[dict]:
        """Recorded events whose place in the stream has been played (oldest first)."""
        out, self._released = self._released, []
        return out

    def write(self, data: bytes) -> None:
        raise LinkDown("replay is read-only")

    def close(self) -> None:
        pass


def _segment_times(body: bytes, dt_s: float) -> tuple[list[int], list[float], list]:
    """End offset (after its delimiter), play time and telemetry first index (None: no telemetry)
    of every delimited segment.

    Times come from telemetry sample indices (peeked without a CRC check: the session's decoder
    does the checking); other frames play with the telemetry before them.
    """
    ends, times, idxs = [], [], []
    t, i0, start = 0.0, None, 0            # i0: the previous telemetry index
    tlm = protocol.BY_NAME["telemetry"].id
    while True:
        z = body.find(b"\x00", start)
        if z < 0:
            if start < len(body):                 # a torn last frame: released last, never decoded
                ends.append(len(body))
                times.append(t)
                idxs.append(None)
            return ends, times, idxs
        raw = body[start:z]
        seg_idx = None
        if raw:
            dec = protocol.cobs_decode(raw)
            if dec is not None and len(dec) >= protocol.HEADER_LEN + 4 and dec[1] == tlm:
                (idx,) = struct.unpack_from("<I", dec, protocol.HEADER_LEN)
                step = 0 if i0 is None else (idx - i0) * dt_s
                if 0 <= step <= 5.0:               # a reset or a forged index rebases, never stalls
                    t += step
                i0 = seg_idx = idx
        ends.append(z + 1)
        times.append(t)
        idxs.append(seg_idx)
        start = z + 1

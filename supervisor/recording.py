"""Raw telemetry recordings: a two-line header, then the board's bytes exactly as received.

Why raw bytes: the body is the wire stream itself (0x00-delimited COBS frames), so a file cut
short by a crash or a pulled cable is readable up to its last whole frame by the same
`FrameDecoder` that reads the link: a torn final frame has no closing delimiter and is simply
never emitted.  Every chunk is written straight to the kernel (unbuffered) and fsync'd about once a
second, so a crash of this process loses nothing that was received.

Format:  b"HYDRACAM-REC 1\\n" + JSON header (one line, sorted keys) + b"\\n" + raw bytes.
The header holds the suite hash and the settings the session ran with.

The audit trail: the session's events (commands with their sequence number, send time, ACK
result and reason, round-trip time and applied sample index; link losses and reconnects, board
restarts, faults, state changes, switches) go into the same stream, between board frames, as
host frames:  0x00 | COBS(0xEE | JSON | crc16 le) | 0x00.  The first decoded byte 0xEE is no
protocol version, so a board decoder could never take one for a board frame; `split_events`
separates them.  Board bytes are written up to the last whole frame (the torn rest waits for the
next chunk), so an event never lands inside a board frame.
"""
from __future__ import annotations

import json
import os
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

from generator.core import wire as protocol
from generator.core.errors import InputError

MAGIC = b"HYDRACAM-REC 1\n"
SCHEMA = "hydracam-recording/1"
MAX_HEADER = 64 * 1024
EVENT_TAG = 0xEE


def _frame_end(buf) -> int:
    """Length of the leading part of buf that ends after a frame's closing 0x00 (0: none)."""
    i = buf.rfind(b"\x00")
    while i > 0 and buf[i - 1] == 0:
        i -= 1
    return i + 1 if i > 0 else 0


def encode_event(doc: dict) -> bytes:
    body = bytes([EVENT_TAG]) + json.dumps(doc, sort_keys=True, default=str).encode()
    return b"\x00" + protocol.cobs_encode(body + protocol.crc16(body).to_bytes(2, "little")) + b"\x00"


def decode_event(raw: bytes) -> dict | None:
    """The event of one delimited segment (without delimiters), or None if it is not one."""
    if not raw:
        return None
    body = protocol.cobs_decode(raw)
    if body is None or len(body) < 3 or body[0] != EVENT_TAG:
        return None
    if protocol.crc16(body[:-2]) != int.from_bytes(body[-2:], "little"):
        return None
    try:
        return json.loads(body[1:-2])
    except ValueError:
        return None


def split_events(body: bytes) -> tuple[bytes, list[tuple[int, dict]]]:
    """(board bytes without the event frames, [(offset in those bytes, event dict)])."""
    out = bytearray()
    events = []
    start = 0
    while True:
        z = body.find(b"\x00", start)
        if z < 0:
            out += body[start:]
            return bytes(out), events
        seg = body[start:z]
        # cheap test first: the first decoded byte of a COBS segment is seg[1] when seg[0] > 1
        ev = decode_event(seg) if len(seg) > 3 and seg[0] > 1 and seg[1] == EVENT_TAG else None
        if ev is not None:
            events.append((len(out), ev))
        else:
            out += seg + b"\x00"
        start = z + 1

class Recorder:
    """Append raw link bytes to a file; thread-safe (`write` from the worker, `close` from the UI)."""

    def __init__(self, path, header: dict):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"schema": SCHEMA, "layout_hash": protocol.LAYOUT_HASH, "protocol_version": protocol.VERSION,
               "started_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"), **header}
        self._lock = threading.Lock()
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self._fd, MAGIC + json.dumps(doc, sort_keys=True).encode() + b"\n")
        self.bytes = 0
        self.events = 0
        self._tail = b""                       # board bytes after the last whole frame
        self._aligned = False                  # the first chunk may begin inside a frame
        self._synced = time.monotonic()

    def _out(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        now = time.monotonic()
        if now - self._synced > 1.0:
            os.fsync(self._fd)
            self._synced = now

    def write(self, data: bytes) -> None:
        with self._lock:
            if self._fd is None:
                return
            if not self._aligned:
                z = data.find(b"\x00")           # the stream joined mid-frame: that piece is no frame
                if z < 0:
                    return
                data, self._aligned = data[z:], True
            buf = self._tail + data
            cut = _frame_end(buf)
            if len(buf) - cut > protocol.MAX_FRAME:      # no frame structure at all: keep it raw
                cut = len(buf)
            self._tail = buf[cut:]
            self._out(buf[:cut])
            self.bytes += len(data)

    def write_event(self, ev) -> None:
        """One event (supervisor.events.Event, or a dict) of the audit trail."""
        doc = ev.to_json() if hasattr(ev, "to_json") else dict(ev)
        with self._lock:
            if self._fd is None:
                return
            self._out(encode_event(doc))
            self.events += 1

    def close(self) -> None:
        with self._lock:
            if self._fd is not None:
                if self._tail:
                    os.write(self._fd, self._tail)
                    self._tail = b""
                os.fsync(self._fd)
                os.close(self._fd)
                self._fd = None


def read_recording(path) -> tuple[dict, bytes]:
    """(header, raw body); a bad file is an InputError naming the file and what was expected."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{p}: cannot read recording ({exc.strerror or exc})") from None
    if not data.startswith(MAGIC):
        raise InputError(f"{p}: not a hydracam recording (expected first line {MAGIC.decode().strip()!r})")
    end = data.find(b"\n", len(MAGIC), len(MAGIC) + MAX_HEADER)
    if end < 0:
        raise InputError(f"{p}: header line 2 is missing or longer than {MAX_HEADER} bytes")
    try:
        header = json.loads(data[len(MAGIC):end])
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: header line 2 is not JSON ({exc})") from None
    if not isinstance(header, dict) or header.get("schema") != SCHEMA:
        raise InputError(f"{p}: header schema must be {SCHEMA!r}, got {header.get('schema') if isinstance(header, dict) else header!r}")
    if header.get("layout_hash") != protocol.LAYOUT_HASH:
        raise InputError(f"{p}: recorded with protocol layout {header.get('layout_hash')!r}, this supervisor "
                         f"reads {protocol.LAYOUT_HASH} (a different protocol version)")
    return header, data[end + 1:]

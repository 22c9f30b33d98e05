"""Operator commands on the wire: pending until the board's ACK, retried, then timed out.

Why a desk: every command must show "pending" until acknowledged and "timeout" if it never is
(issue 7).  Commands are retried with the *same* sequence number (MAVLink COMMAND_LONG style): the
board re-sends the stored ACK for a duplicate without applying it twice, so a lost ACK never
switches a controller twice.  The UI thread files requests; the link worker takes the frames and
hands back ACKs, so everything here is under one lock.

Honest outcomes (issue 17): the board acknowledges a command when its tick has applied it, with
the sample index; "deferred" (accepted, takes effect later, e.g. a cam scale while holding) and
"rejected" carry the board's reason.  A command that timed out is kept for LATE_KEEP_S: an ACK
that still arrives turns "no acknowledgement" into "late ACK after N ms", never a false failure.
`on_change(command)` is called (outside the lock) whenever a command changes state: the session
puts those changes in the event log and the recording.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

from generator.core import wire as protocol

REASON_TEXT = {v: protocol.REASON_TEXT.get(k) or k.lower().replace("_", " ") for k, v in protocol.REASON.items()}
RESULT_NAME = {v: k for k, v in protocol.RESULT.items()}
LATE_KEEP_S = 30.0


@dataclass
class Command:
    label: str
    msg_id: int = 0
    seq: int = 0
    frame: bytes = b""
    status: str = "pending"         # pending accepted deferred rejected timeout refused
    reason: str = ""
    late: bool = False              # the ACK came after the timeout
    applied_index: int | None = None    # board sample index at which the tick applied it
    t_wall_sent: float | None = None    # host wall clock of the first transmission
    t_filed: float = 0.0
    t_sent: float | None = None     # first transmission (latency is measured from here)
    t_last: float | None = None     # latest transmission (retries count from here)
    tries: int = 0
    latency_s: float | None = None
    silent: bool = False            # heartbeat pings: not shown in the log

    def line(self) -> str:
        if self.status == "pending":
            return f"{self.label}: pending (try {max(self.tries, 1)})"
        when = (f"late ACK after {self.latency_s * 1e3:.0f} ms" if self.late
                else f"in {self.latency_s * 1e3:.1f} ms" if self.latency_s is not None else "")
        at = f" at sample {self.applied_index}" if self.applied_index else ""
        if self.status == "accepted":
            return (f"{self.label}: applied{at}, {when}" if self.late
                    else f"{self.label}: acknowledged{at} {when}")
        if self.status == "deferred":
            return f"{self.label}: DEFERRED by board ({self.reason}), {when}"
        if self.status == "rejected":
            return f"{self.label}: REJECTED by board ({self.reason}), {when}"
        if self.status == "timeout":
            return (f"{self.label}: no acknowledgement yet after {self.tries} tries "
                    "(the board may have applied it: watch for a late ACK)")
        return f"{self.label}: refused: {self.reason}"

    def record(self) -> dict:
        """What the audit trail keeps of this command."""
        return {"label": self.label, "msg_id": self.msg_id, "seq": self.seq, "status": self.status,
                "reason": self.reason, "late": self.late, "t_sent": self.t_wall_sent, "tries": self.tries,
                "rtt_s": self.latency_s, "applied_index": self.applied_index}


class CommandDesk:
    def __init__(self, retry_s: float = 0.25, timeout_s: float = 1.5, clock=time.monotonic,
                 wall=time.time, on_change=None):
        self.retry_s, self.timeout_s, self.clock, self.wall = retry_s, timeout_s, clock, wall
        self.on_change = on_change
        self._lock = threading.Lock()
        self._seq = 0
        self._pending: dict[tuple[int, int], Command] = {}
        self._expired: dict[tuple[int, int], Command] = {}
        self.log: deque = deque(maxlen=12)
        self.last_latency_s: float | None = None

    def _changed(self, cmds) -> None:
        if self.on_change is not None:
            for c in cmds:
                if not c.silent:
                    self.on_change(c)

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def refuse(self, label: str, reason: str) -> Command:
        c = Command(label, status="refused", reason=reason, t_filed=self.clock())
        with self._lock:
            self.log.append(c)
        self._changed([c])
        return c

    def file(self, label: str, encoder, *args, silent: bool = False) -> Command:
        """Queue a command; `encoder(seq, *args)` is one of protocol.encode_*."""
        with self._lock:
            seq = self._next_seq()
            frame = encoder(seq, *args)
            msg_id = protocol.cobs_decode(frame[1:-1])[1]
            c = Command(label, msg_id, seq, frame, t_filed=self.clock(), silent=silent)
            old = self._pending.pop((c.msg_id, seq), None)   # a wrapped seq: the old one is lost
            if old is not None:
                self._expire(old)
            self._expired.pop((c.msg_id, seq), None)
            self._pending[(c.msg_id, seq)] = c
            if not silent:
                self.log.append(c)
        changed = [c] + ([old] if old is not None else [])
        self._changed(changed)
        return c

    def outbox(self) -> list[bytes]:
        """Frames due now: first sends and retries; expires what has waited too long."""
        now = self.clock()
        out, changed = [], []
        with self._lock:
            for key, c in list(self._pending.items()):
                if now - c.t_filed > self.timeout_s:
                    del self._pending[key]
                    self._expire(c)
                    changed.append(c)
                elif c.t_last is None or now - c.t_last >= self.retry_s:
                    if c.t_sent is None:
                        c.t_sent = now
                        c.t_wall_sent = self.wall()
                    c.t_last = now
                    c.tries += 1
                    out.append(c.frame)
            for key, c in list(self._expired.items()):
                if now - c.t_filed > LATE_KEEP_S:
                    del self._expired[key]
        self._changed(changed)
        return out

    def _expire(self, c: Command) -> None:
        c.status = "timeout"
        if not c.silent:
            self._expired[(c.msg_id, c.seq)] = c

    def on_ack(self, values: dict) -> Command | None:
        key = (values["cmd_id"], values["cmd_seq"])
        with self._lock:
            c = self._pending.pop(key, None)
            if c is None:
                c = self._expired.pop(key, None)
                if c is None:
                    return None              # a duplicate ACK of a retried command
                c.late = True
            c.latency_s = self.clock() - (c.t_sent if c.t_sent is not None else c.t_filed)
            result = RESULT_NAME.get(values["result"], "REJECTED")
            c.reason = REASON_TEXT.get(values["reason"], f"reason {values['reason']}") if values["reason"] else ""
            c.status = {"ACCEPTED": "accepted", "DEFERRED": "deferred"}.get(result, "rejected")
            c.applied_index = values.get("applied_index") or None
            if not c.silent:
                self.last_latency_s = c.latency_s
        self._changed([c])
        return c

    def lines(self) -> list[str]:
        with self._lock:
            return [c.line() for c in self.log]

    def pending(self) -> int:
        with self._lock:
            return sum(1 for c in self._pending.values() if not c.silent)

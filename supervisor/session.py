"""The link worker's loop: read, record, decode, update the state, send commands, keep alive.

Why a plain class, not Textual code: the same loop runs inside the app's worker thread, in the
benchmark and in tests, and it must be testable without a screen.  `run(stop)` blocks until the
event is set; every exception from the port becomes "link lost" and a reconnect attempt, never a
crash.  A PONG every HEARTBEAT_S tells the board the host is alive (the firmware's link-loss
supervision) and says how many controllers it carries and which suite it was built from.
"""
from __future__ import annotations

import threading
import time
from dataclasses import fields

from generator.core import wire as protocol

from .commands import CommandDesk
from .decode import BulkDecoder
from .events import Event, EventLog
from .link import LinkDown
from .state import TelemetryState

HEARTBEAT_S = 0.2
SILENCE_S = 0.6                 # no byte for this long: the link is lost (telemetry is 250 frames/s)
RETRY_OPEN_S = 0.25
# A live port is read at most every READ_PERIOD_S: at 2 kHz the board sends a frame every 4 ms,
# and a loop that takes each one as it comes pays the decoder's, the state's and the cycle
# trackers' fixed cost per call 250 times a second (measured: most of the worker's CPU; the
# per-sample work is columns of numpy, supervisor.decode).  Ten frames a read cost the same per
# sample and a tenth per call.  What waits meanwhile: the emulated board's pty holds 20 kB (about
# 0.33 s of 2 kHz telemetry, measured), its socket queue 0.1 s of link time (about 0.15 s), so
# 40 ms leaves most of either free; the data age shown grows by at most 40 ms (the warning is at
# 0.5 s).  While a command is pending the port is read as bytes arrive, so its ACK is seen (and
# its round trip measured) without the pause, and a filed command wakes the loop at once.
READ_PERIOD_S = 0.04


def _add_stats(a: protocol.DecoderStats, b: protocol.DecoderStats) -> protocol.DecoderStats:
    return protocol.DecoderStats(**{f.name: getattr(a, f.name) + getattr(b, f.name) for f in fields(a)})


class Session:
    def __init__(self, link, state: TelemetryState | None = None, desk: CommandDesk | None = None,
                 clock=time.monotonic):
        self.link = link
        self.clock = clock
        # a replay's lines carry the recorded time (ReplayLink.recorded_time), a live one the host's
        rec_clock = getattr(link, "recorded_time", None) if link.read_only else None
        self.events = (state.events if state is not None
                       else EventLog(clock=rec_clock) if rec_clock is not None else EventLog())
        self.state = state or TelemetryState(link.name, read_only=link.read_only, events=self.events, clock=clock)
        if rec_clock is not None and hasattr(link, "time_of_index"):
            self.state.index_clock = link.time_of_index      # each event at its own sample's recorded time
        self.desk = desk or CommandDesk()
        if self.desk.on_change is None:
            self.desk.on_change = self._command_changed
        self.events.listeners.append(self._record_event)
        self._pings: dict = {}                    # token -> Command (its send time dates the PONG)
        self._lost_at: float | None = None
        self.recorder = None
        self._rec_lock = threading.Lock()
        self._past = protocol.DecoderStats()      # totals of earlier connections
        self.decoder = BulkDecoder()
        self._token = 0
        self.bytes_in = 0
        self._wake = threading.Event()           # a command filed: send it now, not after the pause

    # --- recording (UI thread) -----------------------------------------------------------
    def set_recorder(self, recorder) -> None:
        with self._rec_lock:
            old, self.recorder = self.recorder, recorder
        if old is not None:
            self.events.add("note", f"recording stopped: {old.path}")
            old.close()
        self.state.set_link(recording=None if recorder is None else str(recorder.path))
        if recorder is not None:
            self.events.add("note", f"recording to {recorder.path}")

    # --- events ----------------------------------------------------------------------------
    def _command_changed(self, c) -> None:
        level = {"accepted": "info", "pending": "info", "deferred": "warning"}.get(c.status, "error")
        if c.status == "accepted" and c.late:
            level = "warning"
        if c.status == "pending":
            self._wake.set()
        self.events.add("command", c.line(), level, c.applied_index, **c.record())

    def _record_event(self, ev) -> None:
        with self._rec_lock:
            if self.recorder is not None:
                self.recorder.write_event(ev)

    # --- the loop (worker thread) --------------------------------------------------------
    def run(self, stop: threading.Event) -> None:
        try:
            while not stop.is_set():
                if not self._connect(stop):
                    continue
                try:
                    self._serve(stop)
                except LinkDown as exc:
                    self._lost(str(exc))
        finally:
            self.link.close()
            self.set_recorder(None)

    def _connect(self, stop: threading.Event) -> bool:
        try:
            self.link.open()
        except LinkDown as exc:
            self.state.set_link(connected=False, message=str(exc))
            stop.wait(RETRY_OPEN_S)
            return False
        self._past = _add_stats(self._past, self.decoder.stats)
        self.decoder = BulkDecoder()
        self._joined = False                      # the first frame delimiter of this connection not yet seen
        self.state.reset_stream()
        st = self.state.link
        now = self.clock()
        again = st.ever_connected
        self.state.set_link(connected=True, message="connected", last_rx=now, connected_since=now,
                            reconnects=st.reconnects + (1 if again else 0), ever_connected=True)
        if self.link.read_only:
            self.events.add("link", f"playing {self.link.name}")
        elif again:
            gap = "" if self._lost_at is None else f" after {now - self._lost_at:.1f} s"
            self.events.add("link", f"reconnected to {self.link.name}{gap}", "warning")
        else:
            self.events.add("link", f"connected to {self.link.name}")
        return True

    def _lost(self, why: str) -> None:
        self.link.close()
        self._lost_at = self.clock()
        # the rates were of the data that stopped: not carried on as if still measured
        self.state.set_link(connected=False, message=f"LINK LOST: {why}", lost_count=self.state.link.lost_count + 1,
                            frames_per_s=0.0, samples_per_s=0.0)
        self.events.add("link", f"link lost: {why}", "error", self.state.board.sample_index)

    def _serve(self, stop: threading.Event) -> None:
        last_rx = last_ping = self.clock()
        last_rates = 0.0
        t_next = 0.0                    # earliest time of the next read (READ_PERIOD_S)
        while not stop.is_set():
            rest = t_next - time.monotonic()
            if rest > 0 and not self._wake.is_set() and not self.desk.pending():
                self._wake.wait(rest)
            self._wake.clear()
            t_read = time.monotonic()
            data = self.link.read()
            now = self.clock()
            if data and not self.link.read_only:
                t_next = t_read + READ_PERIOD_S
            if data:
                last_rx = now
                self.poll(data)
            elif getattr(self.link, "finished", False):
                self.state.set_link(finished=True, message="replay finished")
            elif not self.link.read_only and now - last_rx > SILENCE_S:
                raise LinkDown(f"no data for {now - last_rx:.1f} s")
            if self.link.read_only:
                if self.link.take_seek():
                    self.state.restart_view()
                    self.decoder = BulkDecoder()
                    self.events.add("note", f"seek to {self.link.position_s():.1f} s")
                for doc in self.link.take_events():
                    # what only the host knew; switches, states, faults and restarts the
                    # replayed telemetry shows again by itself
                    if doc.get("kind") in ("command", "link", "note"):
                        self.events.insert(Event.from_json(doc))
            if not self.link.read_only:
                if now - last_ping >= HEARTBEAT_S:
                    self._token = (self._token + 1) & 0xFFFFFFFF
                    self._pings[self._token] = self.desk.file("ping", protocol.encode_ping, self._token, silent=True)
                    while len(self._pings) > 64:
                        self._pings.pop(next(iter(self._pings)))
                    last_ping = now
                out = self.desk.outbox()
                if out:
                    self.link.write(b"".join(out))
            if now - last_rates >= 0.1:
                self.state.update_rates(_add_stats(self._past, self.decoder.stats), now)
                self.state.set_link(last_rx=last_rx, last_ack_latency_s=self.desk.last_latency_s)
                if self.link.read_only:
                    self.state.set_link(replay_pos_s=self.link.position_s(), replay_len_s=self.link.duration_s,
                                        replay_speed=self.link.speed, replay_paused=self.link.paused,
                                        finished=self.link.finished)
                last_rates = now

    def poll(self, data: bytes) -> None:
        """One chunk of received bytes: record it raw, decode, dispatch."""
        self.bytes_in += len(data)
        with self._rec_lock:
            if self.recorder is not None:
                self.recorder.write(data)
        if not getattr(self, "_joined", True):
            # a connection joins the stream wherever it is: the bytes before its first delimiter
            # are the end of a frame sent before it, not garbage on the link
            z = data.find(b"\x00")
            skip = len(data) if z < 0 else z
            if skip:
                self.state.set_link(joined_mid_frame_bytes=self.state.link.joined_mid_frame_bytes + skip)
            data = data[skip:]
            self._joined = z >= 0
        tlm = []
        for fr in self.decoder.feed(data):
            name = fr.msg.name
            if name == "telemetry":
                tlm.append(fr)
            elif name == "ack":
                self.desk.on_ack(fr.values)
            elif name == "pong":
                ping = self._pings.pop(fr.values["token"], None)
                self.state.add_pong(fr.values, None if ping is None else ping.t_sent)
        self.state.add_telemetry(tlm)

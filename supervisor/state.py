"""What the screen shows, filled by the link worker and read by the UI at its own pace.

Why a shared, locked state instead of one message per frame: at 2 kHz telemetry the board sends
250 frames a second; the UI refreshes at 10 Hz and only ever needs the latest picture, so the worker
writes here and the UI takes a copy (`snapshot`) on its timer.  The UI can then never fall behind
the link, whatever the telemetry rate.
"""
from __future__ import annotations

import bisect
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from generator.core import wire as protocol

from .cycles import CycleTracker
from .decode import RECORD_DTYPE, records_array
from .events import EventLog
from .health import LinkClock
from .segments import SegmentTracker

STATE_NAMES = {v: k for k, v in protocol.STATE.items()}
FAULT_NAMES = {v: k for k, v in protocol.FAULT_BITS.items()}


def state_of_status(status: int) -> str:
    """The board's state as the telemetry status bits say it (PONG says it too, less often)."""
    if status & protocol.STATUS_BITS["HOLDING"]:
        return "HOLDING"
    if status & protocol.STATUS_BITS["STOPPING"]:
        return "STOPPING"
    return "TRACKING"


def select_text(code: int) -> str:
    """What the operator reads for a SELECT_REASON code (protocol.SELECT_TEXT)."""
    name = {v: k for k, v in protocol.SELECT_REASON.items()}.get(int(code))
    return protocol.SELECT_TEXT[name] if name else f"selection code {int(code)}"


def fault_names(bits: int) -> list[str]:
    return [name for name, bit in protocol.FAULT_BITS.items() if bits & bit]

RING = 1 << 14                     # samples kept for the plots (8 s at 2 kHz)


def _row(recs: np.ndarray, j: int) -> dict:
    """One record as a dict of Python numbers (an event's data, the fault's values)."""
    return dict(zip(recs.dtype.names, recs[j].tolist()))


@dataclass
class BoardInfo:
    """From the latest records and PONG."""
    controller: int | None = None
    plugins: int = 0
    status: int = 0
    faults: int = 0
    first_fault: int = 0                 # the fault that latched first (newer boards)
    select: int = 0                      # protocol.SELECT_REASON: 0 manual, else auto and why
    cam_scale: float | None = None
    master_speed_rps: float | None = None
    band: int | None = None          # operating band in force (telemetry `band`; set_condition)
    decimation: int = 1
    sample_index: int | None = None
    n_controllers: int | None = None     # from PONG
    controller_names: list | None = None  # from PONG: the board's names, index order
    scale_target: float | None = None    # from PONG: where the cam scale slews to ...
    scale_rate: float | None = None      # ... and at what rate (1/s); None from a board without them
    suite_hash32: int | None = None
    layout_hash: int | None = None
    state: int | None = None


@dataclass
class LinkInfo:
    source: str = ""
    connected: bool = False
    ever_connected: bool = False
    read_only: bool = False              # replay
    finished: bool = False               # replay reached the end
    message: str = "connecting"
    lost_count: int = 0
    reconnects: int = 0
    frames_per_s: float = 0.0
    samples_per_s: float = 0.0
    samples_lost: int = 0                # by sample-index gaps
    samples_before_connect: int = 0      # gaps before this connection's first PONG: the board's backlog
    joined_mid_frame_bytes: int = 0      # a connection's bytes before its first frame delimiter
    last_rx: float | None = None
    stats: protocol.DecoderStats = field(default_factory=protocol.DecoderStats)
    last_ack_latency_s: float | None = None
    recording: str | None = None
    connected_since: float | None = None     # host monotonic time of this connection
    data_age_s: float | None = None          # age of the newest sample (supervisor.health)
    board_time_rate: float = 1.0             # board seconds per host second (health.LinkClock.rate)
    clock_settled: bool = False              # that rate is known (health.LinkClock.settled)
    received_share: float | None = None      # of the samples the board made in the last window, received
    board_restarts: int = 0                  # sample index went back: the board was reset
    last_pong: float | None = None
    replay_pos_s: float | None = None        # replay: position, length, speed, paused
    replay_len_s: float | None = None
    replay_speed: float = 1.0
    replay_paused: bool = False


@dataclass
class Snapshot:
    board: BoardInfo
    link: LinkInfo
    index: np.ndarray
    ref: np.ndarray
    pos: np.ndarray
    err: np.ndarray
    figures: dict | None
    cycle_n: int
    current: np.ndarray
    previous: np.ndarray | None
    partial_cycles: int
    completed_cycles: int
    switches: list = field(default_factory=list)    # (sample index, controller index), oldest first
    fault: dict | None = None                       # the latched fault: name, index, time, value
    segments: list = field(default_factory=list)    # SegmentTracker rows, oldest first


class TelemetryState:
    """Ring of (index, r, y, e) plus board and link status; every method takes the lock."""

    def __init__(self, source: str = "", read_only: bool = False, events: EventLog | None = None,
                 clock=time.monotonic):
        self.lock = threading.Lock()
        self.events = events if events is not None else EventLog()
        self.now = clock
        self.link_clock = LinkClock()
        self._last_seen: int | None = None       # newest index of any connection (restart check)
        self._prev: dict | None = None           # last record seen: controller, status, faults
        self.switches: deque = deque(maxlen=1024)
        self.segments = SegmentTracker()
        self.fault: dict | None = None
        self.board = BoardInfo()
        self.link = LinkInfo(source=source, read_only=read_only)
        self._idx = np.zeros(RING, np.int64)
        self._r = np.full(RING, np.nan)
        self._e = np.full(RING, np.nan)
        self._n = 0                       # samples written in total
        self.cycles = CycleTracker()
        self._next_index: int | None = None
        self._live = False                       # a PONG of this connection has come back
        self.index_clock = None                  # sample index -> host time (a replay's recorded time)
        self._rate_t0 = time.monotonic()
        self._rate_idx0: int | None = None       # the board's index at the rate window's start
        self._rate_frames = 0
        self._rate_samples = 0
        self._frames_prev = 0
        self.total_samples = 0

    # --- worker side ---------------------------------------------------------------------
    def add_telemetry(self, frames: list, now: float | None = None) -> None:
        """Telemetry frames in arrival order (already decoded), received at host time `now`.

        Per frame only its header is Python work; the samples stay columns of the records array
        (supervisor.decode) from the frame to the ring, the cycle figures and the segments."""
        if not frames:
            return
        now = self.now() if now is None else now
        with self.lock:
            b = self.board
            recs_l, idx_l, gaps, heads = [], [], [], []   # gaps: (samples before it, index where it began)
            n_tot = 0

            def batch():
                if not recs_l:
                    return None, None
                if len(recs_l) == 1:
                    return recs_l[0], idx_l[0]
                return (np.frombuffer(b"".join(r.data for r in recs_l), RECORD_DTYPE),
                        np.concatenate(idx_l))

            for fr in frames:
                v = fr.values
                first, dec = v["first_index"], max(v["decimation"], 1)
                if self._last_seen is not None and first < self._last_seen - dec:
                    recs, ia = batch()
                    if recs is not None:                  # what the old run said before it ended
                        self._changes(ia, recs, heads)
                        self._board_from(recs[-1])
                    self._board_restarted(first, self._next_index is None)
                    recs_l, idx_l, gaps, heads, n_tot = [], [], [], [], 0
                if self._next_index is not None and first > self._next_index:
                    # before this connection's first PONG the stream may still be the board's
                    # backlog from before the connection (a pty's buffer): its gap is not the link's
                    if self._live:
                        self.link.samples_lost += (first - self._next_index) // dec
                    else:
                        self.link.samples_before_connect += (first - self._next_index) // dec
                    gaps.append((n_tot, self._next_index))       # a NaN marks the gap in the plots
                recs = records_array(fr)
                n = recs.size
                if n:
                    recs_l.append(recs)
                    idx_l.append(np.arange(first, first + n * dec, dec, dtype=np.int64))
                    heads.append((n_tot, v))
                    n_tot += n
                self._next_index = first + n * dec
                b.cam_scale, b.master_speed_rps, b.decimation = v["cam_scale"], v["master_speed_rps"], dec
                b.first_fault = v.get("first_fault", 0)
                b.band = v.get("band", 0)
                b.sample_index = self._next_index - dec
                self._last_seen = b.sample_index
            if b.sample_index is not None:
                self.link_clock.on_telemetry(now, b.sample_index)
            recs, ia = batch()
            if recs is not None:
                self._changes(ia, recs, heads)
                self._board_from(recs[-1])
                ra, ea = recs["ref_m"].astype(float), recs["err_m"].astype(float)
                ctl = recs["controller"].astype(np.int64)
                # each sample's master speed: its frame's (the segments split by speed band)
                starts = [h[0] for h in heads]
                spd = np.repeat([float(h[1]["master_speed_rps"]) for h in heads],
                                np.diff([*starts, recs.size]))
            else:
                ia, ra, ea, ctl = np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.int64)
                spd = np.zeros(0)
            good = ~np.isnan(ra)
            if gaps:
                at = [g[0] for g in gaps]
                self._push(np.insert(ia, at, [g[1] for g in gaps]), np.insert(ra, at, np.nan),
                           np.insert(ea, at, np.nan))
            else:
                self._push(ia, ra, ea)
            if not good.all():
                ia, ea, ctl, spd = ia[good], ea[good], ctl[good], spd[good]
            speed = b.master_speed_rps or 0.0
            self.cycles.feed(ia, ea, speed, b.decimation)
            self.segments.feed(ia, ea, ctl, spd, b.decimation, self.events.clock())
            self._rate_samples += ia.size
            self.total_samples += ia.size

    def _board_from(self, last) -> None:
        """The board's controller, plug-ins, status, faults and selection as its last record says."""
        b = self.board
        b.controller, b.plugins = int(last["controller"]), int(last["plugins"])
        b.status, b.faults, b.select = int(last["status"]), int(last["faults"]), int(last["select"])

    def restart_view(self) -> None:
        """A replay seek: the history, cycles and segments start again from the new position."""
        with self.lock:
            self.cycles = CycleTracker()
            self.segments.reset()
            self._n = 0
            self._next_index = self._last_seen = None
            self._prev = None
            self.switches.clear()

    def _board_restarted(self, first: int, after_reconnect: bool) -> None:
        """The sample index went back: the board was reset.  Its history is another run's."""
        self.link.board_restarts += 1
        how = "after the reconnect" if after_reconnect else "without a link loss"
        self.events.add("board", f"board restarted ({how}): sample index {self._last_seen} -> {first}; "
                                 "cycle statistics restart", "warning", first,
                        previous_index=self._last_seen)
        self.cycles = CycleTracker()
        self.segments.reset()
        self._n = 0
        self._next_index = None
        self._prev = None
        self.switches.clear()
        self.link_clock.reset()

    def _changes(self, index: np.ndarray, recs: np.ndarray, heads: list) -> None:
        """Switches, state changes and faults, at the sample where they happened.

        index: each record's sample index; heads: (first row, header values) of each frame."""
        keys = (recs["controller"], recs["status"], recs["faults"], recs["select"] != 0)
        p = self._prev
        if p is None:
            p = _row(recs, 0)
            if p["faults"]:
                self._fault(int(index[0]), p, heads[0][1], p["faults"])
            start = 1
        else:
            start = 0
        prev = (p["controller"], p["status"], p["faults"], p["select"] != 0)
        # the rows that differ from the one before them (the first from the last seen); the usual
        # frame has none, and only the rows that changed are looked at one by one
        changed = np.zeros(recs.size, bool)
        for col, before in zip(keys, prev):
            changed[0] |= col[0] != before
            changed[1:] |= col[1:] != col[:-1]
        changed[:start] = False
        rows = np.flatnonzero(changed).tolist()
        for j in rows:
            rec = _row(recs, j)
            if j > 0:
                p = _row(recs, j - 1)
            i = int(index[j])
            v = heads[bisect.bisect_right(heads, j, key=lambda h: h[0]) - 1][1]    # its frame's header
            sel, psel = rec["select"], p["select"]
            if (sel != 0) != (psel != 0):
                self.events.add("select", "automatic selection on" if sel else "manual selection (auto off)",
                                index=i, t=self._t(i), select=sel)
            if rec["controller"] != p["controller"]:
                self.switches.append((i, rec["controller"]))
                why = f" ({select_text(sel)})" if sel else ""
                self.events.add("switch", f"controller #{p['controller']} -> #{rec['controller']}{why}", index=i, t=self._t(i),
                                controller=rec["controller"], previous=p["controller"], select=sel)
            st, pst = state_of_status(rec["status"]), state_of_status(p["status"])
            if st != pst:
                self.events.add("state", f"state {pst} -> {st}", index=i, t=self._t(i), state=st)
            new = rec["faults"] & ~p["faults"]
            if new:
                self._fault(i, rec, v, new)
            elif p["faults"] and not rec["faults"]:
                self.events.add("fault", f"faults cleared ({' '.join(fault_names(p['faults']))})", index=i, t=self._t(i))
                self.fault = None
        self._prev = _row(recs, recs.size - 1)

    def _fault(self, i: int, rec: dict, v: dict, new_bits: int) -> None:
        first = v.get("first_fault", 0) or new_bits
        name = FAULT_NAMES.get(first) or " ".join(fault_names(new_bits))
        value = {"err_m": rec["err_m"], "ref_m": rec["ref_m"], "v3m_m": rec["v3m_m"], "pos_counts": rec["pos_counts"]}
        t = self._t(i)
        if self.fault is None:
            self.fault = {"name": name, "bits": rec["faults"], "index": i,
                          "t": self.events.clock() if t is None else t, **value}
        self.events.add("fault", f"fault latched: {' '.join(fault_names(new_bits))}"
                                 + (f" (first {name})" if first else ""), "error", i, t=t, bits=new_bits, first=name, **value)

    def _t(self, index: int) -> float | None:
        """The host time of a sample where the source knows it (a replay: ReplayLink.time_of_index),
        else None (the event log's clock, now)."""
        return None if self.index_clock is None else self.index_clock(index)

    def _push(self, ia, ra, ea) -> None:
        n = ia.size
        if n >= RING:
            ia, ra, ea, n = ia[-RING:], ra[-RING:], ea[-RING:], RING
        pos = self._n % RING
        first = min(n, RING - pos)
        self._idx[pos:pos + first], self._r[pos:pos + first], self._e[pos:pos + first] = ia[:first], ra[:first], ea[:first]
        if first < n:
            rest = n - first
            self._idx[:rest], self._r[:rest], self._e[:rest] = ia[first:], ra[first:], ea[first:]
        self._n += n

    def add_pong(self, values: dict, t_ping_sent: float | None = None, now: float | None = None) -> None:
        now = self.now() if now is None else now
        with self.lock:
            if t_ping_sent is not None:
                self.link_clock.on_pong(t_ping_sent, now, values["sample_index"])
                self._live = True
            self.link.last_pong = now
            b = self.board
            b.n_controllers, b.suite_hash32 = values["n_controllers"], values["suite_hash"]
            b.controller_names = protocol.decode_names(values["names"]) or None
            # a board older than these fields sends a shorter PONG: the decoder's default 0 rate
            rate = values.get("scale_rate", 0.0)
            b.scale_target, b.scale_rate = (values.get("scale_target"), rate) if rate > 0 else (None, None)
            b.layout_hash, b.state = values["layout_hash"], values["state"]
            if b.controller is None:
                b.controller = values["controller"]
            b.faults = values["faults"]

    def set_link(self, **changes) -> None:
        with self.lock:
            for k, v in changes.items():
                setattr(self.link, k, v)

    def update_rates(self, stats: protocol.DecoderStats, now: float) -> None:
        with self.lock:
            self.link.stats = replace(stats)
            dt = now - self._rate_t0
            if dt >= 0.5:
                self.link.frames_per_s = (stats.frames - self._frames_prev) / dt
                self.link.samples_per_s = self._rate_samples / dt
                # of what the board made meanwhile (its index's advance), the share that arrived: a
                # measure of the link alone, whatever the board's clock rate or this host's load
                idx, dec = self.board.sample_index, max(self.board.decimation, 1)
                if idx is not None and self._rate_idx0 is not None and idx > self._rate_idx0:
                    self.link.received_share = min(1.0, self._rate_samples / ((idx - self._rate_idx0) / dec))
                self._rate_idx0 = idx
                self._frames_prev, self._rate_samples, self._rate_t0 = stats.frames, 0, now

    def reset_stream(self) -> None:
        """A new connection: the sample index may restart (board reset), so forget the gap base
        and the clock offset (a restart is recognised by the index going back: _last_seen)."""
        with self.lock:
            self._next_index = None
            self._live = False
            self._rate_idx0 = None
            self.link.received_share = None
            self.link_clock.reset()
            self._rate_samples, self._rate_t0 = 0, self.now()
            self.link.samples_per_s = 0.0

    # --- UI side -------------------------------------------------------------------------
    def snapshot(self, samples: int | None = None) -> Snapshot:
        with self.lock:
            k = min(self._n, RING, samples or RING)
            sel = (np.arange(self._n - k, self._n) % RING)
            idx, r, e = self._idx[sel].copy(), self._r[sel].copy(), self._e[sel].copy()
            c = self.cycles
            link = replace(self.link, stats=replace(self.link.stats))
            if not link.read_only:
                # no age before the board's clock rate is known (the first RATE_SPAN_S of PONGs): a
                # board slower than real time would look late by the difference
                settled = self.link_clock.settled()
                link.data_age_s = self.link_clock.age(self.now()) if settled else None
                link.board_time_rate, link.clock_settled = self.link_clock.rate(), settled
            return Snapshot(replace(self.board), link,
                            idx, r, r - e, e, dict(c.figures) if c.figures else None, c.n,
                            c.current(), None if c.last_whole is None else c.last_whole.copy(),
                            c.partial_cycles, c.completed, list(self.switches)[-64:],
                            None if self.fault is None else dict(self.fault), self.segments.rows())

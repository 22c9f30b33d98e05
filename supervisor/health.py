"""How old the newest sample on screen is, and whether the link carries what the board sends.

Why an estimate from both directions: "LINK OK, 0 samples lost" said nothing when a socket
link delivered every byte a minute late (issue 17).  The board's sample index advances once a
tick (0.5 ms) on the board's own clock, so `board time = offset + index * dt` for one unknown
offset per connection.  Two bounds pin it down:

* a telemetry chunk that arrives at host time t holding index i was made before t:
  offset <= t - i dt (the smallest over recent chunks is the tightest);
* a PONG carries the board's index i_p when it answered a ping sent at host time t_s, and the
  board answered after the ping left:  offset >= t_s - i_p dt (the largest over recent PONGs).

A backlog in the board-to-host direction delays telemetry and PONGs alike, but not the ping, so
the PONG bound sees it at once; the age shown, `now - (offset + i_newest dt)`, uses the lower bound
(an upper bound on the age: never optimistic).  Both bounds are taken over a sliding window so a
slow drift of the board's crystal against the host clock cannot accumulate.
"""
from __future__ import annotations

from generator.core.timebase import TICK_S

from collections import deque

DT_S = TICK_S                       # the firmware tick (generator.core.timebase)
MAX_AGE_S = 0.5                     # older data: the header warns
MIN_RATE = 0.9                      # received / sent samples below this: the header warns
WINDOW_S = 10.0                     # bounds older than this are forgotten (crystal drift)
RATE_SETTLE_S = 1.5                 # no rate verdict in the first moments of a connection
RATE_SPAN_S = 2.0                   # PONGs this far apart date the board's time rate
REALTIME_BAND = 0.05                # a rate within this of 1 is a real-time board (its ticks come in bursts)


class LinkClock:
    """Board-index -> host-time offset from telemetry arrivals and PONGs (see module doc), and the
    board's time rate: board seconds per host second, from the PONGs (issue 30).

    Why a rate: an emulated board runs at the rate its host sustains (`pil --free`: QEMU holds
    its clock while the rig is computed), so its index advances at, say, a third of 2 kHz.  Taken
    as 2 kHz, every newer sample looked older than the last (the age grew without bound: "data
    5.3 s old") and a third of the samples "missing" ("receiving 667 of 2000 samples/s"), while the
    board was healthy.  The rate is the slope of the board's index over the host's clock between
    PONGs at least RATE_SPAN_S apart (each PONG dated by the middle of its ping's round trip); it
    is 1 until such a span exists, and the offset bounds are taken with it."""

    def __init__(self, dt_s: float = DT_S, window_s: float = WINDOW_S):
        self.dt, self.window = dt_s, window_s
        self.reset()

    def reset(self) -> None:
        self._tlm: deque = deque()         # (host arrival time, newest index)
        self._pong: deque = deque()        # (ping sent, arrival, board index)
        self.newest_index: int | None = None

    def _trim(self, now: float) -> None:
        for q in (self._tlm, self._pong):
            while len(q) > 2 and q[0][-2 if q is self._pong else 0] < now - self.window:
                q.popleft()

    def on_telemetry(self, t_arrival: float, last_index: int) -> None:
        self._tlm.append((t_arrival, last_index))
        self.newest_index = last_index if self.newest_index is None else max(self.newest_index, last_index)
        self._trim(t_arrival)

    def on_pong(self, t_ping_sent: float, t_arrival: float, board_index: int) -> None:
        self._pong.append((t_ping_sent, t_arrival, board_index))
        self._trim(t_arrival)

    def rate(self) -> float:
        """Board seconds per host second: the least-squares slope of the PONGs' board time over
        their host time (the middle of each ping's round trip); 1.0 until they span RATE_SPAN_S,
        and 1.0 within REALTIME_BAND of it (a real-time board whose ticks come in bursts)."""
        if not self.settled():
            return 1.0
        x = [(s + a) / 2 for s, a, _ in self._pong]
        y = [i * self.dt for _, _, i in self._pong]
        mx, my = sum(x) / len(x), sum(y) / len(y)
        sxx = sum((v - mx) ** 2 for v in x)
        r = sum((u - mx) * (v - my) for u, v in zip(x, y)) / sxx if sxx > 0 else 1.0
        if not r > 0 or abs(r - 1.0) < REALTIME_BAND:
            return 1.0
        return min(r, 1.0)

    def settled(self) -> bool:
        """The PONGs span RATE_SPAN_S: the rate, and with it the age, can be judged."""
        if len(self._pong) < 2:
            return False
        (s0, a0, _), (s1, a1, _) = self._pong[0], self._pong[-1]
        return (s1 + a1 - s0 - a0) / 2 >= RATE_SPAN_S

    def offset(self) -> float | None:
        step = self.dt / self.rate()        # host seconds per board tick
        hi = min((t - i * step for t, i in self._tlm), default=None)
        lo = max((s - i * step for s, _, i in self._pong), default=None)
        if lo is None:
            return hi
        return lo if hi is None else min(lo, hi)

    def age(self, now: float) -> float | None:
        """Age of the newest sample received, in seconds (None before any telemetry)."""
        off = self.offset()
        if off is None or self.newest_index is None:
            return None
        return max(0.0, now - (off + self.newest_index * self.dt / self.rate()))


def board_rate_hz(decimation: int, dt_s: float = DT_S, time_rate: float = 1.0) -> float:
    """Samples a host second the board sends at this telemetry decimation and time rate."""
    return time_rate / (dt_s * max(int(decimation), 1))


def warnings(link, board, now: float) -> list[str]:
    """What makes the picture on screen untrustworthy now (empty: all is well).

    link: LinkInfo, board: BoardInfo (supervisor.state); replays have no live verdict."""
    if link.read_only or not link.connected:
        return []
    out = []
    # judged on the board's clock (issue 30): a board at a fifth of real time (`pil --free` on a
    # loaded host) makes 0.1 s of samples in 0.5 s of this host's time, and its UART drains at its
    # pace: the newest sample is 0.5 s old here but 0.1 s of the board's time behind it
    age = link.data_age_s
    rate = link.board_time_rate if link.board_time_rate > 0 else 1.0
    if age is not None and age * rate > MAX_AGE_S:
        out.append(f"data {age:.1f} s old" + ("" if rate >= 1.0 else f" ({age * rate:.1f} s of the board's time)"))
    # the share of the board's samples that arrived (its index's advance over the same window), not
    # samples per host second against 2000: a board slower than real time, or a burst of this host's
    # load, is not a link that loses samples
    share = link.received_share
    if (link.connected_since is not None and now - link.connected_since > RATE_SETTLE_S
            and share is not None and share < MIN_RATE):
        out.append(f"receiving {share * 100:.0f} % of the board's samples")
    return out

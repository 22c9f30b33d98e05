"""The operator's screen: plots, status, cycle figures, commands; live or from a recording.

Why this shape: a link worker thread (`Session.run`) owns the port and the decoder and writes a
shared `TelemetryState`; the screen reads a snapshot on a 10 Hz timer, so it refreshes at the same
pace whatever the telemetry rate and cannot fall behind.  Every command goes through
`safety` (refused with a reason) and the `CommandDesk` (pending -> acknowledged / rejected /
timeout).  The same app plays a recording: only the link differs, and commands are refused.
"""
from __future__ import annotations

import gc
import threading
import time
from dataclasses import replace
from datetime import datetime
from pathlib import Path

import numpy as np
from textual.app import App, ComposeResult, SystemCommand
from textual.binding import Binding, BindingsMap
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Footer, Header, Input, Label, Static

from generator.core import wire as protocol
from generator.core.timebase import TICK_S

from . import health, panels, safety
from .commands import CommandDesk
from .plot import BraillePlot
from .recording import Recorder
from .session import Session
from .widgets import EventPanel

REFRESH_HZ = 10                     # 10-20 Hz asked; 10 leaves the most CPU to the link
# What a refresh costs is Textual's per-line rendering of what changed (measured at 2 kHz: the
# compositor about three quarters of the screen's CPU, the plots half of that).  Redraw rates,
# chosen per widget:
#   the two scrolling plots (reference & position, error)          REFRESH_HZ (10 Hz)
#   the link, board and cycle-figure panels (rates, data age,
#   figures that change every revolution)                          REFRESH_HZ / SLOW_EVERY
#   the one-revolution plot (a revolution every 0.1 s at 600 r/min:
#   nothing to follow within it)                                   REFRESH_HZ / SLOW_EVERY
#   the segment table (durations, revolutions)                     REFRESH_HZ / SLOW_EVERY
# each of the three slow ones on its own turn, so every refresh costs about the same; commands,
# events, warnings and any change of the link, board state, faults, selection or segments show
# at the next REFRESH_HZ refresh, whatever the turn.
SLOW_EVERY = 3
DT_S = TICK_S
HISTORY_CYCLES = 10                  # 1 s at 600 r/min: a switch marker stays in view for a second
SCALE_STEP = 0.1
REPLAY_ACTIONS = ("replay_pause", "replay_seek(-5)", "replay_seek(5)", "replay_speed(0.5)", "replay_speed(2)",
                  "pause")
GC_YOUNG = 20_000                    # gc generation-0 threshold while the screen runs (default 700)


class ScaleScreen(ModalScreen):
    """Ask for a cam scale; the answer (text) goes back to the app, which checks it."""

    DEFAULT_CSS = "ScaleScreen { align: center middle; } #box { width: 58; height: 8; border: thick $accent; background: $surface; padding: 0 1; }"
    BINDINGS = [Binding("escape", "dismiss(None)", "cancel")]

    def compose(self) -> ComposeResult:
        with Vertical(id="box"):
            yield Label("cam scale in (0, 1], optionally a ramp rate per second")
            yield Label("0.8  or  0.8 at 0.03   (Enter to send, Esc to cancel)")
            yield Input(placeholder="0.5", id="scale")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value)


class SupervisorApp(App):
    TITLE = "hydracam supervise"
    CSS = """
    #plots { width: 2fr; }
    #side { width: 58; min-width: 40; }
    #side Static { padding: 0 1; }
    #status { height: auto; }
    #board { height: auto; border-top: solid $primary; }
    #metrics { height: auto; border-top: solid $primary; }
    #commands { height: 1fr; border-top: solid $primary; }
    """
    BINDINGS = [
        *[Binding(k.lower(), f"controller('{k}')", k, show=(k == "A"), tooltip=f"switch to controller {k}")
          for k in safety.CONTROLLER_LETTERS],
        Binding("u", "auto_select", "auto", tooltip="automatic controller selection (a-f: manual)"),
        Binding("r", "toggle_plugin('RC')", "repetitive"),
        Binding("z", "toggle_plugin('FF')", "feedforward"),
        Binding("minus", f"scale_step({-SCALE_STEP})", "scale-"),
        Binding("plus,equals_sign", f"scale_step({SCALE_STEP})", "scale+"),
        Binding("k", "ask_scale", "scale…"),
        Binding("s", "stop", "stop"),
        Binding("g", "resume", "resume"),
        Binding("x", "clear_fault", "clear fault"),
        Binding("w", "record", "record"),
        Binding("space", "pause", "pause view"),
        Binding("p", "replay_pause", "play/pause", show=False),
        Binding("left", "replay_seek(-5)", "-5 s", show=False),
        Binding("right", "replay_seek(5)", "+5 s", show=False),
        Binding("left_square_bracket", "replay_speed(0.5)", "slower", show=False),
        Binding("right_square_bracket", "replay_speed(2)", "faster", show=False),
        Binding("q", "quit", "quit"),
    ]

    def __init__(self, link, *, suite_hash: str | None = None, board_names: list[str] | None = None,
                 settings: dict | None = None, record_dir="recordings", on_exit=None):
        super().__init__()
        if link.read_only:
            # the footer lists the replay's keys, not the board's (which stay bound: pressed, they
            # are refused with the reason, "replay is read-only"); the transport keys before the
            # focused widget's own (the event log scrolls on the arrows)
            self._bindings = BindingsMap([replace(b, show=True, priority=True) if b.action in REPLAY_ACTIONS
                                          else replace(b, show=b.action == "quit") for b in self.BINDINGS])
        self.link = link
        self.suite_hash = suite_hash
        self.settings = dict(settings or {})
        self.record_dir = Path(record_dir)
        self.session = Session(link, desk=CommandDesk())
        if board_names:     # what the board told before (a recording's header), until its PONG says
            self.session.state.board.controller_names = list(board_names)
        self.paused = False
        self.refreshes = 0
        self._shown: dict[str, str] = {}
        self._stop = threading.Event()
        self._on_exit = on_exit
        self._want_plugins: tuple[float, int] | None = None    # (time, flags) of the last request
        self._want_scale: tuple[float, float] | None = None
        self._alarm: tuple | None = None          # what the status panel showed last: link state, warnings
        self._cycle_n = 0                         # samples a revolution, as the last snapshot said
        self.sub_title = link.name

    # --- layout --------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            with Vertical(id="plots"):
                yield BraillePlot("reference & position, last cycles", "mm", id="track")
                yield BraillePlot("tracking error, last cycles", "um", id="error")
                yield BraillePlot("error: this cycle vs previous", "um", id="cycle")
                yield Static(id="segments")
            with Vertical(id="side"):
                yield Static(id="status")
                yield Static(id="board")
                yield Static(id="metrics")
                yield Static(id="commands")
                yield EventPanel(id="events")
        yield Footer()

    def on_mount(self) -> None:
        # held, not queried: a modal screen on top must not hide them from the refresh
        self._w = {k: self.query_one(f"#{k}") for k in ("status", "board", "metrics", "commands",
                                                        "track", "error", "cycle", "events", "segments")}
        # Everything alive now (Textual, numpy, the widgets) lives as long as the app: moved out of
        # the collector's reach, a full collection scans only what the stream allocates.  A full
        # collection over a large heap holds the interpreter for tens of ms, long enough for the
        # board's UART FIFO to overflow (48 samples dropped in a 5 s benchmark in CI's process).
        gc.collect()
        gc.freeze()
        # At 2 kHz the screen and the worker allocate thousands of short-lived containers a second
        # (strips, segments, arrays); with the default 700 the young generation was collected 18
        # times a second and objects that live one refresh (0.1 s) were promoted and collected
        # again in the older ones (measured: 6 ms of CPU a second).  A larger young generation lets
        # them die first; one young collection still takes about a millisecond.
        self._gc_threshold = gc.get_threshold()
        gc.set_threshold(GC_YOUNG, *self._gc_threshold[1:])
        self.run_worker(self._io, thread=True, exclusive=True, name="link", group="link")
        self.set_interval(1 / REFRESH_HZ, self.refresh_view)

    def _io(self) -> None:
        self.session.run(self._stop)

    def on_unmount(self) -> None:
        self._stop.set()
        if getattr(self, "_gc_threshold", None):
            gc.set_threshold(*self._gc_threshold)        # the process outlives the app (tests)

    async def action_quit(self) -> None:
        self._stop.set()
        self.exit()

    # --- refresh (UI thread, REFRESH_HZ) --------------------------------------------------
    def refresh_view(self) -> None:
        # the samples the plots show (HISTORY_CYCLES revolutions, twice over for the NaN marks of
        # gaps), not the whole ring: a quarter of the copying at 600 r/min
        n = self._cycle_n
        s = self.session.state.snapshot(samples=2 * HISTORY_CYCLES * n + 64 if n else None)
        self._cycle_n = s.cycle_n
        self.refreshes += 1
        now = time.monotonic()
        turn = self.refreshes % SLOW_EVERY
        names = safety.controller_names(s.board)
        warn = health.warnings(s.link, s.board, now)
        # a change of the link, the board (controller, state, faults, selection), the segments or a
        # warning shows at once, whatever the turn
        alarm = (s.link.connected, s.link.message, s.link.finished, s.board.faults, s.board.controller,
                 s.board.state, s.board.select, len(s.segments), tuple(warn), self.paused, panels.is_stale(s))
        changed = alarm != self._alarm
        self._alarm = alarm
        if turn == 0 or changed:
            self._panel("status", panels.link_text(s, now, self.paused))
            self._panel("board", panels.board_text(s, self.suite_hash, now))
            self._panel("metrics", panels.metrics_text(s, now))
        if turn == 2 or changed:
            self._panel("segments", panels.segments_text(s.segments, names, stale=panels.stale_note(s, now)))
        self._panel("commands", panels.commands_text(self.session.desk.lines()))
        self._w["events"].pull(self.session.events, names)
        sub = self.link.name + (f"  ⚠ {'; '.join(warn)}" if warn else "") + ("  [PAUSED]" if self.paused else "")
        if sub != self.sub_title:
            self.sub_title = sub
        if not self.paused:
            self._plots(s, cycle=turn == 1)

    def _panel(self, key: str, text) -> None:
        # an update re-lays out the side column: skip it when nothing visible changed
        old = self._shown.get(key)
        if old != text.plain:
            self._shown[key] = text.plain
            # a re-layout only when the panel's height (its line count) changes
            self._w[key].update(text, layout=old is None or old.count("\n") != text.plain.count("\n"))

    def _plots(self, s, cycle: bool = True) -> None:
        n = s.cycle_n or 200
        window = HISTORY_CYCLES * n * max(s.board.decimation, 1)
        msg = "" if s.link.connected or s.link.read_only else "LINK LOST"
        if panels.is_stale(s) and s.link.data_age_s is not None:
            msg = f"{msg or 'STALE'}: data {s.link.data_age_s:.1f} s old"
        if s.index.size:
            last = int(s.index[-1])
            keep = s.index > last - window
            x = (s.index[keep] - last) * DT_S
            ref, pos, err = s.ref[keep], s.pos[keep], s.err[keep]
        else:
            x = ref = pos = err = np.zeros(0)
        xr = (-window * DT_S, 0.0)
        last_i = int(s.index[-1]) if s.index.size else 0
        marks = panels.marker_list(s, self.session.events.since(max(0, len(self.session.events) - 200)),
                                   safety.controller_names(s.board),
                                   lambda i: (i - last_i) * DT_S)
        self._w["track"].set_series(
            [(x, ref * 1e3, "yellow", "reference r"), (x, pos * 1e3, "cyan", "position y")], xr, message=msg,
            markers=marks)
        self._w["error"].set_series([(x, err * 1e6, "red", "e = r - y")], xr, message=msg, markers=marks)
        if not cycle:
            return
        cur = s.current * 1e6
        series = []
        if s.previous is not None:
            series.append((np.arange(s.previous.size), s.previous * 1e6, "grey62", "previous cycle"))
        series.append((np.arange(cur.size), cur, "bright_red", "this cycle"))
        self._w["cycle"].set_series(series, (0, max(n - 1, 1)), message=msg)

    # --- commands ------------------------------------------------------------------------
    def _snap(self):
        return self.session.state.snapshot(samples=1)

    def _refused(self, label: str, reason: str) -> None:
        self.session.desk.refuse(label, reason)
        self.notify(f"{label} refused: {reason}", severity="warning", timeout=4)

    def action_controller(self, name: str) -> None:
        s = self._snap()
        label = f"controller {name}"
        why, idx = safety.check_controller(name, s.board, s.link)
        if why:
            return self._refused(label, why)
        if idx == s.board.controller:
            return self._refused(label, f"{name} is already active")
        self.session.desk.file(label, protocol.encode_set_controller, idx)

    def action_auto_select(self) -> None:
        s = self._snap()
        why = safety.link_refusal(s.link)
        if why:
            return self._refused("auto selection", why)
        if s.board.select:
            return self._refused("auto selection", "already automatic")
        self.session.desk.file("auto selection", protocol.encode_auto_select)

    def _plugins_now(self, s) -> int:
        if self._want_plugins and time.monotonic() - self._want_plugins[0] < 1.0:
            return self._want_plugins[1]
        return s.board.plugins

    def action_toggle_plugin(self, which: str) -> None:
        s = self._snap()
        name = {"RC": "repetitive", "FF": "feedforward"}[which]
        flags = self._plugins_now(s) ^ protocol.PLUGIN_BITS[which]
        on = bool(flags & protocol.PLUGIN_BITS[which])
        label = f"{name} {'on' if on else 'off'}"
        why = safety.link_refusal(s.link)
        if why:
            return self._refused(label, why)
        self._want_plugins = (time.monotonic(), flags)
        self.session.desk.file(label, protocol.encode_set_plugins, bool(flags & 1), bool(flags & 2))

    def set_scale(self, scale) -> None:
        """A cam scale ('0.8'), or a ramp to it made by the board ('0.8 at 0.03': set_scale_rate
        then set_cam_scale, so that the feedforward's preview knows the ramp)."""
        s = self._snap()
        try:
            value, rate = safety.parse_scale_request(scale)
        except ValueError as exc:
            return self._refused(f"cam scale {scale!r}", str(exc))
        label = f"cam scale {value:g}" + ("" if rate is None else f" at {rate:g}/s")
        why = safety.check_scale(value, s.link) or (None if rate is None else safety.check_scale_rate(rate, s.link))
        if why:
            return self._refused(label, why)
        self._want_scale = (time.monotonic(), value)
        if rate is not None:
            self.session.desk.file(f"scale rate {rate:g}/s", protocol.encode_set_scale_rate, rate)
        self.session.desk.file(label, protocol.encode_set_cam_scale, value)

    def action_scale_step(self, step: float) -> None:
        s = self._snap()
        base = self._want_scale[1] if self._want_scale else (s.board.cam_scale or 0.0)
        self.set_scale(round(base + step, 3))

    def action_ask_scale(self) -> None:
        self.push_screen(ScaleScreen(), lambda v: None if v is None else self.set_scale(v))

    def action_stop(self) -> None:
        why = safety.link_refusal(self._snap().link)
        if why:
            return self._refused("stop", why)
        self.session.desk.file("stop (ramp to hold)", protocol.encode_stop)

    def action_resume(self) -> None:
        s = self._snap()
        why = safety.check_resume(s.board, s.link)
        if why:
            return self._refused("resume", why)
        self.session.desk.file("resume", protocol.encode_resume)

    def action_clear_fault(self) -> None:
        why = safety.link_refusal(self._snap().link)
        if why:
            return self._refused("clear fault", why)
        self.session.desk.file("clear fault", protocol.encode_clear_fault, 0xFF)

    def action_pause(self) -> None:
        self.paused = not self.paused
        for k in ("track", "error", "cycle"):
            self._w[k].message = "PAUSED (data and recording continue)" if self.paused else ""
            self._w[k].refresh()
        self.notify("view paused (data and recording continue)" if self.paused else "view live", timeout=2)

    # --- replay transport (a recording only) -------------------------------------------------
    def _replay(self, what: str):
        if not self.link.read_only:
            self._refused(what, "only in a replay (hydracam replay FILE)")
            return None
        return self.link

    def action_replay_pause(self) -> None:
        link = self._replay("play/pause")
        if link is not None:
            link.set_paused(not link.paused)

    def action_replay_seek(self, step_s: float) -> None:
        link = self._replay("seek")
        if link is not None:
            link.seek(link.position_s() + step_s)

    def action_replay_speed(self, factor: float) -> None:
        link = self._replay("speed")
        if link is not None:
            link.set_speed(min(64.0, max(1 / 16, link.speed * factor)))

    def action_record(self) -> None:
        sess = self.session
        if sess.recorder is not None:
            rec = sess.recorder
            sess.set_recorder(None)
            self.notify(f"recording stopped: {rec.path} ({rec.bytes} bytes)", timeout=5)
            return
        if self.link.read_only:
            return self._refused("record", "this is a replay: the recording already exists")
        s = self._snap()
        path = self.record_dir / datetime.now().strftime("hydracam-%Y%m%d-%H%M%S.hcrec")
        names = safety.controller_names(s.board)
        header = {"suite_hash": self.suite_hash, "controllers": names, "source": self.link.name,
                  "board_suite_hash32": s.board.suite_hash32, "dt_s": DT_S,
                  "decimation": s.board.decimation, "cam_scale": s.board.cam_scale,
                  "master_speed_rps": s.board.master_speed_rps, "settings": self.settings}
        try:
            rec = Recorder(path, header)
        except OSError as exc:
            return self._refused("record", f"cannot write {path}: {exc.strerror or exc}")
        sess.set_recorder(rec)
        self.notify(f"recording to {path}", timeout=4)

    # --- command palette -----------------------------------------------------------------
    def get_system_commands(self, screen):
        yield from super().get_system_commands(screen)
        names = safety.controller_names(self._snap().board) or list(safety.CONTROLLER_LETTERS)
        for n in dict.fromkeys([*names, *safety.CONTROLLER_LETTERS]):     # the board's, then a-f
            note = "" if n in names else " (not generated: will be refused)"
            yield SystemCommand(f"Switch to controller {n}", f"bumpless switch to feedback controller {n}{note}",
                                lambda n=n: self.action_controller(n))
        yield SystemCommand("Toggle repetitive plug-in", "fade the repetitive controller in or out",
                            lambda: self.action_toggle_plugin("RC"))
        yield SystemCommand("Toggle feedforward plug-in", "fade the ZPETC feedforward in or out",
                            lambda: self.action_toggle_plugin("FF"))
        for v in (0.25, 0.5, 0.75, 1.0):
            yield SystemCommand(f"Cam scale {v:g}", "rate-limited change of the cam scale",
                                lambda v=v: self.set_scale(v))
        yield SystemCommand("Cam scale…", "type a cam scale in (0, 1], or a ramp: 0.8 at 0.03 (per second)",
                            self.action_ask_scale)
        yield SystemCommand("Stop (ramp to hold)", "ramp to the safe hold and stay there", self.action_stop)
        yield SystemCommand("Clear fault", "clear latched faults (does not resume)", self.action_clear_fault)
        yield SystemCommand("Resume tracking", "from the hold: the cam ramps up from scale 0", self.action_resume)
        yield SystemCommand("Start/stop recording", "raw telemetry to recordings/", self.action_record)
        yield SystemCommand("Pause/resume view", "freeze the plots; data and recording continue", self.action_pause)

"""Text of the side panels (status, cycle figures, commands), from one Snapshot.

Why apart from the app: formatting is pure (snapshot in, Rich Text out), so tests and the replay
check it without a terminal, and the app module keeps only layout and key handling.
"""
from __future__ import annotations

from rich.text import Text

from generator.core import wire as protocol

from . import health
from .safety import controller_names
from .state import select_text

STALE_AGE_S = 1.0                   # values older than this are greyed (link lost or late data)


def _bits(value: int, table: dict) -> list[str]:
    return [name for name, bit in table.items() if value & bit]


def is_stale(s) -> bool:
    """The values on screen are not the board's present: link down or data late (late on the
    board's own clock: a board at a sixth of real time is 1 s of this host's time behind while
    only 0.17 s of its own, and is not stale; health.warnings)."""
    L = s.link
    if L.read_only:
        return False
    rate = L.board_time_rate if L.board_time_rate > 0 else 1.0
    return not L.connected or (L.data_age_s is not None and L.data_age_s * rate > STALE_AGE_S)


def link_text(s, now: float, paused: bool = False) -> Text:
    L = s.link
    t = Text()
    warn = health.warnings(L, s.board, now)
    if L.read_only:
        t.append("REPLAY FINISHED" if L.finished else "REPLAY", style="bold black on cyan")
        if L.replay_len_s is not None:
            t.append(f" {L.replay_pos_s or 0:.1f} / {L.replay_len_s:.1f} s  x{L.replay_speed:g}"
                     + ("  PAUSED" if L.replay_paused else ""), style="bold cyan")
    elif L.connected and warn:
        t.append(" LINK DEGRADED ", style="bold black on yellow")
    elif L.connected:
        t.append(" LINK OK ", style="bold black on green")
    else:
        t.append(" LINK LOST " if L.ever_connected else " NO LINK ", style="bold white on red")
    if paused:
        t.append(" PAUSED ", style="bold black on white")
    t.append(f" {L.source}\n", style="dim")
    if warn:
        t.append("; ".join(warn) + "\n", style="bold yellow")
    if not L.connected and not L.read_only:
        t.append(f"{L.message}  (reconnecting)\n", style="red")
    st = L.stats
    stale = is_stale(s)
    if not L.read_only:
        board = (health.board_rate_hz(s.board.decimation, time_rate=L.board_time_rate)
                 if s.board.sample_index is not None else None)
        age = "-" if L.data_age_s is None else (f"{L.data_age_s * 1e3:.0f} ms" if L.data_age_s < 10
                                                 else f"{L.data_age_s:.0f} s")
        if stale:
            # the source stopped: no rate is being measured, and the last one is not shown as if it were
            quiet = "" if L.last_rx is None else f"; no data for {now - L.last_rx:.1f} s"
            t.append(f"data age {age:>7}   received - of {'-' if board is None else f'{board:.0f}'} "
                     f"samples/s (STALE{quiet})\n", style="bold grey50")
        else:
            t.append(f"data age {age:>7}   received {L.samples_per_s:5.0f} of "
                     f"{'-' if board is None else f'{board:.0f}'} samples/s\n",
                     style="bold yellow" if warn else "")
    if stale:
        t.append("frames/s       -   samples/s       -   (STALE)\n", style="grey50")
    else:
        t.append(f"frames/s {L.frames_per_s:7.1f}   samples/s {L.samples_per_s:7.0f}\n")
    if not L.read_only and L.board_time_rate < 1.0 and not stale:
        # an emulated board running at the rate its host sustains: slow, not failing
        t.append(f"board clock {L.board_time_rate:.2f}x real time "
                 f"({L.board_time_rate / health.DT_S:.0f} ticks/s): ages and rates judged on it\n", style="bold cyan")
    t.append(f"CRC errors {st.crc_errors}  seq gaps {st.seq_gaps}  samples lost {L.samples_lost}\n",
             style="yellow" if (st.crc_errors or st.seq_gaps or L.samples_lost) else "")
    t.append(f"truncated {st.truncated}  dup {st.duplicates}  garbage {st.garbage_bytes} B\n", style="dim")
    if L.samples_before_connect or L.joined_mid_frame_bytes:
        t.append(f"at connect: {L.samples_before_connect} samples of the board's backlog skipped, "
                 f"{L.joined_mid_frame_bytes} B of a frame before the first delimiter (not losses)\n", style="dim")
    lat = "-" if L.last_ack_latency_s is None else f"{L.last_ack_latency_s * 1e3:.1f} ms"
    t.append(f"last ACK latency {lat}   losses {L.lost_count}  reconnects {L.reconnects}"
             + (f"  board restarts {L.board_restarts}" if L.board_restarts else "") + "\n")
    if L.last_rx is not None and L.connected and not L.read_only and now - L.last_rx > 0.3:
        t.append(f"silent for {now - L.last_rx:.1f} s\n", style="bold red")
    if L.recording:
        t.append(f"● REC {L.recording}\n", style="bold red")
    return t


def stale_note(s, now: float) -> Text | None:
    """The line that says the values below are old (and how old)."""
    if not is_stale(s):
        return None
    age = s.link.data_age_s
    if age is None and s.link.last_rx is not None:
        age = now - s.link.last_rx
    return Text(f"STALE: last data {'?' if age is None else f'{age:.1f} s'} old\n", style="bold grey50")


def _grey(t: Text, s, now: float) -> Text:
    note = stale_note(s, now)
    if note is None:
        return t
    t.stylize("grey50")
    return note + t


def board_text(s, suite_hash: str | None, now: float | None = None) -> Text:
    t = _board_text(s, suite_hash)
    return t if now is None else _grey(t, s, now)


def _board_text(s, suite_hash: str | None) -> Text:
    b = s.board
    t = Text()
    names = controller_names(b)
    if b.controller is None:
        t.append("controller  ?\n")
    else:
        name = names[b.controller] if names and b.controller < len(names) else f"#{b.controller}"
        t.append("controller  ")
        t.append(f"{name}", style="bold cyan")
        t.append(f"  (index {b.controller} of {b.n_controllers if b.n_controllers is not None else '?'}"
                 f": {', '.join(names) if names else '?'})\n")
    t.append("selection   ")
    t.append("AUTO" if b.select else "manual", style="bold green" if b.select else "")
    t.append(f"  {select_text(b.select)}\n" if b.select else "  (u: automatic)\n")
    if names and b.band is not None and any(n[-1:].isdigit() for n in names):
        # a banded board (names "F0", "A1": range and band): the band set_condition put in force
        t.append(f"band        {b.band} (its controllers: "
                 f"{', '.join(n for n in names if n[1:] == str(b.band)) or '?'})\n", style="bold")
    rc = "ON" if b.plugins & protocol.PLUGIN_BITS["RC"] else "off"
    ff = "ON" if b.plugins & protocol.PLUGIN_BITS["FF"] else "off"
    t.append(f"repetitive  {rc:3}   feedforward {ff}\n")
    scale = "-" if b.cam_scale is None else f"{b.cam_scale:.3f}"
    rpm = "-" if b.master_speed_rps is None else f"{b.master_speed_rps * 60:.1f} r/min"
    t.append(f"cam scale   {scale}   master {rpm}   decim {b.decimation}\n")
    if b.scale_target is not None and b.cam_scale is not None and abs(b.scale_target - b.cam_scale) > 5e-4:
        if b.state == protocol.STATE["TRACKING"]:
            t.append(f"            ramping to {b.scale_target:.3f} at {b.scale_rate:g}/s\n", style="bold")
        else:
            t.append(f"            target {b.scale_target:.3f} at {b.scale_rate:g}/s: the resume ramp goes there\n")
    state = {v: k for k, v in protocol.STATE.items()}.get(b.state, "?") if b.state is not None else "?"
    t.append(f"state       {state}\n")
    flags = _bits(b.status, protocol.STATUS_BITS)
    t.append("status      ")
    t.append(" ".join(flags) if flags else "-", style="bold yellow" if "SATURATED" in flags or
             "LINK_LOST" in flags else "")
    t.append("\nfaults      ")
    faults = _bits(b.faults, protocol.FAULT_BITS)
    if faults:
        first = _bits(b.first_fault, protocol.FAULT_BITS)
        t.append(" ".join(faults) + (f" (first {first[0]})" if first else ""), style="bold white on red")
    else:
        t.append("none", style="green")
    t.append("\n")
    if s.fault and b.faults:
        t.append_text(fault_text(s.fault))
    if b.state == protocol.STATE["HOLDING"] and not b.faults:
        t.append("holding: g resumes tracking (the cam ramps up from scale 0)\n", style="yellow")
    if b.suite_hash32 is not None:
        if suite_hash:
            ok = int(suite_hash[:8], 16) == b.suite_hash32
            t.append(f"suite       {b.suite_hash32:08x} ", style="" if ok else "bold red")
            t.append("matches --suite\n" if ok else f"≠ --suite {suite_hash[:8]}\n", style="green" if ok else "bold red")
        else:
            t.append(f"suite       {b.suite_hash32:08x}\n")
    return t


CLEAR_HINT = {
    "TRACKING": "the error exceeded the limit: check the cam scale and controller, then x, then g",
    "SOFT_LIMIT": "position or reference beyond the soft stroke limit: lower the cam scale, x, then g",
    "SATURATION": "the command saturated too long: lower the cam scale or pick a larger-range controller, x, g",
    "ENCODER_JUMP": "the encoder reading jumped: check the laser encoder, x (closes the loop again), then g",
    "ENCODER_STUCK": "the encoder reading froze: check the laser encoder, x, then g",
    "NONFINITE": "a number in the loop was not finite: x clears and closes the loop, then g",
    "OVERRUN": "a tick overran its 0.5 ms: x, then g; report it if it repeats",
}


def fault_text(f: dict) -> Text:
    """The latched fault: its name, when, the value that tripped it and how to clear it."""
    import time as _time
    name = f["name"]
    lt = _time.localtime(f["t"])
    when = _time.strftime("%H:%M:%S", lt)
    y = f["ref_m"] - f["err_m"]
    value = {"TRACKING": f"|e| = {abs(f['err_m']) * 1e3:.3f} mm",
             "SOFT_LIMIT": f"y = {y * 1e3:.3f} mm, r = {f['ref_m'] * 1e3:.3f} mm",
             "SATURATION": f"v_3m = {f['v3m_m'] * 1e3:.3f} mm",
             "ENCODER_JUMP": f"encoder {f['pos_counts']} counts",
             "ENCODER_STUCK": f"encoder {f['pos_counts']} counts",
             "NONFINITE": f"e = {f['err_m']:.3g} m, v_3m = {f['v3m_m']:.3g} m"}.get(name, "")
    t = Text()
    t.append(f"FAULT {name}", style="bold white on red")
    t.append(f" at {when} (sample {f['index']})" + (f": {value}" if value else "") + "\n", style="bold red")
    t.append("to clear: " + CLEAR_HINT.get(name, "x clears it, then g resumes") + "\n", style="red")
    return t


def metrics_text(s, now: float | None = None) -> Text:
    t = _metrics_text(s)
    return t if now is None else _grey(t, s, now)


def _metrics_text(s) -> Text:
    f = s.figures
    t = Text()
    t.append("cycle figures [um]   last   mean (std)\n", style="bold")
    if not f:
        t.append(f"waiting for a whole cycle ({s.cycle_n or '?'} samples)\n", style="dim")
        return t
    for key, label in (("max", "max |e|"), ("rms", "RMS e"), ("c2c", "cycle-to-cycle")):
        t.append(f"{label:<18}{f[f'last_{key}_um']:7.2f} {f[f'{key}_um']:7.2f} ({f[f'{key}_std_um']:.2f})\n")
    t.append(f"over {f['cycles']} cycles of {s.cycle_n}; completed {s.completed_cycles}, "
             f"partial {s.partial_cycles}\n", style="dim")
    return t


def commands_text(lines: list[str]) -> Text:
    t = Text()
    t.append("commands\n", style="bold")
    for ln in lines[-8:]:
        style = ("yellow" if ("pending" in ln or "DEFERRED" in ln or "late ACK" in ln
                               or "no acknowledgement" in ln)
                 else "bold red" if "REJECTED" in ln else "red" if "refused" in ln else "green")
        t.append(ln + "\n", style=style)
    return t


def _speeds(row: dict) -> str:
    """A segment's master speeds: '600' at one speed, '588-612' where it moved (r/min), 'stopped'."""
    lo, hi = row.get("rpm_lo"), row.get("rpm_hi")
    if lo is None or hi is None:
        return "stopped" if "band_rpm" in row else "-"
    return f"{lo:.0f}" if round(hi) == round(lo) else f"{lo:.0f}-{hi:.0f}"


def segments_text(rows: list, names, limit: int = 6, stale: Text | None = None) -> Text:
    """The segment table: per segment (one controller, the master in one speed band:
    supervisor.segments), start, duration, the master's speeds, revolutions, Table III figures;
    `stale` (stale_note): the source stopped, the table is greyed under that note."""
    import time as _time
    t = Text()
    if stale is not None:
        t.append_text(stale)
    t.append("segments   start     duration  master r/min  revs   max |e|   RMS e  cyc-cyc [um]\n", style="bold")
    if not rows:
        t.append("(none yet)\n", style="dim")
        return t
    for r in rows[-limit:]:
        c = r["controller"]
        name = names[c] if names and 0 <= c < len(names) else f"#{c}"
        fig = ("{:9.2f} {:7.2f} {:7.2f}".format(r["max_um"], r["rms_um"], r["c2c_um"])
               if r["max_um"] is not None else "   (no whole cycle yet)")
        start = _time.strftime("%H:%M:%S", _time.localtime(r["start_t"]))
        t.append(f"{name:<10} {start}  {r['duration_s']:7.1f} s {_speeds(r):>12} {r['revolutions']:5d} {fig}\n",
                 style="grey50" if stale is not None else "bold" if r is rows[-1] else "")
    return t


def marker_list(s, events, names, x_of) -> list:
    """Plot markers: controller switches (the incoming letter), and from the event log the
    faults (!), commands the board applied (c) and link losses (L); x_of(index) -> plot x."""
    out = []
    for idx, c in s.switches:
        letter = names[c][:1] if names and 0 <= c < len(names) else "?"
        out.append((x_of(idx), letter, "bold green"))
    for ev in events:
        if ev.index is None:
            continue
        if ev.kind == "fault" and ev.level == "error":
            out.append((x_of(ev.index), "!", "bold red"))
        elif ev.kind == "command" and ev.data.get("status") in ("accepted", "deferred"):
            out.append((x_of(ev.index), "c", "bold white"))
        elif ev.kind == "link" and ev.level == "error":
            out.append((x_of(ev.index), "L", "bold red"))
    return out

"""Real-time host emulator: the generated firmware and the rig, paced to the wall clock at 2 kHz,
behind a pseudo-terminal or a loopback TCP socket that carries exactly the board's UART bytes.

Programmatic use (tests, the supervisor)::

    from generator.core.suitefile import load_suite
    from sim.boards.realtime import RealtimeEmulator

    emu = RealtimeEmulator(load_suite("build/suite.json"))          # port="pty" (default)
    emu.start()                       # builds (cached), starts the tick thread; returns at once
    print(emu.port_path)              # e.g. /dev/pts/7  -> serial.Serial(emu.port_path, 921600)
    ...                               # talk to it with pyserial + generator.core.wire.FrameDecoder
    print(emu.stats())                # ticks, late_ticks, worst_lag_s, bytes out/in/dropped, ...
    emu.stop()                        # or: with RealtimeEmulator(...) as emu: ...

    RealtimeEmulator(suite, port="socket://127.0.0.1:0")   # TCP; port_path says the port chosen;
                                       # open it with serial.serial_for_url(emu.port_path)
    RealtimeEmulator(suite, master=parse_master("step:500:600:5"))  # any master motion

Master: a constant rpm whose revolution is a whole number of ticks runs the per-speed table with
the emulator's constant master step, as the paper's runs; any other motion
(generator.core.master.MasterProfile: a speed of no whole number of ticks, a ramp, step, ripple
or CSV) runs the dense table (sim.boards.emulator.master_model) and hands the firmware the
master encoder's reading tick by tick (MasterProfile.counts), as sim.boards.emulator.MasterRun does.

What the client sees is the board: telemetry, ACK and PONG frames from hc_tx_pop(), and every
byte it writes goes to hc_rx_bytes() (commands are applied at the next tick).  Controllers are
in the order of generator.codegen.fwmodel.controller_order (the suite's sorted by name, or as
given); `emu.controllers` is the built board's own list (set_controller index = position).

Pacing: a thread runs the ticks that are due (in C, one call a chunk of about chunk_s), then
sleeps until the next chunk.  A tick is *late* when it runs more than late_tolerance_s after its
due time; stats() reports the count and the worst lag.  Telemetry is decimated to fit the baud
rate (the firmware's own decimation, so every telemetry frame carries it in its `decimation`
field) and the output is paced to baud/10 bytes a second; what a client does not read in time
is dropped, as a UART with nobody listening would (counted in bytes_dropped, and the telemetry
records in it in samples_dropped).  Drops are whole frames, so a client sees a clean gap in the
sample index, never a torn frame.  Clients may come and go: the rig and firmware keep running; a
new TCP connection replaces the old one.

Bounded queues: a UART never holds more than its FIFO.  A TCP socket would: the kernel grows its
send buffer to megabytes for a client that reads slowly, and the client then falls a minute
behind the board while every byte still "arrives".  So the socket's send buffer is set small and
bytes are handed to the kernel only while its unsent queue (SIOCOUTQ) is below MAX_QUEUE_S of link
time; the rest is dropped and counted.  A client that keeps up never sees a drop; one that falls
behind sees fresh data with a gap, and knows it (the sample index jumps).

Why one module of more than 400 lines: the pacing loop, its two ports (pty, loopback TCP with
the bounded queue above), the baud-derived decimation and the stats are one board; the ports
share the loop's read/write/queued contract, and the pty's symlink handling is sim/boards/ptylink.py.
"""
from __future__ import annotations

import errno
import fcntl
import math
import os
import socket
import struct
import termios
import threading
import time
import tty
from dataclasses import dataclass, field

from generator.core.errors import InputError
from generator.core.timebase import SAMPLE_RATE_HZ, TICK_S

from sim.boards.ptylink import place_symlink, remove_symlink

DEFAULT_BAUD = 921_600
LINK_LOAD = 0.8                     # fraction of the link that telemetry may use
MAX_QUEUE_S = 0.1                   # link time of bytes that may wait in a socket's send queue


def telemetry_bytes_per_sample() -> float:
    """Wire bytes of one telemetry record in full batches (header, CRC, COBS, delimiters)."""
    from generator.core import wire as pr
    msg = pr.BY_NAME["telemetry"]
    body = pr.HEADER_LEN + msg.fixed_len + msg.max_records * msg.record_len + pr.CRC_LEN
    wire = body + body // 254 + 1 + 2
    return wire / msg.max_records


def decimation_for_baud(baud: float, fs_hz: float = SAMPLE_RATE_HZ) -> int:
    """Smallest decimation whose telemetry fits LINK_LOAD of the link (10 bits a byte)."""
    if not (isinstance(baud, (int, float)) and math.isfinite(baud) and baud > 0):
        raise InputError(f"--baud must be a positive number, got {baud!r}")
    need = fs_hz * telemetry_bytes_per_sample() / (LINK_LOAD * baud / 10.0)
    dec = max(1, math.ceil(need - 1e-9))
    if dec > 200:
        raise InputError(f"baud {baud:g} is too slow for telemetry even at decimation 200")
    return dec


def parse_port(port: str | None) -> tuple[str, object]:
    """("pty", None) | ("pty", symlink path) | ("tcp", (host, port)); only loopback TCP."""
    if port is None or port == "pty":
        return "pty", None
    if port.startswith("socket://"):
        rest = port[len("socket://"):]
        host, sep, num = rest.rpartition(":")
        if not sep or not num.isdigit():
            raise InputError(f"--port {port!r}: expected socket://HOST:PORT")
        host = host.strip("[]") or "127.0.0.1"
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise InputError(f"--port {port!r}: the emulator listens on loopback only (127.0.0.1)")
        return "tcp", (host, int(num))
    if "://" in port:
        raise InputError(f"--port {port!r}: give a path for a pty link, or socket://127.0.0.1:PORT")
    parent = os.path.dirname(os.path.abspath(port))
    if not os.path.isdir(parent):
        raise InputError(f"--port {port}: directory {parent} does not exist (the pty link is made there)")
    return "pty", port


def complete_frames(buf) -> int:
    """Length of the leading part of `buf` that ends on a frame boundary (after a closing 0x00).

    Board frames are 0x00 | COBS (no zero byte) | 0x00, so a boundary is a 0x00 that follows a
    non-zero byte; 0 if no frame is complete yet."""
    i = buf.rfind(b"\x00")
    while i > 0 and buf[i - 1] == 0:
        i -= 1
    return i + 1 if i > 0 else 0


def count_samples(data) -> tuple[int, int]:
    """(frames, telemetry records) in whole frames of board bytes (what a drop loses)."""
    from generator.core import wire as pr
    tlm = pr.BY_NAME["telemetry"].id
    count_at = pr.HEADER_LEN + 4                    # first_index u32, then count u8
    frames = samples = 0
    for raw in bytes(data).split(b"\x00"):
        if not raw:
            continue
        body = pr.cobs_decode(raw)
        if body is None or len(body) <= count_at:
            continue
        frames += 1
        if body[1] == tlm:
            samples += body[count_at]
    return frames, samples


class _PtyPort:
    """Master side of a pty; the slave (what clients open) stays open here so that a client
    closing it does not end the link.  Raw mode: no echo, no newline translation."""

    def __init__(self, link: str | None):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.link = place_symlink(self.path, link)

    @property
    def name(self) -> str:
        return self.link or self.path

    def poll(self) -> None:
        pass

    def read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:              # EIO: no slave open (cannot happen while we hold it)
            if exc.errno == errno.EIO:
                return b""
            raise

    def write(self, data: bytes) -> int | None:
        """Bytes accepted, or None when the client is not reading (buffer full)."""
        try:
            return os.write(self.master, data)
        except (BlockingIOError, InterruptedError):
            return None

    def queued(self) -> int:
        return 0                # the pty's own buffer is a few kB: a full one refuses the write

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        remove_symlink(self.link)


class _TcpPort:
    """A loopback listening socket; one client at a time (a new one replaces the old)."""

    def __init__(self, host: str, port: int, max_queue: int = 1 << 16):
        self.max_queue = int(max_queue)
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.srv = socket.socket(fam, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.srv.bind((host, port))
        except OSError as exc:
            self.srv.close()
            raise InputError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
        self.srv.listen(1)
        self.srv.setblocking(False)
        self.host, self.port = host, self.srv.getsockname()[1]
        self.client: socket.socket | None = None
        self.connections = 0

    @property
    def name(self) -> str:
        return f"socket://{self.host}:{self.port}"

    def poll(self) -> None:
        try:
            conn, _ = self.srv.accept()
        except (BlockingIOError, InterruptedError):
            return
        if self.client is not None:
            self.client.close()
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # small, fixed send buffer (Linux doubles the value; it no longer auto-tunes once set)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, max(4096, self.max_queue))
        self.client = conn
        self.connections += 1

    def _drop_client(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None

    def read(self) -> bytes:
        if self.client is None:
            return b""
        try:
            data = self.client.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._drop_client()
            return b""
        if not data:
            self._drop_client()
        return data

    def queued(self) -> int:
        """Bytes handed to the kernel and not yet sent to (acknowledged by) the client."""
        if self.client is None:
            return 0
        try:
            return struct.unpack("i", fcntl.ioctl(self.client.fileno(), termios.TIOCOUTQ, b"\0" * 4))[0]
        except OSError:
            return 0

    def write(self, data: bytes) -> int | None:
        if self.client is None:
            return None
        if self.queued() + len(data) > self.max_queue:
            return None                              # the client is not keeping up
        try:
            return self.client.send(data)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            self._drop_client()
            return None

    def close(self) -> None:
        self._drop_client()
        self.srv.close()


@dataclass
class RealtimeStats:
    ticks: int = 0
    late_ticks: int = 0
    worst_lag_s: float = 0.0
    chunks: int = 0
    bytes_out: int = 0
    bytes_in: int = 0
    bytes_dropped: int = 0
    frames_dropped: int = 0
    samples_dropped: int = 0        # telemetry records in the dropped frames
    queue_peak: int = 0             # largest unsent socket queue seen (bytes)
    running_s: float = 0.0
    extra: dict = field(default_factory=dict)


class RealtimeEmulator:
    """The emulated board + rig in real time.  Thread-safe start()/stop(); see the module doc."""

    def __init__(self, suite: dict, controllers=None, rig_params=None, cam_profile_m=None,
                 rpm: float = 600.0, scale: float = 1.0, port: str | None = "pty",
                 baud: float = DEFAULT_BAUD, seed: int = 0, controller: str | None = None,
                 chunk_s: float = 0.005, late_tolerance_s: float = 0.010, master=None):
        from generator.core.master import constant, ticks_per_rev
        from sim.rigparams import load_rig
        self.suite = suite
        self.rig_params = rig_params or load_rig()
        self.cam_profile_m, self.rpm, self.scale = cam_profile_m, float(rpm), float(scale)
        self.master = master if master is not None else constant(self.rpm)
        self.rpm = float(self.master.rpm0)
        n = ticks_per_rev(self.rpm)
        # None: the constant master step of the emulator; else the profile, fed tick by tick
        self._profile = None if self.master.is_constant and abs(n - round(n)) < 1e-9 else self.master
        self._cpr = 0
        from sim.boards.emulator import controller_names
        self.controllers = controller_names(suite, controllers)     # the order generate uses
        if controller is not None and controller not in self.controllers:
            raise InputError(f"initial controller {controller!r} is not among {', '.join(self.controllers)}")
        self.initial_controller = controller
        self.port_spec = parse_port(port)
        self.baud = float(baud)
        self.decimation = decimation_for_baud(self.baud)
        self.seed = int(seed)
        if not TICK_S <= chunk_s <= 0.1:
            raise InputError(f"chunk_s must be within 0.5 ms .. 100 ms, got {chunk_s}")
        self.chunk_s, self.late_tolerance_s = float(chunk_s), float(late_tolerance_s)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._stats = RealtimeStats()
        self._port = None
        self._emu = None
        self.error: BaseException | None = None

    # --- lifecycle ------------------------------------------------------------------------------
    def _build(self):
        from sim.boards import emulator as em
        from generator.codegen.render import DEFAULT_CONFIG
        if self._profile is None:
            table = em._cam_table(self.cam_profile_m, self.rpm)
            model = em.firmware_model(self.suite, table, self.controllers)
        else:
            model, _, table = em.master_model(self.suite, self.cam_profile_m, self._profile, self.rig_params,
                                              self.scale, self.controllers)
        self._cpr = em.MASTER_COUNTS_PER_TICK * table.size
        cfg = em.realtime_config(self.rig_params.values["encoder_resolution"], table.size, self.scale)
        if "init_decimation" in DEFAULT_CONFIG:
            cfg["init_decimation"] = self.decimation
        lib = em.build_library(model, cfg)
        emu = em.Emulator(lib, self.rig_params, seed=self.seed, n_per_rev=table.size)
        self.controllers = emu.controller_names()                    # the board's own names
        if self.initial_controller is not None:
            from generator.core import wire as pr
            # before the first tick: a plain select.  seq 0xFF, so that a client's first command
            # (which the board would de-duplicate against the last one) is unlikely to collide
            emu.command(pr.encode_set_controller(0xFF, self.controllers.index(self.initial_controller)))
            self._advance(emu, 1)                            # applied (and ACKed) by the first tick
            emu.read_tx(flush=True)                          # its ACK is not the client's
        return emu

    def start(self) -> "RealtimeEmulator":
        if self._thread is not None:
            raise RuntimeError("already started")
        self._emu = self._build()
        kind, arg = self.port_spec
        self._port = (_PtyPort(arg) if kind == "pty" else
                      _TcpPort(*arg, max_queue=max(2048, int(MAX_QUEUE_S * self.baud / 10.0))))
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="hydracam-realtime", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        if self._port is not None:
            self._port.close()
            self._port = None

    def __enter__(self) -> "RealtimeEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def port_path(self) -> str:
        """What a client opens: a /dev/pts path (or the symlink asked for) or socket://HOST:PORT."""
        if self._port is None:
            raise RuntimeError("not started")
        return self._port.name

    def stats(self) -> dict:
        with self._lock:
            s = self._stats
            out = {"ticks": s.ticks, "sim_s": s.ticks * self.rig_params.dt, "late_ticks": s.late_ticks,
                   "worst_lag_s": s.worst_lag_s, "chunks": s.chunks, "bytes_out": s.bytes_out,
                   "bytes_in": s.bytes_in, "bytes_dropped": s.bytes_dropped, "frames_dropped": s.frames_dropped,
                   "samples_dropped": s.samples_dropped, "queue_peak_bytes": s.queue_peak,
                   "running_s": s.running_s,
                   "decimation": self.decimation, "baud": self.baud, **s.extra}
        return out

    # --- the tick thread ------------------------------------------------------------------------
    def _advance(self, emu, n: int) -> None:
        """n ticks with nothing recorded: the emulator's own constant master step, or the
        profile's master reading tick by tick (hc_emu_track_master, which never stops a real-time
        board for divergence; a tick where the rig hit a stop or went non-finite ends a call
        early, and the next call goes on from there)."""
        if self._profile is None:
            emu.run(n)
            return
        import numpy as np
        k0 = emu.ticks
        counts = np.ascontiguousarray(self._profile.counts(k0, n, self._cpr))
        done = 0
        while done < n:
            rec = emu.track(np.zeros(n - done), divergence_m=math.inf, master=counts[done:])
            done += max(1, rec["ticks"])

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:           # reported by stats()/error; the thread ends
            self.error = exc
            with self._lock:
                self._stats.extra["error"] = f"{type(exc).__name__}: {exc}"

    def _loop(self) -> None:
        emu, port, dt = self._emu, self._port, self.rig_params.dt
        chunk_ticks = max(1, int(round(self.chunk_s / dt)))
        max_catchup = int(round(1.0 / dt))               # never more than 1 s of ticks in one call
        byte_rate = self.baud / 10.0
        pending = bytearray()
        torn = False
        credit = 0.0
        done = 0
        t0 = time.monotonic()
        t_last = t0
        while not self._stop.is_set():
            now = time.monotonic()
            due = int((now - t0) / dt)
            todo = due - done
            if todo > 0:
                lag = now - (t0 + done * dt)             # lateness of the oldest pending tick
                late = min(due, math.ceil((now - t0 - self.late_tolerance_s) / dt)) - done
                port.poll()
                rx = port.read()
                if rx:
                    emu.command(rx)
                n_run = min(todo, max_catchup)
                self._advance(emu, n_run)
                done += n_run
                if n_run < todo:                         # hopelessly behind: skip ahead, say so
                    t0 += (todo - n_run) * dt
                # the link: at most baud/10 bytes a second leave the board
                credit = min(credit + (now - t_last) * byte_rate, 4 * chunk_ticks * dt * byte_rate + 512)
                t_last = now
                room = max(0, int(credit) - len(pending))
                if room:
                    pending += emu.read_tx(max_bytes=room)
                written = dropped = 0
                drop_frames = drop_samples = 0
                if pending:
                    # pending starts on a frame boundary unless a frame is half written (`torn`)
                    n = port.write(bytes(pending))
                    if n is None:
                        # nobody reading (no client, or it is not keeping up): as a UART, the
                        # frames are gone, and so is the board's backlog, so that the client
                        # (or one that comes later) gets fresh frames after a clean index gap;
                        # a half-written frame is finished first, never torn
                        gone = pending + emu.read_tx()
                        keep = 0
                        if torn:
                            z = gone.find(b"\x00")
                            keep = len(gone) if z < 0 else z + 1
                        rest = gone[keep:]
                        cut = complete_frames(rest)
                        drop_frames, drop_samples = count_samples(rest[:cut])
                        dropped = cut
                        pending = bytearray(gone[:keep] + rest[cut:])
                        # (what already sits in the port's buffer stays: flushing it would tear
                        # a frame and lose samples that no count could report)
                    else:
                        written = n
                        credit -= n
                        if n:
                            torn = complete_frames(pending[:n]) != n
                        del pending[:n]
                with self._lock:
                    s = self._stats
                    s.queue_peak = max(s.queue_peak, port.queued())
                    s.frames_dropped += drop_frames
                    s.samples_dropped += drop_samples
                    s.ticks = emu.ticks
                    s.chunks += 1
                    s.worst_lag_s = max(s.worst_lag_s, lag)
                    s.late_ticks += max(0, late)
                    s.bytes_in += len(rx)
                    s.bytes_out += written
                    s.bytes_dropped += dropped
                    s.running_s = now - t0
            next_t = t0 + (done + chunk_ticks) * dt
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)

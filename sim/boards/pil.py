"""Processor-in-the-loop: the generated Cortex-M4F firmware on QEMU's mps2-an386, the rig on the host.

Why: the cortex-m4f build is compiled and sized, but nobody runs it before a board does.  Here the
same control code (the `cortex-m4f-qemu` target: the core files of `cortex-m4f`, a HAL, startup
and linker script for mps2-an386) runs in `qemu-system-arm`, a Cortex-M4 with its FPU, float32.

Two links, as on a bench with a real board:
  * UART1, the plant link: lock-step PIL exchanges one pil_input (encoder and master counts of
    sample k) and one pil_output (the DAC command of sample k) per 0.5 ms sample, in the protocol
    family of generator/core/wire.py (COBS, CRC-16 with CRC_EXTRA; PIL_MESSAGES).  The host runs
    the rig model (sim.rig, the same C model as the emulator) between the two.
  * UART0, the board's own telemetry/command link: commands (set_controller, set_plugins) with
    their ACKs, telemetry as on a board.  In free-running mode it is a pty for `hydracam supervise`.

Lock-step runs are deterministic and independent of the host's speed; free-running runs are paced
by the target's SysTick in QEMU's virtual time (wall clock), the host plant answering each
pil_output within the tick (a late answer leaves the target reading the previous sample, counted).

Execution cost: QEMU runs with `-icount shift=S` (S = ICOUNT_SHIFT): the virtual clock advances
2^S ns per guest instruction, and the target reads SysTick (25 MHz) around each hc_step(), so
step_counts x 40 / 2^S is the number of Thumb-2 instructions that hc_step() (with its callees)
retired.  It is not a cycle count: QEMU does not model the M4's pipeline, wait states or the
FPU's multi-cycle divide and square root.

A dead target (no answer for REPLY_TIMEOUT_S, or QEMU gone) ends the run with PilError; QEMU is
always killed on the way out (and dies with this process: PR_SET_PDEATHSIG).

Why one module of more than 400 lines (about 900): the image build, the QEMU process wrapper, the
lock-step case runner, the free-running board and the instruction bench all drive the one
QemuTarget and the PIL framing; a split into a package (target, lockstep, free, bench) is the
next step and not done (README "Known gaps").
"""
from __future__ import annotations

import ctypes
import math
import os
import select
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from generator.core.errors import InputError, NumericalError

PROJECT = Path(__file__).resolve().parents[2]
TARGET = "cortex-m4f-qemu"
MACHINE = "mps2-an386"
QEMU = "qemu-system-arm"
CROSS_CC = "arm-none-eabi-gcc"
ICOUNT_SHIFT = 6                   # 64 ns a guest instruction; SysTick at 25 MHz: 1.6 counts each
SYSTICK_NS = 40.0                  # 25 MHz SYSCLK of mps2-an386
REPLY_TIMEOUT_S = 0.5              # no pil_output this long: the target is dead (run ends < 1 s)
BOOT_TIMEOUT_S = 10.0
HOLD_SHIFT = 3                     # free hold: 8 ns a guest instruction (a 125 MIPS core)
# Free-running real-time image: board defaults, but the encoder-stuck check allows 20 ms (not
# 2 ms) of a repeated reading.  The emulated sensor link delivers a sample late whenever the host is slow to
# answer (the target then reads the previous sample twice); a board's encoder is never late, so
# this relaxes a check against a fault of the emulation, not of the rig.
FREE_CONFIG = {"stuck_ms": 20.0}


class PilError(NumericalError):
    """The target or its link failed (exit status 1): dead target, corrupted frame, rejection."""


def missing_tools() -> str | None:
    """None if PIL can run here, else what is missing (for skips and error messages)."""
    need = [t for t in (QEMU, CROSS_CC, "make") if shutil.which(t) is None]
    if need:
        return f"{', '.join(need)} not installed (make toolchain)"
    return None


def instructions(step_counts, shift: int = ICOUNT_SHIFT):
    """SysTick counts under -icount shift -> guest instructions."""
    return np.asarray(step_counts, float) * SYSTICK_NS / float(2 ** shift)


# --- the image --------------------------------------------------------------------------------
def build_image(model: dict, config: dict | None = None) -> Path:
    """Render the cortex-m4f-qemu tree and `make hc.elf`: an artefact of the store (kind "pil",
    keyed by model, config and the source digest of the generator and templates)."""
    from generator.codegen import render as firmware, toolchain
    from generator.core import store
    why = missing_tools()
    if why:
        raise NumericalError(f"cannot build the QEMU image: {why}")
    key = store.digest("pil-image", model, config or {}, store.source_digest("generator.codegen.render"))

    def build(tmp: Path) -> None:
        firmware.render(model, TARGET, tmp, config)
        toolchain.make(tmp, ["hc.elf"], what=f"the {TARGET} image")
    return store.make("pil", key, build, {"config": config or {}, "suite_hash": model.get("suite_hash")}).path / "hc.elf"


def _die_with_parent() -> None:                       # runs in the child before exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)    # PR_SET_PDEATHSIG
    except OSError:
        pass


def bench_instructions(model: dict, steps: int = 400, plugins: bool = True,
                       shift: int = ICOUNT_SHIFT) -> float | None:
    """Mean guest instructions of one hc_step() on the emulated M4 (None without the tools).

    The host callgrind driver's sequence (generator.codegen.render.callgrind_instructions): fades of one
    tick, set_plugins(rc, ff) or (none), `steps` ticks at 600 r/min with a dithering encoder."""
    if missing_tools():
        return None
    vals = _semihosted_mode(build_image(model, {"fade_ticks": 1}), f"shift={shift}",
                            ("bench", int(steps), 3 if plugins else 0), "counts")
    per_read = vals["overhead_counts"]
    return float(instructions(vals["counts"] - per_read * vals["steps"], shift)) / vals["steps"]


def overrun_run(model: dict, ticks: int = 20, long_tick: int = 0, shift: int = ICOUNT_SHIFT) -> dict:
    """The image's overrun test mode (main_qemu.c `overrun N B`): `ticks` ticks from the SysTick
    interrupt at 1/dt on synthetic inputs, tick `long_tick` (1-based; 0 none) made longer than a
    period (it busy-waits until SysTick has wrapped once more).  Returns what the target printed:
    ticks, overruns (the handler saw SysTick pending, ICSR.PENDSTSET, as it ended), faults and
    first_fault (hc_signals() at the end).  QEMU runs with -icount sleep=off: while the core waits
    for the next tick (WFI) the virtual clock jumps to it instead of following the host's clock,
    so a loaded host cannot make a tick start late (which the target would rightly count)."""
    why = missing_tools()
    if why:
        raise NumericalError(f"the overrun test needs {why}")
    return _semihosted_mode(build_image(model, {"fade_ticks": 1}), f"shift={shift},sleep=off",
                            ("overrun", int(ticks), int(long_tick)), "overruns")


def _semihosted_mode(elf, icount: str, args: tuple, need: str) -> dict:
    """Run the image's semihosted test mode args[0] (main_qemu.c: `hc MODE ARG ARG`) with no UART and
    -icount ICOUNT; returns the `hc_MODE key value` lines it printed as {key: int}, or raises when
    QEMU failed or `need` is missing."""
    mode = args[0]
    cmd = [QEMU, "-M", MACHINE, "-display", "none", "-monitor", "none", "-serial", "null",
           "-serial", "null", "-kernel", str(elf), "-icount", icount, "-semihosting-config",
           "enable=on,target=native,arg=hc," + ",".join(f"arg={a}" for a in args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, preexec_fn=_die_with_parent)
    vals = {}
    for line in (proc.stdout + proc.stderr).splitlines():     # semihosting writes to stderr
        parts = line.split()
        if len(parts) == 3 and parts[0] == f"hc_{mode}":
            vals[parts[1]] = int(parts[2])
    if proc.returncode != 0 or need not in vals:
        raise NumericalError(f"QEMU {mode} run failed (status {proc.returncode}): {proc.stdout}{proc.stderr}")
    return vals


# --- one QEMU process -------------------------------------------------------------------------
class QemuTarget:
    """qemu-system-arm running the image in `mode` ("pil" or "free").

    UART1 (plant) is a Unix socket to this process; UART0 (link) a Unix socket too ("pil"), or a
    pty QEMU opens ("free"; `link_path` then says where, optionally symlinked at `link`)."""

    def __init__(self, elf, mode: str = "pil", link: str | None = None, shift: int | None = ICOUNT_SHIFT,
                 hold: bool = False):
        if mode not in ("pil", "free"):
            raise ValueError(mode)
        self.elf, self.mode, self.shift, self.hold = Path(elf), mode, shift, hold
        self.link_symlink = link
        self.proc: subprocess.Popen | None = None
        self.plant: socket.socket | None = None
        self.link: socket.socket | None = None
        self.link_path: str | None = None
        self._dir = Path(tempfile.mkdtemp(prefix="hcpil-"))
        self._log: list[str] = []
        self._slave_fd: int | None = None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def start(self) -> "QemuTarget":
        servers = {}
        for name in ("plant", "link") if self.mode == "pil" else ("plant",):
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.bind(str(self._dir / f"{name}.sock"))
            s.listen(1)
            servers[name] = s
        link = (["-chardev", f"socket,id=link,path={self._dir / 'link.sock'}"] if self.mode == "pil"
                else ["-chardev", "pty,id=link"])
        cmd = [QEMU, "-M", MACHINE, "-display", "none", "-monitor", "none", *link, "-serial", "chardev:link",
               "-chardev", f"socket,id=plant,path={self._dir / 'plant.sock'}", "-serial", "chardev:plant",
               "-kernel", str(self.elf),
               "-semihosting-config", f"enable=on,target=native,arg=hc,arg={self.mode}"
               + (",arg=hold" if self.hold else "")]
        if self.shift is not None:
            cmd += ["-icount", f"shift={self.shift}" + (",sleep=off" if self.hold else "")]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, preexec_fn=_die_with_parent)
        threading.Thread(target=self._read_log, daemon=True).start()
        try:
            for name, srv in servers.items():
                srv.settimeout(BOOT_TIMEOUT_S)
                try:
                    conn, _ = srv.accept()
                except socket.timeout:
                    raise PilError(f"QEMU did not connect its {name} UART within {BOOT_TIMEOUT_S:.0f} s: "
                                   f"{self.log()}") from None
                conn.setblocking(False)
                setattr(self, name, conn)
            if self.mode == "free":
                t0 = time.monotonic()
                while self.link_path is None:
                    if time.monotonic() - t0 > BOOT_TIMEOUT_S or self.proc.poll() is not None:
                        raise PilError(f"QEMU opened no pty for UART0: {self.log()}")
                    time.sleep(0.01)
                # hold the slave open (as sim.boards.realtime does): a client closing it then does not
                # disconnect QEMU's pty, and start-up commands can be written here
                from sim.boards.ptylink import hold_slave, place_symlink
                self._slave_fd = hold_slave(self.link_path)
                place_symlink(self.link_path, self.link_symlink)
        except BaseException:
            self.close()
            raise
        finally:
            for srv in servers.values():
                srv.close()
        return self

    def _read_log(self) -> None:
        proc = self.proc
        for line in proc.stdout:
            line = line.rstrip("\n")
            self._log.append(line)
            if "char device redirected to" in line and "(label link)" in line:
                self.link_path = line.split("redirected to", 1)[1].split()[0]

    def log(self) -> str:
        return " | ".join(self._log[-5:]) or "(no output)"

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def close(self) -> None:
        for s in (self.plant, self.link):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self.plant = self.link = None
        fd, self._slave_fd = self._slave_fd, None
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass
        p, self.proc = self.proc, None
        if p is not None:
            if p.poll() is None:
                p.kill()                               # SIGKILL: also ends a stopped (SIGSTOP) QEMU
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                pass
            if p.stdout is not None:
                p.stdout.close()
        from sim.boards.ptylink import remove_symlink
        remove_symlink(self.link_symlink)
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> "QemuTarget":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


_BAD = ("crc_errors", "truncated", "length_errors", "version_errors", "unknown_id", "oversize")


# --- lock-step PIL ----------------------------------------------------------------------------
class PilTarget:
    """Lock-step PIL on one QEMU target: command() over UART0, step() over UART1.

    Every reply is checked: a frame that fails its CRC or is truncated, a pil_reject from the
    target, a reply for the wrong sample, or silence for REPLY_TIMEOUT_S raise PilError naming the
    sample index.  `tamper(k, frame) -> bytes` (tests) may alter the pil_input frame of sample k."""

    def __init__(self, elf, shift: int | None = ICOUNT_SHIFT, timeout_s: float = REPLY_TIMEOUT_S):
        from generator.core import wire as pr
        self.pr = pr
        self.qemu = QemuTarget(elf, "pil", shift=shift)
        self.timeout_s = float(timeout_s)
        self.k = 0
        self._seq = 0
        self._cmd_seq = 0
        self._plant_dec = pr.FrameDecoder("board", pr.PIL_MESSAGES)
        self._link_dec = pr.FrameDecoder("board")
        self._pending: list = []
        self._acks: list = []
        self._awaiting: list = []                    # (cmd_seq, cmd_id, name, first tick's time)
        self._token = 0
        self._rx = bytearray()
        self.telemetry_samples = 0
        self.tamper = None
        self.reply_tamper = None
        self.on_step = None

    def start(self) -> "PilTarget":
        self.qemu.start()
        self.qemu.plant.sendall(b"\x00")              # start of the stream: a clean delimiter
        return self

    def close(self) -> None:
        self.qemu.close()

    def __enter__(self) -> "PilTarget":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def _dead(self, what: str) -> PilError:
        alive = self.qemu.alive()
        log = self.qemu.log()
        pid = self.qemu.pid
        self.close()
        state = "stopped answering" if alive else "exited"
        return PilError(f"sample {self.k}: the target {state} ({what}; QEMU pid {pid} ended: {log})")

    def _recv(self, sock, dec, want, deadline: float):
        """Frames from sock until want(frames) is satisfied; PilError on a bad frame or timeout."""
        st0 = dict(vars(dec.stats))
        while True:
            frames = want()
            if frames is not None:
                return frames
            left = deadline - time.monotonic()
            if left <= 0:
                raise self._dead(f"no answer within {self.timeout_s:.2f} s")
            r, _, _ = select.select([sock], [], [], left)
            if not r:
                continue
            try:
                data = sock.recv(65536)
            except OSError as exc:
                raise self._dead(f"link error {exc}") from None
            if not data:
                raise self._dead("link closed")
            if sock is self.qemu.plant and self.reply_tamper is not None:
                data = self.reply_tamper(self.k, data)
            self._rx += data
            if b"\x00" not in data:                  # the UART sends byte by byte: decode whole frames
                continue
            got = dec.feed(bytes(self._rx))
            self._rx.clear()
            bad = {k: v - st0[k] for k, v in vars(dec.stats).items()
                   if k in _BAD and v != st0[k]}
            if bad:
                self.close()
                what = ", ".join(f"{name.replace('_', ' ')} {v}" for name, v in bad.items())
                raise PilError(f"sample {self.k}: corrupted frame from the target ({what})")
            self._pending.extend(got)

    def _drain_link(self) -> None:
        """Telemetry and ACKs that have arrived on UART0 (non-blocking)."""
        while True:
            try:
                data = self.qemu.link.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                raise self._dead(f"link error {exc}") from None
            if not data:
                raise self._dead("link closed")
            for fr in self._link_dec.feed(data):
                if fr.name == "telemetry":
                    self.telemetry_samples += len(fr.records)
                else:
                    self._acks.append(fr.values)

    def command(self, encode, *args) -> None:
        """Send one command (protocol encode_* function and its arguments) over UART0.

        The board acknowledges a command once its tick has applied it ("acknowledged" means
        applied, with the sample index), and in lock-step the tick runs only when step() sends a
        sample: so the ACK is awaited after the next step().  A rejected command, or no ACK
        within the reply timeout after that tick, raises PilError; DEFERRED (stored, applied
        once the board tracks) is accepted, as a board's operator would."""
        self._cmd_seq = (self._cmd_seq % 250) + 1
        frame = encode(self._cmd_seq, *args)
        self._awaiting.append((self._cmd_seq, frame_id(frame), encode.__name__, None))
        # A ping behind it: the board parses its link in order and answers a ping on receipt, so
        # the pong says the command is queued for the next tick, as in lock-step it must be.
        self._cmd_seq = (self._cmd_seq % 250) + 1
        self._token = (self._token + 1) & 0xFFFFFFFF
        ping = self.pr.encode_ping(self._cmd_seq, self._token)
        self.qemu.link.sendall(frame + ping)
        deadline = time.monotonic() + self.timeout_s
        ping_id, ping_seq = frame_id(ping), self._cmd_seq
        while True:
            self._drain_link()
            if any(a.get("token") == self._token and "layout_hash" in a for a in self._acks):
                self._acks = [a for a in self._acks if not ("layout_hash" in a or
                              (a.get("cmd_id") == ping_id and a.get("cmd_seq") == ping_seq))]
                return
            if time.monotonic() > deadline:
                raise self._dead(f"no pong after {encode.__name__}")
            select.select([self.qemu.link], [], [], max(0.0, deadline - time.monotonic()))

    def _check_acks(self, wait: bool) -> None:
        """Match the ACKs that arrived against the commands awaiting one (after a tick)."""
        ok = (self.pr.RESULT["ACCEPTED"], self.pr.RESULT["DEFERRED"])
        reasons = {v: k for k, v in self.pr.REASON.items()}
        while self._awaiting:
            self._drain_link()
            left = []
            for seq, cid, name, t0 in self._awaiting:
                a = next((x for x in self._acks if x.get("cmd_seq") == seq and x.get("cmd_id") == cid), None)
                if a is None:
                    left.append((seq, cid, name, time.monotonic() if t0 is None else t0))
                    continue
                self._acks.remove(a)
                if a["result"] not in ok:
                    raise PilError(f"sample {self.k}: the target rejected {name} "
                                   f"({reasons.get(a['reason'], a['reason'])})")
            self._awaiting = left
            if not left:
                return
            oldest = min(t for *_, t in left)
            if time.monotonic() - oldest > self.timeout_s:
                raise self._dead(f"no ACK for {left[0][2]}")
            if not wait:
                return
            select.select([self.qemu.link], [], [], max(0.0, self.timeout_s - (time.monotonic() - oldest)))

    def settle_commands(self) -> None:
        """Wait for the ACKs of every command sent (each applied by a tick already run)."""
        self._check_acks(wait=True)

    def step(self, encoder_counts: int, master_counts: int) -> dict:
        """One sample: pil_input k out, pil_output k back; returns its values (v3m_m, ...)."""
        pr = self.pr
        k = self.k
        frame = pr.encode_pil("pil_input", self._seq, index=k & 0xFFFFFFFF,
                              encoder_counts=int(encoder_counts), master_counts=int(master_counts))
        self._seq = (self._seq + 1) & 0xFF
        if self.tamper is not None:
            frame = self.tamper(k, frame)
        try:
            self.qemu.plant.sendall(frame)
        except OSError as exc:
            raise self._dead(f"plant link error {exc}") from None

        def want():
            while self._pending:
                fr = self._pending.pop(0)
                if fr.name == "pil_reject":
                    reason = {v: n for n, v in pr.PIL_REJECT.items()}.get(fr.values["reason"], fr.values["reason"])
                    self.close()
                    raise PilError(f"sample {k}: the target rejected its pil_input ({reason}; it expected "
                                   f"sample {fr.values['expected_index']})")
                if fr.name == "pil_output":
                    v = fr.values
                    if v["tick"] != k or v["input_index"] != k:
                        self.close()
                        raise PilError(f"sample {k}: the target answered for tick {v['tick']} "
                                       f"(input {v['input_index']})")
                    return v
            return None
        out = self._recv(self.qemu.plant, self._plant_dec, want, time.monotonic() + self.timeout_s)
        self.k += 1
        if self._awaiting:
            self._check_acks(wait=False)
        elif self.k % 64 == 0:
            self._drain_link()
        return out


def frame_id(frame: bytes) -> int:
    from generator.core import wire as pr
    body = pr.cobs_decode(frame.strip(b"\x00"))
    return body[1]


# --- the Table III case -----------------------------------------------------------------------
def run_case_pil(suite: dict, case, rig_params=None, cam_profile_m=None, progress=None,
                 events: dict | None = None, hooks=None, timeout_s: float = REPLY_TIMEOUT_S) -> dict:
    """sim.boards.emulator.run_case_c with the firmware on the emulated M4 (lock-step over UART1).

    The same experiment, board configuration (emulator.batch_config), rig, seed and settling rule
    as `emulate --batch`; returns its fields plus the target's command, the inputs it saw, the
    per-step instruction counts and the wall/simulated seconds.  events: {tick: (encode, args)}
    commands sent before that tick (over UART0, with ACK).  hooks(target) may set tamper hooks."""
    from generator.core.cam import CamReference
    from generator.core.metrics import PAPER_CYCLES, tracking_metrics

    from generator.codegen import fwmodel

    from sim.boards import emulator as em
    from sim.rig import Rig
    from sim.rigparams import load_rig
    from sim.steady import settle_and_record

    plugins = em.firmware_case_plugins(suite, case, after="; the baseline has no firmware")
    why = missing_tools()
    if why:
        raise NumericalError(f"PIL needs {why}")
    params = rig_params or load_rig()
    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    n = ref.n
    table = em._cam_table(cam_profile_m, case.rpm)
    model = em.firmware_model(suite, table)
    res = params.values["encoder_resolution"]
    config = em.batch_config(res, n, case.scale)
    elf = build_image(model, config)
    names = fwmodel.board_names(model)       # what the rendered board reports
    cycle = np.asarray(ref.samples, float)
    cpr = em.MASTER_COUNTS_PER_TICK * n
    rig = Rig(params, seed=case.seed)
    from generator.core import wire as pr
    enc0 = int(math.floor(rig.state()[_x_p_index()] / res + 0.5))
    log = {"enc": [], "master": [], "v": [], "counts": [], "y": []}
    events = dict(events or {})
    state = {"k": 0, "enc": enc0}
    t_start = time.perf_counter()
    with PilTarget(elf, timeout_s=timeout_s) as tgt:
        if hooks is not None:
            hooks(tgt)
        tgt.command(pr.encode_set_controller, names.index(case.controller))
        tgt.command(pr.encode_set_plugins, "rc" in plugins, "ff" in plugins)
        cmd_log = [(0, pr.encode_set_controller, (names.index(case.controller),)),
                   (0, pr.encode_set_plugins, ("rc" in plugins, "ff" in plugins))]

        def run(k_cycles: int):
            m = k_cycles * n
            e = np.empty(m)
            why = ""
            done = 0
            for j in range(m):
                k = state["k"]
                if k in events:
                    enc_fn, args = events[k]
                    tgt.command(enc_fn, *args)
                    cmd_log.append((k, enc_fn, args))
                enc = state["enc"]
                master = (k * em.MASTER_COUNTS_PER_TICK) % cpr
                out = tgt.step(enc, master)
                v = float(out["v3m_m"])
                e[j] = cycle[k % n] - enc * res
                log["enc"].append(enc)
                log["master"].append(master)
                log["v"].append(v)
                log["counts"].append(out["step_counts"])
                log["y"].append(enc * res)
                o = rig.step(v)
                state["enc"] = max(-2 ** 31, min(2 ** 31 - 1, int(o.encoder_counts)))
                state["k"] = k + 1
                done = j + 1
                if not math.isfinite(o.encoder_m):
                    why = em.REASONS[3]
                elif abs(o.encoder_m - cycle[(k + 1) % n]) > em.DIVERGENCE_M:
                    why = em.REASONS[1]
                if rig.stop_hits:
                    why = em.REASONS[2]
                if why:
                    why = f"diverged at t = {k * params.dt:.3f} s ({why})"
                    break
            if progress is not None:
                progress(state["k"] * params.dt, time.perf_counter() - t_start)
            return e[:done], why

        st = settle_and_record(run, n, case.settle_cycles, PAPER_CYCLES, dt=params.dt)
        tgt.settle_commands()
        telemetry = tgt.telemetry_samples
    wall = time.perf_counter() - t_start
    out = {"engine": "pil", "sim_s": state["k"] * params.dt, "wall_s": wall, "settle_cycles": st.settle_cycles,
           "steady": st.steady, "ticks": state["k"], "telemetry_samples": telemetry,
           "v_target": np.array(log["v"]), "enc": np.array(log["enc"], dtype=np.int64),
           "master": np.array(log["master"], dtype=np.int64), "y_m": np.array(log["y"]),
           "step_instructions": instructions(log["counts"]), "commands": cmd_log,
           "model": model, "config": config, "controller_names": names}
    if st.reason:
        return {"metrics": {}, "unstable": True, "error_m": None, "reason": st.reason, **out}
    last = st.error_m[-PAPER_CYCLES * n:]
    return {"metrics": tracking_metrics(last, n, PAPER_CYCLES), "unstable": False, "reason": "",
            "error_m": last, "error_all_m": st.error_m, **out}


def run_master_case_pil(suite: dict, case, master, rig_params=None, cam_profile_m=None,
                        timeout_s: float = REPLY_TIMEOUT_S) -> dict:
    """sim.boards.emulator.run_master_case_c with the firmware on the emulated M4 (lock-step): the
    master's counts from `master` (generator.core.master.MasterProfile) tick by tick, the dense
    cam table of the emulator's master runs (emulator.master_model), the error on round(N) angle
    points a revolution.  The reference the error is taken against is the firmware's own (the
    table by master counts, hc_ctrl.c cam_at)."""
    from generator.codegen import fwmodel
    from generator.core import wire as pr
    from generator.core.metrics import PAPER_CYCLES, tracking_metrics
    from generator.core.timebase import TICK_S

    from sim.boards import emulator as em
    from sim.rig import Rig
    from sim.rigparams import load_rig
    from sim.steady import settle_and_record
    from sim.experiments.tracking import PyMasterRun

    plugins = em.firmware_case_plugins(suite, case, after="; the baseline has no firmware")
    why = missing_tools()
    if why:
        raise NumericalError(f"PIL needs {why}")
    params = rig_params or load_rig()
    model, config, table = em.master_model(suite, cam_profile_m, master, params, case.scale)
    elf = build_image(model, config)
    names = fwmodel.board_names(model)
    cpr = em.MASTER_COUNTS_PER_TICK * table.size
    res = params.values["encoder_resolution"]
    rig = Rig(params, seed=case.seed)
    ref = PyMasterRun.__new__(PyMasterRun)             # only its cam_at (the firmware's table rule)
    ref.table, ref.cpr = table, cpr
    m = int(round(120000.0 / master.rpm0))
    state = {"k": 0, "enc": int(math.floor(rig.state()[_x_p_index()] / res + 0.5)), "revs": 0}
    err, revk = [], []
    t_start = time.perf_counter()
    with PilTarget(elf, timeout_s=timeout_s) as tgt:
        tgt.command(pr.encode_set_controller, names.index(case.controller))
        tgt.command(pr.encode_set_plugins, "rc" in plugins, "ff" in plugins)

        def run_revs(k_revs: int):
            target = state["revs"] + int(k_revs)
            why = ""
            while master.rev(np.array([state["k"] * TICK_S]))[0] < target + TICK_S * master.rpm0 / 60:
                k = state["k"]
                count = int(master.counts(k, 1, cpr)[0])
                out = tgt.step(state["enc"], count)
                v = float(out["v3m_m"])
                err.append(case.scale * ref._cam_at(count * table.size) - state["enc"] * res)
                revk.append(float(master.rev(np.array([k * TICK_S]))[0]))
                o = rig.step(v)
                state["enc"] = max(-2 ** 31, min(2 ** 31 - 1, int(o.encoder_counts)))
                state["k"] = k + 1
                if not math.isfinite(o.encoder_m) or abs(err[-1]) > em.DIVERGENCE_M or rig.stop_hits:
                    why = f"diverged at t = {k * params.dt:.3f} s"
                    break
            if why:
                return np.zeros(0), why
            out_e = em.angle_cycles(np.array(err), np.array(revk), state["revs"], target, m)
            state["revs"] = target
            return out_e, ""

        st = settle_and_record(run_revs, m, case.settle_cycles, PAPER_CYCLES)
        tgt.settle_commands()
    out = {"engine": "pil", "sim_s": state["k"] * params.dt, "wall_s": time.perf_counter() - t_start,
           "settle_cycles": st.settle_cycles, "steady": st.steady, "ticks": state["k"]}
    if st.reason:
        return {"metrics": {}, "unstable": True, "error_m": None, "reason": st.reason, **out}
    last = st.error_m[-PAPER_CYCLES * m:]
    return {"metrics": tracking_metrics(last, m, PAPER_CYCLES), "unstable": False, "reason": "",
            "error_m": last, **out}


def _x_p_index() -> int:
    """Index of the piston position in the rig state (rig.h's enum, HC_X_P)."""
    from sim.native import CSRC
    import re
    text = (CSRC / "rig.h").read_text()
    body = text[text.index("enum"):]
    names = re.findall(r"\b(HC_X_[A-Z0-9_]+)\b", body[:body.index("}")])
    return names.index("HC_X_P")


def host_replay(res: dict, target: str = "host") -> np.ndarray:
    """The host build (`host`: double, or `generic-f32`: float32) fed the very inputs the target
    saw, with the same commands at the same ticks: its DAC command per sample (for
    max |u_target - u_host|, and the bit-for-bit check against the float32 build)."""
    from generator.codegen import render as firmware, toolchain
    lib = toolchain.stored_host_library(res["model"], target, res["config"])
    fw = firmware.HostFirmware(lib, real="double" if target == "host" else "float")
    seq = 0
    v = np.empty(res["ticks"])
    cuts = sorted({k for k, _, _ in res["commands"]} | {res["ticks"]})
    start = 0
    cmds = list(res["commands"])
    for stop in cuts:
        if stop > start:
            r = fw.run(res["enc"][start:stop], res["master"][start:stop])
            v[start:stop] = r["v3m"]
            fw.read_tx()
            start = stop
        for _k, enc_fn, args in [c for c in cmds if c[0] == stop]:
            seq += 1
            fw.command(enc_fn(seq, *args))
    return v


def host_trace(suite: dict, case, ticks: int, rig_params=None, cam_profile_m=None, events=None) -> np.ndarray:
    """Error r - y of the host closed loop (emulate --batch's engine) for exactly `ticks` samples."""
    from generator.core.cam import CamReference

    from sim.boards import emulator as em
    from sim.rigparams import load_rig
    params = rig_params or load_rig()
    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    lib, model = em.case_library(suite, cam_profile_m, case.rpm, params, case.scale)
    emu = em.Emulator(lib, params, seed=case.seed, n_per_rev=ref.n)
    em.configure(emu, emu.controller_names().index(case.controller), tuple(case.plugins))
    cycle = np.asarray(ref.samples, float)
    e = np.empty(ticks)
    k = 0
    seq = 10
    for stop in sorted(set((events or {})) | {ticks}):
        if stop > k:
            r_next = cycle[(k + 1 + np.arange(stop - k)) % ref.n]
            rec = emu.track(r_next, divergence_m=1.0)
            e[k:stop] = cycle[np.arange(k, stop) % ref.n] - rec["y_m"]
            emu.read_tx()
            k = stop
        if events and stop in events:
            enc_fn, args = events[stop]
            seq += 1
            emu.command(enc_fn(seq, *args))
    return e


def agreement_bound(e_target: np.ndarray, e_host: np.ndarray, n: int) -> dict:
    """|metric(e_T) - metric(e_H)| <= bound, for each Table III figure, over the same cycles.

    Each figure is the mean or the population std over the cycles of a seminorm s of that cycle's
    error (max |e|, RMS e, RMS of e minus the mean cycle: the last one through a linear map).  By
    the triangle inequality |s(e_T) - s(e_H)| <= s(e_T - e_H) for every cycle c, hence
      |mean_c s(e_T,c) - mean_c s(e_H,c)| <= mean_c s(d_c)
      |std_c  s(e_T,c) - std_c  s(e_H,c)| <= rms_c  |s(e_T,c) - s(e_H,c)| <= rms_c s(d_c)
    (std is itself a seminorm of the per-cycle vector, bounded by its RMS), d = e_T - e_H."""
    from generator.core.metrics import PAPER_CYCLES, per_cycle
    d = per_cycle(np.asarray(e_target) - np.asarray(e_host), n, PAPER_CYCLES)
    out = {}
    for key in ("max", "rms", "c2c"):
        out[f"{key}_um"] = float(np.mean(d[key]) * 1e6)
        out[f"{key}_std_um"] = float(np.sqrt(np.mean(d[key] ** 2)) * 1e6)
    return out


# --- free-running: the board on a pty, the rig answering each tick --------------------------------
class FreeRunningBoard:
    """The image free-running in QEMU (SysTick at 2 kHz of QEMU's virtual clock, hc_step() in its
    interrupt, the link in the main loop), UART0 on a pty for `hydracam supervise`, the rig on
    the host.  The plant thread answers every pil_output of tick t with the pil_input of tick
    t + 1 (rig one period on, master 64 counts on).

    Default (hold): `-icount shift=HOLD_SHIFT,sleep=off` and the image stops SysTick after each
    tick until the next sample has come; with no timer deadline QEMU's virtual clock stands still
    while the host computes, so every tick reads a fresh sample and the board runs at the rate the
    host sustains (2000 ticks a wall second at best).  realtime=True: no -icount, the virtual clock
    is the wall clock; an answer that misses the next tick leaves the target reading the previous
    sample, as a late sensor would (stats()["late"] counts those ticks)."""

    def __init__(self, suite: dict, controllers=None, rig_params=None, cam_profile_m=None,
                 rpm: float = 600.0, scale: float = 1.0, seed: int = 0, link: str | None = None,
                 controller: str | None = None, realtime: bool = False):
        from sim.boards import emulator as em
        from sim.rigparams import load_rig
        self.rig_params = rig_params or load_rig()
        self.controllers = em.controller_names(suite, controllers)   # the order generate uses
        if controller is not None and controller not in self.controllers:
            raise InputError(f"initial controller {controller!r} is not among {', '.join(self.controllers)}")
        self.initial_controller = controller
        table = em._cam_table(cam_profile_m, rpm)
        self.n = table.size
        model = em.firmware_model(suite, table, self.controllers)
        config = em.realtime_config(self.rig_params.values["encoder_resolution"], self.n, scale)
        if realtime:
            config.update(FREE_CONFIG)
        self.elf = build_image(model, config)
        self.seed = int(seed)
        self.realtime = bool(realtime)
        self.qemu = (QemuTarget(self.elf, "free", link=link, shift=None) if self.realtime
                     else QemuTarget(self.elf, "free", link=link, shift=HOLD_SHIFT, hold=True))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._stats = {"ticks": 0, "late": 0, "rejected": 0, "frame_errors": 0}
        self.error: str | None = None

    @property
    def port_path(self) -> str:
        return self.qemu.link_symlink or self.qemu.link_path

    def start(self) -> "FreeRunningBoard":
        self.qemu.start()
        # the plant thread first: the board acknowledges a command once a tick has applied it,
        # and in hold mode the board ticks only as the samples come
        self._thread = threading.Thread(target=self._serve, name="hydracam-pil-plant", daemon=True)
        self._thread.start()
        if self.initial_controller is not None:
            self._select_initial()
        return self

    def _select_initial(self) -> None:
        """set_controller over UART0 in the first ticks, before any client (seq 0xFF, so a client's
        first command is unlikely to be taken for a retry); its ACK is not the client's."""
        import termios

        from generator.core import wire as pr
        fd = self.qemu._slave_fd
        frame = pr.encode_set_controller(0xFF, self.controllers.index(self.initial_controller))
        want = pr.BY_NAME["set_controller"].id
        dec = pr.FrameDecoder()
        t0 = time.monotonic()
        t_sent = -1.0
        while time.monotonic() - t0 < BOOT_TIMEOUT_S:
            if time.monotonic() - t_sent > 0.25:      # QEMU reads its pty only once it sees it open:
                os.write(fd, frame)                    # resend until acknowledged (the board de-duplicates)
                t_sent = time.monotonic()
            r, _, _ = select.select([fd], [], [], 0.05)
            try:
                got = os.read(fd, 65536) if r else b""
            except (BlockingIOError, InterruptedError):  # readable, then drained: a pty wake-up without data
                got = b""
            if got and any(f.name == "ack" and f.values["cmd_id"] == want and f.values["cmd_seq"] == 0xFF
                           for f in dec.feed(got)):
                termios.tcflush(fd, termios.TCIFLUSH)
                return
        raise PilError(f"the target did not acknowledge the initial controller: {self.qemu.log()}")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self.qemu.close()

    def __enter__(self) -> "FreeRunningBoard":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self.qemu.alive()

    def stats(self) -> dict:
        with self._lock:
            return {**self._stats, "sim_s": self._stats["ticks"] * self.rig_params.dt}

    def _serve(self) -> None:
        from generator.core import wire as pr

        from sim.boards import emulator as em
        from sim.rig import Rig
        try:
            rig = Rig(self.rig_params, seed=self.seed)
            res = self.rig_params.values["encoder_resolution"]
            cpr = em.MASTER_COUNTS_PER_TICK * self.n
            sock = self.qemu.plant
            dec = pr.FrameDecoder("board", pr.PIL_MESSAGES)
            enc = int(math.floor(rig.state()[_x_p_index()] / res + 0.5))
            seq = 0
            sock.setblocking(True)
            sock.sendall(b"\x00" + pr.encode_pil("pil_input", seq, index=0, encoder_counts=enc, master_counts=0))
            last_tick = -1
            buf = bytearray()
            while not self._stop.is_set():
                r, _, _ = select.select([sock], [], [], 0.2)
                if not r:
                    if not self.qemu.alive():
                        raise PilError(f"QEMU exited: {self.qemu.log()}")
                    continue
                data = sock.recv(65536)
                if not data:
                    raise PilError("the target closed the plant link")
                buf += data
                if b"\x00" not in data:
                    continue
                frames = dec.feed(bytes(buf))
                buf.clear()
                for fr in frames:
                    if fr.name == "pil_reject":
                        with self._lock:
                            self._stats["rejected"] += 1
                        continue
                    v = fr.values
                    t = v["tick"]
                    if t <= last_tick:
                        continue
                    # ticks the rig missed (no output seen) are run with this command too
                    for _ in range(t - last_tick):
                        o = rig.step(float(v["v3m_m"]))
                    last_tick = t
                    enc = max(-2 ** 31, min(2 ** 31 - 1, int(o.encoder_counts)))
                    seq = (seq + 1) & 0xFF
                    sock.sendall(pr.encode_pil("pil_input", seq, index=(t + 1) & 0xFFFFFFFF, encoder_counts=enc,
                                               master_counts=((t + 1) * em.MASTER_COUNTS_PER_TICK) % cpr))
                    with self._lock:
                        self._stats["ticks"] = t + 1
                        self._stats["late"] += int(v["input_index"] != t)
                        self._stats["frame_errors"] = (dec.stats.crc_errors + dec.stats.truncated
                                                       + dec.stats.length_errors)
        except (OSError, PilError) as exc:
            if not self._stop.is_set():
                self.error = str(exc)


# --- make bench -------------------------------------------------------------------------------
def bench_rows(model: dict, quick: bool = False) -> list[dict]:
    """`make bench` rows: hc_step instructions on the emulated M4 (the host callgrind driver's
    sequence, so the figures sit next to the host ones) and the lock-step PIL speed."""
    names = ("hc_step instructions on the M4 (fb)", "hc_step instructions on the M4 (all)",
             "PIL lock-step exchange")
    why = missing_tools()
    if why:
        return [{"name": n, "unit": u, "skipped": why}
                for n, u in zip(names, ("instructions", "instructions", "samples / wall s"))]
    rows = []
    meaning = ("Thumb-2 instructions retired in hc_step() and its callees, counted by QEMU -icount "
               f"(shift {ICOUNT_SHIFT}) with SysTick; not cycles: QEMU models no pipeline, wait states "
               "or multi-cycle FPU divide/sqrt (an M4 takes about 1-1.5 cycles per instruction here)")
    for name, plugs in zip(names[:2], (False, True)):
        n = bench_instructions(model, plugins=plugs)
        rows.append({"name": name, "unit": "instructions", "controller": model["controllers"][0]["name"],
                     "meaning": meaning, "median": n, "min": n, "max": n, "runs": 1})
    elf = build_image(model, {"fade_ticks": 1})
    steps = 400 if quick else 2000
    with PilTarget(elf) as tgt:
        t0 = time.perf_counter()
        for k in range(steps):
            tgt.step(k % 7, (k * 64) % model_cpr(model))
        rate = steps / (time.perf_counter() - t0)
    rows.append({"name": names[2], "unit": "samples / wall s", "median": rate, "min": rate, "max": rate,
                 "runs": 1, "meaning": "one pil_input and one pil_output over the emulated UART1 per sample "
                                       "(2000 samples are one simulated second)"})
    return rows


def model_cpr(model: dict) -> int:
    from generator.codegen.render import DEFAULT_CONFIG
    return int(DEFAULT_CONFIG["master_cpr"])


# --- float32 against double on the host (what PIL against emulate --batch measures) --------------
def float32_host_case(suite: dict, case, rig_params=None, cam_profile_m=None) -> dict:
    """emulate --batch's run with the generic-f32 build (float32) in place of the host (double)
    build.  The target computes what generic-f32 computes, bit for bit (checked on every PIL run),
    so this is the PIL run at C speed: it lets the float32-vs-double difference of a Table III
    figure be measured over many seeds (README "Processor-in-the-loop")."""
    from generator.core.metrics import PAPER_CYCLES, tracking_metrics
    from generator.core.cam import CamReference

    from sim.boards import emulator as em
    from sim.rigparams import load_rig
    from sim.steady import settle_and_record
    params = rig_params or load_rig()
    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    table = em._cam_table(cam_profile_m, case.rpm)
    model = em.firmware_model(suite, table)
    cfg = em.batch_config(params.values["encoder_resolution"], table.size, case.scale)
    lib = em.build_library(model, cfg, target="generic-f32")
    emu = em.Emulator(lib, params, seed=case.seed, n_per_rev=ref.n)
    em.configure(emu, emu.controller_names().index(case.controller), tuple(case.plugins))
    n, cycle, state = ref.n, np.asarray(ref.samples, float), {"k": 0}

    def run(k_cycles: int):
        r_next = cycle[(state["k"] + 1 + np.arange(k_cycles * n)) % n]
        rec = emu.track(r_next)
        state["k"] += rec["ticks"]
        return rec["r_m"] - rec["y_m"], (f"diverged ({em.REASONS[rec['reason']]})" if rec["reason"] else "")
    st = settle_and_record(run, n, case.settle_cycles, PAPER_CYCLES)
    if st.reason:
        return {"metrics": {}, "unstable": True, "reason": st.reason, "settle_cycles": st.settle_cycles}
    return {"metrics": tracking_metrics(st.error_m[-PAPER_CYCLES * n:], n, PAPER_CYCLES), "unstable": False,
            "reason": "", "settle_cycles": st.settle_cycles}

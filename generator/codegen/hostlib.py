"""The one loader of a generated firmware library in this process (cffi ABI mode).

Why one: every user (the host firmware of the tests and PIL checks, the emulator that closes it
around the rig in sim/boards/emulator.py) makes the same calls on a firmware instance: commands in, bytes
out, signals, link counters, the board's names.  The firmware's state is a caller-owned instance
(hc_t, hc_instance.h), so the library is loaded once and each FirmwareLib owns its own instance
memory (hc_instance_size() bytes, allocated here): any number of instances run side by side in
one process, on one copy of the library.  The declarations are parsed from the rendered headers of the tree the library was
built from (hc_types.h, hc_ctrl.h and the simulation HAL's prototypes), like sim/csrc/rig.h, so a
field added to hc_signals_t reaches Python without a second copy typed by hand.
"""
from __future__ import annotations

import re
from pathlib import Path

from generator.core import wire as protocol


def header_cdef(text: str) -> str:
    """C header text as cffi cdef text: comments and preprocessor lines removed."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))


def _prototypes(c_text: str, prefix: str) -> str:
    """The top-level prototypes `... prefix...(...);` of a C file (its definitions are skipped)."""
    text = re.sub(r"/\*.*?\*/", "", c_text, flags=re.S)
    return "\n".join(m.group(0) for m in re.finditer(rf"^[A-Za-z_][\w \*]*\b{prefix}\w*\([^;{{]*\);", text, re.M))


def firmware_cdef(tree) -> str:
    """cffi declarations of a rendered host/generic-f32 tree: hc_real_t, the API of hc_ctrl.h and
    the simulation HAL's entry points (hc_sim_*)."""
    tree = Path(tree)
    return "\n".join([header_cdef((tree / "hc_types.h").read_text()),
                      header_cdef((tree / "hc_ctrl.h").read_text()),
                      _prototypes((tree / "hc_hal_sim.c").read_text(), "hc_sim_")])


def real_type(tree) -> str:
    """'double' or 'float': the target's hc_real_t (hc_types.h)."""
    m = re.search(r"typedef\s+(double|float)\s+hc_real_t\s*;", (Path(tree) / "hc_types.h").read_text())
    if m is None:
        raise ValueError(f"{tree}/hc_types.h: no typedef of hc_real_t")
    return m.group(1)


_LIBS: dict = {}


def load_library(ffi, lib_path):
    """The library at lib_path, opened once per process and declaration set (instances carry
    their own state, so every user shares the one mapping; the declaration set is kept with it)."""
    st = Path(lib_path).stat()               # a library rebuilt at the same path is a new file
    key = (id(ffi), str(Path(lib_path).resolve()), st.st_ino, st.st_mtime_ns)
    lib = _LIBS.get(key)
    if lib is None:
        lib = _LIBS[key] = (ffi, ffi.dlopen(str(lib_path)))
    return lib[1]


def new_instance(ffi, ctype: str, size: int):
    """Zeroed memory of `size` bytes, 8-byte aligned (hc_t holds doubles, uint32 and pointers),
    as a `ctype *`; the returned owner keeps it alive."""
    owner = ffi.new("uint64_t[]", (int(size) + 7) // 8)
    return owner, ffi.cast(ctype + " *", owner)


class FirmwareLib:
    """One firmware instance (hc_t) on a library loaded with `ffi` (whose cdef holds
    firmware_cdef); `hc` is the instance pointer.  The library is shared, the instance is not.

    Typical use: command() bytes from the host, step the firmware, read_tx() what its UART sends."""

    CHUNK = 65536

    def __init__(self, ffi, lib_path, hc=None):
        self.ffi = ffi
        self.lib = load_library(ffi, lib_path)
        if hc is None:
            self._hc_owner, hc = new_instance(ffi, "hc_t", self.lib.hc_instance_size())
        self.hc = hc
        self._chunk = ffi.new("uint8_t[]", self.CHUNK)

    @property
    def sig(self):
        """The instance's hc_signals_t (live: read after a step)."""
        return self.lib.hc_signals(self.hc)

    def command(self, data: bytes) -> None:
        """Bytes from the link (framed commands); applied at the next tick."""
        buf = self.ffi.from_buffer(bytes(data))
        self.lib.hc_rx_bytes(self.hc, self.ffi.cast("uint8_t *", buf), len(data))

    def read_tx(self, flush: bool = False, max_bytes: int | None = None) -> bytes:
        """What the board sends: ACKs, PONGs, full telemetry batches (partial ones too if flush)."""
        if flush:
            self.lib.hc_tlm_flush(self.hc)
        else:
            self.lib.hc_background(self.hc)
        out = bytearray()
        limit = max_bytes if max_bytes is not None else 1 << 62
        while len(out) < limit:
            n = self.lib.hc_tx_pop(self.hc, self._chunk, min(self.CHUNK, limit - len(out)))
            if n == 0:
                break
            out += self.ffi.buffer(self._chunk, n)[:]
        return bytes(out)

    def signals(self) -> dict:
        s = self.lib.hc_signals(self.hc)
        return {k: getattr(s, k) for k, _ in self.ffi.typeof("hc_signals_t").fields}

    def link_stats(self) -> dict:
        s = self.lib.hc_link_stats(self.hc)
        return {k: getattr(s, k) for k, _ in self.ffi.typeof("hc_link_stats_t").fields}

    def controller_names(self) -> list[str]:
        """The board's own names, index order (what its PONG reports)."""
        return protocol.decode_names(self.ffi.string(self.lib.hc_controller_names()))


_FFIS: dict = {}


def _host_ffi(cdef: str):
    """One parsed declaration set per layout and process (so the library is opened once)."""
    ffi = _FFIS.get(cdef)
    if ffi is None:
        import cffi
        ffi = _FFIS[cdef] = cffi.FFI()
        ffi.cdef(cdef)
    return ffi


SIM_COLUMNS = ("r", "y", "e", "u_rc", "u_fb", "u_ff", "v_unsat", "v3m")


class HostFirmware(FirmwareLib):
    """The generated controller in this process, with the simulation HAL (hc_hal_sim.c): the
    library libhc_sim.so of a rendered host or generic-f32 tree (toolchain.build_host_library).

    Each HostFirmware owns its own instance (hc_t) on the one loaded library."""

    POISON_SLOTS = {"kfb_state": 0, "rc_memory": 1, "offset": 2, "ff_history": 3, "cam_scale": 4}

    def __init__(self, lib_path, real: str | None = None):
        import numpy as np
        tree = Path(lib_path).parent
        self.real = real_type(tree)
        if real is not None and real != self.real:
            raise ValueError(f"{lib_path}: built for {self.real}, not {real}")
        super().__init__(_host_ffi(firmware_cdef(tree)), lib_path)
        self._dtype = np.float64 if self.real == "double" else np.float32
        self._inputs = (0, 0)
        self.lib.hc_init(self.hc)
        self._sig = self.lib.hc_signals(self.hc)

    def reset(self) -> None:
        self.lib.hc_init(self.hc)

    def set_inputs(self, encoder_counts: int, master_counts: int) -> None:
        """The encoder and master readings the next step() takes (the board's HAL reads)."""
        self._inputs = (int(encoder_counts), int(master_counts))

    def step(self) -> float:
        """One tick on the inputs of set_inputs(); returns v_3m (m)."""
        return float(self.lib.hc_step(self.hc, *self._inputs))

    def run(self, encoder_counts, master_counts) -> dict:
        """Many ticks in one C call (open loop); returns SIM_COLUMNS arrays."""
        import numpy as np
        enc = np.ascontiguousarray(encoder_counts, dtype=np.int32)
        mas = np.ascontiguousarray(master_counts, dtype=np.uint32)
        if enc.shape != mas.shape or enc.ndim != 1:
            raise ValueError("encoder and master sequences must be 1-D and of equal length")
        out = np.zeros((enc.size, len(SIM_COLUMNS)), dtype=self._dtype)
        ctype = "double *" if self.real == "double" else "float *"
        self.lib.hc_sim_run(self.hc, enc.size, self.ffi.cast("int32_t *", enc.ctypes.data),
                            self.ffi.cast("uint32_t *", mas.ctypes.data), self.ffi.cast(ctype, out.ctypes.data))
        return {k: out[:, i].astype(float) for i, k in enumerate(SIM_COLUMNS)}

    def set_rc_transfer(self, keep: bool) -> None:
        self.lib.hc_set_rc_transfer(self.hc, 1 if keep else 0)

    def set_switch_warmup(self, ticks: int) -> None:
        self.lib.hc_set_switch_warmup(self.hc, int(ticks))

    def poison(self, slot: str, value: float = float("nan")) -> None:
        """Fault injection (sim builds only): overwrite one piece of controller state with `value`
        (NaN by default), as a RAM upset would; the next hc_step() must catch it."""
        self.lib.hc_sim_poison(self.hc, self.POISON_SLOTS[slot], value)

    def __getattr__(self, name):
        # accessors for internal signals: fw.e_m, fw.u_rc_m, fw.controller, ...
        if name.startswith("_") or name in ("lib", "ffi", "real", "hc"):
            raise AttributeError(name)
        sig = self.__dict__.get("_sig")
        if sig is not None and hasattr(sig, name):
            return getattr(sig, name)
        raise AttributeError(name)

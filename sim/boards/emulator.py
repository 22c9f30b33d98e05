"""Host emulator, batch mode: the generated firmware closed around the rig model, all in C.

Why: the Python reference loop (sim.experiments.tracking.run_case) checks the *design*; this checks the
*generated code* against the same nonlinear rig, with the firmware reading its inputs through
its HAL exactly as on the board (encoder counts, master angle counts) and the loop running in C
(one cffi call per run, no Python per sample).  The two must agree on every Table III metric.

How the firmware is made to run the same experiment as the Python reference:
  * its cam table is CamReference(profile, rpm).samples and the master turns at a constant
    whole number of counts per tick (master_cpr = 64 N), so the table is read without
    interpolation error and r[k] equals CamReference(..., scale).samples[k mod N];
  * controller and plug-ins are sent as protocol commands before the first tick; the cam
    scale is the firmware's initial scale (a double constant: the command's float32 is not
    exact, see case_library);
  * board constants that only shape *transitions* are set so the run starts in its final
    configuration, as the Python one does: plug-in fades of one tick; and the board's
    supervision (3 mm tracking error, encoder jump, timed checks such as the link timeout)
    is widened or disabled, since the reference has none: its own divergence rule
    (|e| > 20 mm or an end stop) is applied instead, in C;
  * the encoder count size is the rig's (encoder_resolution).
On the first tick (no master advance measured yet) the firmware previews at the table's own
speed, one point a tick, as the reference does.  With all this the two engines give the same
numbers (bit for bit on every Table III case of the default suite, seed 0).  The time goes
into the rig model (about 97 %: ten RK4 sub-steps a tick), not into the firmware.

Built libraries are artefacts of the store (generator.core.store, kind "emu": keyed by the
firmware model, configuration, target and the source digest of every module and C file that goes
into the build); the library is loaded once per process and each Emulator owns its instance
(hc_emu_t: the firmware's hc_t, the rig and the HAL state), so any number of emulators run side by
side.
"""
from __future__ import annotations

import functools
import json
import time
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

import numpy as np

from generator.codegen.hostlib import FirmwareLib
from generator.core.errors import InputError
from sim.rig import c_rig_params
from sim.native import CSRC, compiler, header_cdef

PROJECT = Path(__file__).resolve().parents[2]
EMU_C = ["emu_loop.c", "rig.c"]
EMU_H = ["emu_loop.h", "rig.h"]
EMU_WARN = ["-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
DIVERGENCE_M = 0.02                 # sim.experiments.closedloop.run_loop's default bound
MASTER_COUNTS_PER_TICK = 64         # master_cpr = 64 N: 12800 at 600 r/min, the board's encoder
REASONS = {1: "|error| > 20 mm", 2: "end stop hit", 3: "|error| > 20 mm"}


def batch_config(encoder_m_per_count: float, n_per_rev: int, scale: float) -> dict:
    """Firmware configuration for a batch run (see the module docstring for why each entry).

    Keys the firmware generator does not know (older or newer firmware) are left out."""
    from generator.codegen.render import DEFAULT_CONFIG
    cfg = {"encoder_m_per_count": float(encoder_m_per_count),
           "master_cpr": MASTER_COUNTS_PER_TICK * int(n_per_rev),
           "init_scale": float(scale), "fade_ticks": 1,
           "max_tracking_error_m": 1.0, "max_enc_step_counts": 1_000_000_000,
           # board supervision the reference loop does not have (0 disables a timed check)
           "link_timeout_s": 0.0, "sat_fault_ms": 0.0, "stuck_ms": 0.0,
           "soft_limit_m": 0.5, "end_stop_m": 1.0}
    return {k: v for k, v in cfg.items() if k in DEFAULT_CONFIG}


# The board's own fault thresholds (generator.codegen.render.DEFAULT_CONFIG) that batch_config widens;
# supervision="board" keeps them, so a case that would trip the board's protection says which.
BOARD_FAULT_KEYS = ("max_tracking_error_m", "max_enc_step_counts", "sat_fault_ms", "stuck_ms",
                    "soft_limit_m", "end_stop_m")
SUPERVISION = ("reference", "board")


_OVERRIDES: dict = {}


@contextmanager
def config_overrides(over: dict):
    """Inside the block every batch run's firmware configuration (batch_config_supervised) has
    `over` on top (generator.codegen.overrides.parse_overrides; the study tools' --set): the
    libraries are keyed by their configuration, so an override builds its own.  Nested blocks
    stack; the previous overrides are back on exit."""
    saved = dict(_OVERRIDES)
    _OVERRIDES.update(over)
    try:
        yield
    finally:
        _OVERRIDES.clear()
        _OVERRIDES.update(saved)


def batch_config_supervised(encoder_m_per_count: float, n_per_rev: int, scale: float,
                            supervision: str = "reference") -> dict:
    """batch_config, or with supervision="board" the board's fault thresholds restored (the
    link timeout stays off: a batch run has no host sending pings); config_overrides on top."""
    from generator.codegen.render import DEFAULT_CONFIG
    if supervision not in SUPERVISION:
        raise InputError(f"supervision must be one of {', '.join(SUPERVISION)}, got {supervision!r}")
    cfg = batch_config(encoder_m_per_count, n_per_rev, scale)
    if supervision == "board":
        cfg.update({k: DEFAULT_CONFIG[k] for k in BOARD_FAULT_KEYS if k in DEFAULT_CONFIG})
        if cfg.get("max_enc_step_counts") is None:
            cfg.pop("max_enc_step_counts", None)      # derived from v_max by the generator
    cfg.update(_OVERRIDES)
    return cfg


def fault_name(bits: int) -> str:
    """Name of a FAULT_BITS value ('' for 0), as the supervisor shows it."""
    from generator.core.wire import FAULT_BITS
    names = [n for n, b in FAULT_BITS.items() if int(bits) & b]
    return "+".join(names) if names else ("" if not bits else f"bits {int(bits)}")


def realtime_config(encoder_m_per_count: float, n_per_rev: int, scale: float = 1.0) -> dict:
    """Board defaults: fades, slews and fault stops as on the rig; only the sensors are the model's."""
    return {"encoder_m_per_count": float(encoder_m_per_count),
            "master_cpr": MASTER_COUNTS_PER_TICK * int(n_per_rev), "init_scale": float(scale)}


def library_key(model: dict, target: str, config: dict) -> str:
    """Store key of an emulator library: the firmware model, target and configuration, and the
    source digest of the code that renders and compiles it (templates, rig and loop C included)."""
    from generator.core import store
    return store.digest("emu-library", model, {"target": target, "config": config},
                        store.source_digest("sim.boards.emulator"))


@lru_cache(maxsize=32)
def _built(key: str) -> Path | None:
    from generator.core import store
    hit = store.lookup("emu", key)
    return hit.path / "libhc_emu.so" if hit is not None else None


def build_library(model: dict, config: dict, target: str = "host") -> Path:
    """Render `target` and compile firmware core + rig + emulator HAL into one shared object.

    An artefact of the store (generator.core.store, kind "emu", keyed by library_key): made once,
    published atomically, so a parallel build never loads a half-written library."""
    from generator.codegen import render as firmware, toolchain
    from generator.core import store
    if target not in ("host", "generic-f32"):
        raise InputError(f"the emulator runs host or generic-f32 builds, not {target!r}")
    key = library_key(model, target, config)
    hit = _built(key)
    if hit is not None and hit.exists():
        return hit

    def build(tmp: Path) -> None:
        firmware.render(model, target, tmp, config)
        jobs = toolchain.firmware_jobs(tmp, firmware.CORE_C) + [(CSRC / f, EMU_WARN) for f in EMU_C]
        toolchain.compile_shared(jobs, tmp / "libhc_emu.so", cc=compiler(), includes=(tmp, CSRC))
        (tmp / "model.json").write_text(json.dumps(model, sort_keys=True))
    entry = store.make("emu", key, build, {"target": target, "config": config,
                                            "suite_hash": model.get("suite_hash")})
    _built.cache_clear()
    return entry.path / "libhc_emu.so"


def _cdef(tree: Path) -> str:
    """Declarations parsed from the headers: the rig's, the firmware tree's own (the library was
    built from it: generator.codegen.hostlib.firmware_cdef) and the emulator loop's."""
    from generator.codegen.hostlib import firmware_cdef
    return "\n".join([header_cdef(CSRC / "rig.h"), firmware_cdef(tree), header_cdef(CSRC / "emu_loop.h")])


@functools.lru_cache(maxsize=4)
def _ffi(cdef: str):
    """One parsed declaration set per process and layout (parsing costs more than a short run);
    each Emulator owns its own instance memory, so the C state stays private."""
    import cffi
    ffi = cffi.FFI()
    ffi.cdef(cdef)
    return ffi


class Emulator(FirmwareLib):
    """One emulated board + rig: its own hc_emu_t instance on the shared library.

    Typical use: send commands with command(), then track() (batch) or run() chunks (real time)
    and read_tx() what the board's UART would send (generator.codegen.hostlib.FirmwareLib)."""

    def __init__(self, lib_path, rig_params=None, seed: int = 0, n_per_rev: int = 200):
        from sim.rigparams import load_rig
        self.params = rig_params or load_rig()
        from generator.codegen.hostlib import load_library, new_instance
        ffi = _ffi(_cdef(Path(lib_path).parent))
        lib = load_library(ffi, lib_path)
        self._emu_owner, self.emu = new_instance(ffi, "hc_emu_t", lib.hc_emu_size())
        super().__init__(ffi, lib_path, hc=lib.hc_emu_firmware(self.emu))
        self._p = c_rig_params(self.ffi, self.lib, self.params)
        self.n_per_rev = int(n_per_rev)
        self.reset(seed)

    @property
    def dt(self) -> float:
        return self.params.dt

    def reset(self, seed: int = 0) -> None:
        """Firmware hc_init() and a fresh rig at null with this noise seed; master at angle 0."""
        self.seed = int(seed)
        self.lib.hc_emu_init(self.emu, self._p, self.seed & 0xFFFFFFFFFFFFFFFF, MASTER_COUNTS_PER_TICK,
                             MASTER_COUNTS_PER_TICK * self.n_per_rev)

    def run(self, n: int) -> int:
        """n ticks, nothing recorded; returns the ticks since reset."""
        return int(self.lib.hc_emu_run(self.emu, int(n)))

    def track(self, r_next: np.ndarray, divergence_m: float = DIVERGENCE_M, master=None) -> dict:
        """len(r_next) ticks of closed-loop tracking in one C call (see hc_emu_track); master, when
        given, is the master encoder's reading at each tick (hc_emu_track_master)."""
        rn = np.ascontiguousarray(r_next, dtype=np.float64)
        n = rn.size
        r, y, v = np.zeros(n), np.zeros(n), np.zeros(n)
        reason = self.ffi.new("int32_t *")
        dp = lambda a: self.ffi.cast("double *", self.ffi.from_buffer(a))
        if master is not None:
            mc = np.ascontiguousarray(master, dtype=np.uint32)
            if mc.size != n:
                raise ValueError(f"master counts: {mc.size} for {n} ticks")
            done = int(self.lib.hc_emu_track_master(self.emu, n, self.ffi.cast("uint32_t *", self.ffi.from_buffer(mc)),
                                                    dp(rn), float(divergence_m), dp(r), dp(y), dp(v), reason))
        else:
            done = int(self.lib.hc_emu_track(self.emu, n, dp(rn), float(divergence_m), dp(r), dp(y), dp(v), reason))
        return {"r_m": r[:done], "y_m": y[:done], "v_m": v[:done], "ticks": done, "reason": int(reason[0])}

    def track_cam(self, n_chunks: int, chunk: int, table, k0: int, divergence_m: float = DIVERGENCE_M) -> dict:
        """n_chunks x chunk ticks of cam tracking at the board's own cam scale, in one C call
        (hc_emu_track_cam): per chunk the reference is the scale the board shows times the table,
        as a host loop of track() calls makes it, and the link's bytes are read and dropped after
        each chunk.  Returns the error per tick and the scale, controller and faults per chunk of
        the chunks completed ("chunks"), and why it stopped ("reason", 0 if it did not)."""
        tb = np.ascontiguousarray(table, dtype=np.float64)
        n = int(n_chunks) * int(chunk)
        e = np.zeros(n)
        scale = np.zeros(int(n_chunks))
        ctl = np.zeros(int(n_chunks), np.uint32)
        faults = np.zeros(int(n_chunks), np.uint32)
        reason = self.ffi.new("int32_t *")
        cast = lambda t, a: self.ffi.cast(t, self.ffi.from_buffer(a))
        done = int(self.lib.hc_emu_track_cam(self.emu, int(n_chunks), int(chunk), cast("double *", tb), tb.size, int(k0),
                                             float(divergence_m), cast("double *", e), cast("double *", scale),
                                             cast("uint32_t *", ctl), cast("uint32_t *", faults), reason))
        return {"e_m": e[:done * int(chunk)], "scale": scale[:done], "controller": ctl[:done].astype(int),
                "faults": faults[:min(done + 1, int(n_chunks))], "chunks": done, "reason": int(reason[0])}

    def set_supply_scale(self, scale: float) -> None:
        self.lib.hc_emu_set_supply_scale(self.emu, float(scale))

    def rig_out(self) -> dict:
        o = self.lib.hc_emu_status_get(self.emu).out
        return {k: getattr(o, k) for k, _ in self.ffi.typeof("hc_rig_out").fields}

    def saturation(self) -> dict:
        """Share of the ticks since reset with the rig saturated (sim.verdicts.saturation_shares)."""
        from sim.verdicts import saturation_shares
        return saturation_shares(self.lib.hc_emu_rig(self.emu).sat)

    @property
    def ticks(self) -> int:
        return int(self.lib.hc_emu_status_get(self.emu).ticks)


# --- the suite as firmware ----------------------------------------------------------------------
def _suite_for_n(suite: dict, n: int) -> dict:
    """The suite with every controller's plug-ins made for N samples a revolution, exactly as the
    Python reference and `generate` get them (generator.design.plugins.plugins_for_n)."""
    from generator.design.plugins import plugins_for_n
    ctrls = {name: {**entry, "plugins": plugins_for_n(entry, n)} for name, entry in suite["controllers"].items()}
    return {**suite, "controllers": ctrls}


def controller_names(suite: dict, requested=None) -> list[str]:
    """The order of controllers in the emulator's firmware (index = set_controller argument):
    generator.codegen.fwmodel.controller_order, the rule `generate` follows."""
    from generator.codegen.fwmodel import controller_order
    return controller_order(suite["controllers"], requested)


def firmware_model(suite: dict, table_m: np.ndarray, names=None, validation: dict | None = None) -> dict:
    """validation: `hydracam validate` results, for the automatic selection table (None: all eligible)."""
    from generator.codegen.fwmodel import build_firmware_model
    n = int(np.asarray(table_m).size)
    suite_n = _suite_for_n(suite, n)
    return build_firmware_model(suite_n, controller_names(suite, names), table_m,
                                suite_hash=str(suite.get("content_hash", "unhashed")), validation=validation)


def _cam_table(cam_profile_m, rpm: float) -> np.ndarray:
    from generator.core.cam import CamReference
    return np.array(CamReference(cam_profile_m, rpm=rpm).samples)


def case_library(suite: dict, cam_profile_m, rpm: float, rig_params, scale: float = 1.0,
                 realtime: bool = False, names=None, supervision: str = "reference",
                 target: str = "host") -> tuple[Path, dict]:
    """(library path, firmware model) for this suite, cam, scale and rig sensor (cached build of
    `target`: "host" double, or "generic-f32", the float32 build a Cortex-M4F runs bit for bit).

    The batch scale is a build constant, not a set_cam_scale command: the command carries a
    float32, and 0.1 as float32 differs from the reference's 0.1 by 1.5e-8, enough for the
    quantised, learning loop to drift apart in the run-to-run (std) metrics."""
    table = _cam_table(cam_profile_m, rpm)
    model = firmware_model(suite, table, names)
    res = rig_params.values["encoder_resolution"]
    cfg = (realtime_config(res, table.size, scale) if realtime
           else batch_config_supervised(res, table.size, scale, supervision))
    return build_library(model, cfg, target=target), model


def configure(emu: Emulator, index: int, plugins, seq0: int = 1):
    """Send controller and plug-in commands (before the first tick); raise if any is rejected.

    The board acknowledges a command once its tick has applied it, so the ACKs of a valid
    configuration come after the first tick: call the returned check() then."""
    from generator.core import wire as pr
    frames = (pr.encode_set_controller(seq0, index)
              + pr.encode_set_plugins(seq0 + 1, "rc" in plugins, "ff" in plugins))
    emu.command(frames)
    early = [f.values for f in pr.FrameDecoder().feed(emu.read_tx()) if f.name == "ack"]

    ack_id = pr.BY_NAME["ack"].id

    def check() -> None:
        # only the ACK frames are decoded (COBS code, version, msg id): a run's first chunk of
        # telemetry can be thousands of frames
        tx = emu.read_tx().split(b"\x00")
        frames = b"".join(b"\x00" + r + b"\x00" for r in tx if len(r) > 3 and r[0] > 2 and r[2] == ack_id)
        acks = early + [f.values for f in pr.FrameDecoder().feed(frames) if f.name == "ack"]
        if len(acks) != 2 or any(a["result"] != pr.RESULT["ACCEPTED"] for a in acks):
            raise InputError(f"the emulated board rejected the run's configuration: {acks}")
    if early:
        check()
    return check


def firmware_case_plugins(suite: dict, case, also: str = "", after: str = "") -> tuple:
    """The plug-ins of a case the generated firmware runs (emulator or PIL); an InputError if its
    controller is not in the suite (`also` inside the list of names, `after` behind it) or its
    plug-ins are not valid."""
    from generator.reference.controllers import PLUGIN_NAMES
    if case.controller not in suite["controllers"]:
        raise InputError(f"controller {case.controller!r} not in the suite "
                         f"(has {', '.join(controller_names(suite))}{also}){after}")
    plugins = tuple(case.plugins)
    if "fb" not in plugins or any(p not in PLUGIN_NAMES for p in plugins):
        raise InputError(f"plug-ins must be drawn from {','.join(PLUGIN_NAMES)} and include fb, got {plugins}")
    return plugins


def run_case_c(suite: dict, case, rig_params=None, cam_profile_m=None,
               supervision: str = "reference", target: str = "host") -> dict:
    """sim.experiments.tracking.run_case, with the generated firmware in C instead of the Python controller.

    Returns the same {"metrics", "unstable", "reason", "error_m"} plus "engine" ("c", or
    "python" for the baseline RC0, which the firmware does not carry), the run's simulated
    and wall-clock seconds ("sim_s", "wall_s") and "fault": the firmware fault that latched
    first ('' if none; a latched fault ends the run, reason "fault: NAME").  supervision
    "board" keeps the board's fault thresholds (batch_config_supervised).  target "generic-f32"
    runs the float32 build (what the M4F computes, bit for bit) instead of the double host build."""
    from generator.core.cam import CamReference
    from generator.core.metrics import PAPER_CYCLES, tracking_metrics

    from sim.rigparams import load_rig
    from sim.steady import error_size, settle_and_record
    from generator.reference.controllers import BASELINE
    from sim.experiments.tracking import case_prediction, run_case
    from sim.verdicts import is_failed

    if case.controller == BASELINE:
        t0 = time.perf_counter()
        out = run_case(suite, case, rig_params, cam_profile_m)
        return {**out, "engine": "python", "sim_s": None, "wall_s": time.perf_counter() - t0}
    plugins = firmware_case_plugins(suite, case, also=f", and {BASELINE}")
    params = rig_params or load_rig()
    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    lib, model = case_library(suite, cam_profile_m, case.rpm, params, case.scale,
                              supervision=supervision, target=target)
    emu = Emulator(lib, params, seed=case.seed, n_per_rev=ref.n)
    check_config = configure(emu, emu.controller_names().index(case.controller), plugins)

    n = ref.n
    cycle = np.asarray(ref.samples, float)
    state = {"k": 0}

    def run(k_cycles: int):
        m = k_cycles * n
        r_next = cycle[(state["k"] + 1 + np.arange(m)) % n]
        rec = emu.track(r_next)
        if state["k"] == 0:
            check_config()
        state["k"] += rec["ticks"]
        why = ""
        first = emu.sig.first_fault
        if first:
            why = f"fault: {fault_name(first)}"
        elif rec["reason"]:
            why = f"diverged at t = {(state['k'] - 1) * emu.dt:.3f} s ({REASONS[rec['reason']]})"
        return rec["r_m"] - rec["y_m"], why

    t0 = time.perf_counter()
    n_rec = max(PAPER_CYCLES, int(getattr(case, "long_cycles", 0)))
    predicted = case_prediction(suite, case, cycle)
    st = settle_and_record(run, n, case.settle_cycles, n_rec, dt=emu.dt, predicted=predicted)
    wall = time.perf_counter() - t0
    out = {"engine": "c", "sim_s": state["k"] * emu.dt, "wall_s": wall,
           "failed": is_failed(st.reason), "size": error_size(st.error_m, n),
           "predicted_rms_um": predicted[0] * 1e6,
           "settle_cycles": st.settle_cycles, "steady": st.steady,
           "fault": fault_name(emu.sig.first_fault),
           "saturation": emu.saturation()}
    if st.reason:
        # a failed run (bounded, error far beyond eq. 21) is complete: its figures are kept
        m = (tracking_metrics(st.error_m[-n_rec * n:][:PAPER_CYCLES * n], n, PAPER_CYCLES)
             if out["failed"] else {})
        return {"metrics": m, "unstable": True, "error_m": None, "reason": st.reason, **out}
    recorded = st.error_m[-n_rec * n:]
    first = recorded[:PAPER_CYCLES * n]                  # the paper's five, right after steady state
    if n_rec > PAPER_CYCLES:
        from generator.core.metrics_long import long_metrics
        out["long"] = long_metrics(recorded, n)
    return {"metrics": tracking_metrics(first, n, PAPER_CYCLES), "unstable": False, "reason": "",
            "error_m": first, **out}


# --- any master motion ---------------------------------------------------------------------------
DENSE_TABLE_N = 2048
"""Cam table points when the master does not turn one table point a tick (a speed whose revolution
is not a whole number of ticks, or a speed that changes): the firmware interpolates the table by
a Catmull-Rom cubic (hc_ctrl.c cam_at); linearly, 2048 points kept it within 0.3 um of the
band-limited lobe at full scale (h^2 / 8 max|x''| with h = 2 pi / 2048, x'' = 0.25 m/rad^2), a
ripple of the table's pitch that cost 550 r/min 0.8 um RMS (docs/camming.md)."""


def master_model(suite: dict, cam_profile_m, master, rig_params, scale: float = 1.0, names=None,
                 supervision: str = "reference", interp: int | None = None,
                 alt_profiles_m=()) -> tuple[dict, dict, np.ndarray]:
    """(firmware model, batch configuration, cam table) for a run with a master profile on the
    dense table (any engine that runs the generated firmware: this emulator, PIL).  alt_profiles_m:
    further cam profiles, resampled the same way, as the board's select_cam tables 1, 2, ..."""
    from generator.codegen.fwmodel import MEMORY_INTERP, build_firmware_model
    from generator.core.cam import fourier_resample, synth_cam
    from generator.core.master import ticks_per_rev
    base = synth_cam(200) if cam_profile_m is None else np.asarray(cam_profile_m, float)
    table = fourier_resample(base, DENSE_TABLE_N)
    n_int = int(round(ticks_per_rev(master.rpm0)))
    model = build_firmware_model(_suite_for_n(suite, n_int), controller_names(suite, names), table,
                                 suite_hash=str(suite.get("content_hash", "unhashed")), n_per_rev=n_int,
                                 interp=MEMORY_INTERP if interp is None else int(interp),
                                 cam_alt_m=[fourier_resample(np.asarray(a, float), DENSE_TABLE_N)
                                            for a in alt_profiles_m])
    cfg = batch_config_supervised(rig_params.values["encoder_resolution"], table.size, scale, supervision)
    return model, cfg, table


def master_library(suite: dict, cam_profile_m, master, rig_params, scale: float = 1.0, names=None,
                   supervision: str = "reference", interp: int | None = None, target: str = "host",
                   alt_profiles_m=()):
    """(library, model, table) for a run with this master profile (generator.core.master): the
    per-speed table of case_library when the master is a constant whose revolution is a whole
    number of ticks (one table point a tick, as the paper's runs), else the dense table."""
    from generator.core.master import ticks_per_rev
    n_nom = ticks_per_rev(master.rpm0)
    if master.is_constant and abs(n_nom - round(n_nom)) < 1e-9 and interp is None and not len(alt_profiles_m):
        lib, model = case_library(suite, cam_profile_m, master.rpm0, rig_params, scale, names=names,
                                  supervision=supervision, target=target)
        return lib, model, np.asarray(model["cam"]["table_m"])
    model, cfg, table = master_model(suite, cam_profile_m, master, rig_params, scale, names, supervision, interp,
                                     alt_profiles_m)
    return build_library(model, cfg, target=target), model, table


def angle_cycles(error_m: np.ndarray, rev: np.ndarray, r0: int, r1: int, m: int) -> np.ndarray:
    """The error on m angle points a revolution for revolutions r0 .. r1 - 1 (linear in time
    between ticks; rev is the master angle at each tick, revolutions, ascending)."""
    grid = (np.arange(r0 * m, r1 * m) + 0.0) / m
    return np.interp(grid, rev, error_m)


def run_to_revolution(run, k_revs: int) -> tuple[np.ndarray, str]:
    """Run a master-driven run (MasterRun, or its Python twin sim.experiments.tracking.PyMasterRun:
    .k ticks done, .master, .revs_done, .run_ticks, .err, .rev_k, .m) until the master passes
    revolution revs_done + k_revs, plus a tick to interpolate; the error on m angle points a
    revolution of those revolutions, and the reason when the run stopped early."""
    from generator.core.timebase import TICK_S
    target = run.revs_done + int(k_revs)
    lo, hi = run.k, run.k + 64
    while run.master.rev(hi * TICK_S) < target:        # first tick at or past the target angle
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if run.master.rev(mid * TICK_S) < target else (lo, mid)
    _, why = run.run_ticks(hi + 1 - run.k)
    if why:
        return np.zeros(0), why
    out = angle_cycles(np.concatenate(run.err), np.concatenate(run.rev_k), run.revs_done, target, run.m)
    run.revs_done = target
    return out, ""


class MasterRun:
    """One emulated board + rig tracking the cam while the master follows `master`; run_revs(k)
    runs until the master has turned k more revolutions and returns the error on m points a
    revolution (angle_cycles).  Every tick's error and angle are kept (err, rev)."""

    def __init__(self, suite: dict, case, master, rig_params=None, cam_profile_m=None,
                 supervision: str = "reference", interp: int | None = None, m_per_rev: int | None = None,
                 target: str = "host", alt_profiles_m=()):
        from generator.core.master import ticks_per_rev

        from sim.rigparams import load_rig
        self.params = rig_params or load_rig()
        plugins = firmware_case_plugins(suite, case)
        self.master = master
        lib, self.model, self.table = master_library(suite, cam_profile_m, master, self.params, case.scale,
                                                     supervision=supervision, interp=interp, target=target,
                                                     alt_profiles_m=alt_profiles_m)
        self.cpr = MASTER_COUNTS_PER_TICK * self.table.size
        self.emu = Emulator(lib, self.params, seed=case.seed, n_per_rev=self.table.size)
        self._check = configure(self.emu, self.emu.controller_names().index(case.controller), plugins)
        self.scale = float(case.scale)
        self.m = int(m_per_rev or round(ticks_per_rev(master.rpm0)))
        self.k = 0
        self.revs_done = 0
        self.err: list[np.ndarray] = []
        self.rev_k: list[np.ndarray] = []
        self.reason = ""

    def _ref(self, rev: np.ndarray) -> np.ndarray:
        t = self.table
        x = np.mod(rev, 1.0) * t.size
        i = np.floor(x).astype(int) % t.size
        return self.scale * (t[i] + (x - np.floor(x)) * (t[(i + 1) % t.size] - t[i]))

    def run_ticks(self, n: int) -> tuple[np.ndarray, str]:
        from generator.core.timebase import TICK_S
        k = self.k + np.arange(n)
        counts = np.ascontiguousarray(self.master.counts(self.k, n, self.cpr))
        rev = self.master.rev(k * TICK_S)
        r_next = self._ref(self.master.rev((k + 1) * TICK_S))
        rec = self.emu.track(r_next, master=counts)
        if self.k == 0:
            self._check()
        done = rec["ticks"]
        self.k += done
        e = rec["r_m"] - rec["y_m"]
        self.err.append(e)
        self.rev_k.append(rev[:done])
        why = ""
        first = self.emu.sig.first_fault
        if first:
            why = f"fault: {fault_name(first)}"
        elif rec["reason"]:
            why = f"diverged at t = {(self.k - 1) * self.emu.dt:.3f} s ({REASONS[rec['reason']]})"
        self.reason = why
        return e, why

    def run_revs(self, k_revs: int) -> tuple[np.ndarray, str]:
        """Run until the master passes revolution revs_done + k_revs (plus a tick to interpolate)."""
        return run_to_revolution(self, k_revs)

    def error_and_angle(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.err), np.concatenate(self.rev_k)


def run_master_case_c(suite: dict, case, master, rig_params=None, cam_profile_m=None,
                      supervision: str = "reference", interp: int | None = None, target: str = "host") -> dict:
    """run_case_c with the master following `master` (generator.core.master.MasterProfile): until
    steady state (sim.steady, on revolutions of the master), then the paper's five revolutions
    (or case.long_cycles), the metrics on the error at m = round(N) angle points a revolution.
    A constant speed with a whole number of ticks a revolution is run_case_c itself.  target:
    "host" (double) or "generic-f32", the float32 build the Cortex-M4F runs (engine c-f32)."""
    from generator.core.master import ticks_per_rev
    from generator.core.metrics import PAPER_CYCLES, tracking_metrics

    from sim.steady import settle_and_record
    n_nom = ticks_per_rev(master.rpm0)
    if master.is_constant and abs(n_nom - round(n_nom)) < 1e-9 and interp is None:
        from dataclasses import replace
        return run_case_c(suite, replace(case, rpm=master.rpm0), rig_params, cam_profile_m, supervision,
                          target=target)
    t0 = time.perf_counter()
    run = MasterRun(suite, case, master, rig_params, cam_profile_m, supervision, interp, target=target)
    n_rec = max(PAPER_CYCLES, int(getattr(case, "long_cycles", 0)))
    st = settle_and_record(run.run_revs, run.m, case.settle_cycles, n_rec)
    out = {"engine": "c", "sim_s": run.k * run.emu.dt, "wall_s": time.perf_counter() - t0,
           "settle_cycles": st.settle_cycles, "steady": st.steady,
           "fault": fault_name(run.emu.sig.first_fault), "saturation": run.emu.saturation(),
           "m_per_rev": run.m}
    if st.reason:
        return {"metrics": {}, "unstable": True, "error_m": None, "reason": st.reason, **out}
    recorded = st.error_m[-n_rec * run.m:]
    first = recorded[:PAPER_CYCLES * run.m]
    if n_rec > PAPER_CYCLES:
        from generator.core.metrics_long import long_metrics
        out["long"] = long_metrics(recorded, run.m)
    return {"metrics": tracking_metrics(first, run.m, PAPER_CYCLES), "unstable": False, "reason": "",
            "error_m": first, **out}

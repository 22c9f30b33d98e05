"""Render the firmware model into a C99 tree per target (one file per template, deterministic).

Why here and not in the templates: targets, configuration defaults, number printing and the
derived sizes are Python decisions; the templates only place them.  Rendering is deterministic
(no timestamps; the suite hash and generator version in every banner).

Building and measuring a tree is codegen/toolchain.py, loading its host library
codegen/hostlib.py; their public names are re-exported here (`render.HostFirmware`, ...) for the
callers that knew them here.
"""
from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import jinja2

from generator.core.errors import InputError
from generator.core import wire as protocol

from . import fwmodel, selection
from .hostlib import SIM_COLUMNS, HostFirmware  # noqa: F401  (re-exported: one implementation)
from .toolchain import (WARN, FirmwareBuildError, arm_size, build_host_library,  # noqa: F401
                        callgrind_instructions, compile_shared)

TEMPLATE_DIR = Path(__file__).resolve().parents[2] / "firmware_templates"
# the firmware core by execution context: hc_ctrl.c the control tick, hc_safety.c its safety
# supervision, hc_link.c the background link; hc_shared.h what they share, hc_ring.h the SPSC ring
CORE_C = ["hc_ctrl.c", "hc_safety.c", "hc_link.c", "hc_dsp.c", "hc_data.c", "hc_proto.c", "hc_select.c"]
COMMON = ["hc_types.h", "hc_config.h", "hc_dsp.h", "hc_dsp.c", "hc_data.h", "hc_data.c", "hc_proto.h",
          "hc_proto.c", "hc_hal.h", "hc_ctrl.h", "hc_instance.h", "hc_ring.h", "hc_shared.h", "hc_ctrl.c", "hc_safety.c",
          "hc_link.c", "hc_select.h", "hc_select.c", "Makefile", "README.md"]

# sim targets also carry the fault-injection hook (hc_sim_poison), the fuzz target and a
# closed-loop self test for the sanitizers (make fuzz / make sanitize)
SIM_EXTRA = ["hc_hal_sim.c", "hc_fuzz.c", "hc_selftest.c"]
TARGETS = {
    "host": {"name": "host", "real": "double", "cc": "gcc", "opt": "-O2", "arch_flags": "",
             "sample_ring": 1 << 16, "tx_ring": 1 << 22, "test_hooks": 1, "files": COMMON + SIM_EXTRA},
    "generic-f32": {"name": "generic-f32", "real": "float", "cc": "cc", "opt": "-O2", "arch_flags": "",
                    "sample_ring": 64, "tx_ring": 2048, "test_hooks": 1, "files": COMMON + SIM_EXTRA},
    "cortex-m4f": {"name": "cortex-m4f", "real": "float", "cc": "arm-none-eabi-gcc", "opt": "-O2",
                   "arch_flags": "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard",
                   "size_tool": "arm-none-eabi-size", "core_hz": 168_000_000, "flash_kb": 1024,
                   "ram_kb": 128, "sample_ring": 64, "tx_ring": 2048, "test_hooks": 0,
                   "board_c": ["hc_hal_board.c", "main_cm4.c", "startup_cm4.c"], "ldscript": "link_cm4.ld",
                   "files": COMMON + ["hc_hal_board.c", "main_cm4.c", "startup_cm4.c", "link_cm4.ld"]},
    # the same core on QEMU's mps2-an386 (Cortex-M4 with FPU, 25 MHz SYSCLK, CMSDK UARTs): PIL and
    # free-running images for `hydracam pil` (README "Processor-in-the-loop"); only the board files differ
    "cortex-m4f-qemu": {"name": "cortex-m4f-qemu", "real": "float", "cc": "arm-none-eabi-gcc", "opt": "-O2",
                        "arch_flags": "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard",
                        "size_tool": "arm-none-eabi-size", "core_hz": 25_000_000, "flash_kb": 4096,
                        "ram_kb": 4096, "sample_ring": 64, "tx_ring": 2048, "test_hooks": 0,
                        "board_c": ["hc_hal_qemu.c", "main_qemu.c", "startup_qemu.c"], "ldscript": "link_qemu.ld",
                        "files": COMMON + ["hc_qemu.h", "hc_hal_qemu.c", "main_qemu.c", "startup_qemu.c",
                                           "link_qemu.ld"]},
}

# Board-level constants (not in the suite): sensors, bumpless transfer, stop, faults, telemetry.
DEFAULT_CONFIG = {
    "encoder_m_per_count": 0.6e-6,
    "master_cpr": 12800,            # 3200-line encoder x4; 600 r/min -> 64 counts a tick
    "init_scale": 1.0,
    "scale_rate_per_s": 0.5,
    "rebase_tau_s": 0.02,
    "fade_ticks": 200,
    "rc_transfer_default": 1,       # keep the repetitive memory on a switch (0 resets it); measured on the rig: tests/test_firmware_switch_rig.py
    "switch_warmup_ticks": 800,     # shadow run of the incoming K_fb before it takes over (4 revolutions: the
                                    # first for its start from zero, then switch_record_revs recorded)
    "switch_record_revs": 3,        # the periodic offset: the mean of the warm-up's last 3 revolutions (one
                                    # replayed the LVDT noise and pump ripple of that revolution: issue 30,
                                    # docs/operator.md section 8)
    "switch_record_wait": 1,        # 1: the record goes on (exponential, weight 1/3) while the switch waits for the window;
                                    # 0: it stops at the warm-up's end (equal weights: no share of one revolution's
                                    # pump ripple replayed; measured, not better overall: docs/operator.md section 11)
    "switch_shadow_rc": 2,          # R > 0: an incoming controller whose memory is reset at the handover learns its own
                                    # memory in shadow over the warm-up's last R revolutions (a second buffer, hc_t.sw.rc_sh):
                                    # one step at k_relearn on their mean error; 0: off (the reset memory starts empty).
                                    # Measured: docs/operator.md section 10
    "switch_shadow_skip": 1,        # 1: after an adopted shadow the memory learns nothing for a revolution (section 10);
                                    # 0: it learns from the handover on (section 11)
    "switch_shadow_kfb": 0,         # 1: the incoming K_fb's shadow state also carries the shadow memory's output (no
                                    # zero-state response to it at the handover; measured, no verdict changed: section 11)
    "switch_window": 1,             # 1: a warmed-up switch hands over only where the cam is quiet (handover_window);
                                    # 0: as soon as the warm-up ends (issue 30, docs/operator.md section 7)
    "switch_window_accel": 0.01,    # quiet: |r''| at most this fraction of the cam's peak |r''| ...
    "safe_pos_m": 0.0,
    "stop_rate_m_s": 0.005,
    "max_enc_step_counts": None,    # None: derived, (v_max T + margin) / count (2667 by default)
    "max_tracking_error_m": 0.003,
    "init_decimation": 1,
    # safety supervision (README "Safety supervision"); a time of 0 disables that check
    "end_stop_m": 0.0254,           # mechanical end stops +-25.4 mm (documentation and a check)
    "soft_limit_m": 0.023,          # soft stroke limit on the measured position and the reference
    "v_max_m_s": 3.0,               # fastest real motion (default rig: 2.2 m/s seen, loop unstable): a larger step is a jump
    "enc_jump_margin_m": 1e-4,      # added to v_max T (quantisation, vibration)
    "stuck_ms": 2.0,                # encoder unchanged this long ...
    "stuck_error_m": 0.001,         # ... while v_3m moved more than this over that time: stuck
    "sat_fault_ms": 25.0,           # DAC command saturated this long without a break: fault
    "link_timeout_s": 1.0,          # no valid host frame (command or ping) this long: LINK_LOST
    "auto_select_at_init": 0,       # 1: start in automatic selection (README "Automatic selection")
    "rc_follow_scale": 1,           # a change of cam scale multiplies the repetitive memory and the periodic
                                    # offset by new/old scale (the learned correction of a linear loop is
                                    # proportional to the reference; tests/test_firmware_auto_ramp.py)
    "rc_follow_min_scale": 0.1,     # ... between scales of at least this (below it the LVDT noise, not the
                                    # cam, sets the error: the memory would not scale, README results)
    "master_speed_check": 1,        # 1: a master outside the build's speed range while tracking is the MASTER_SPEED fault
    # the learning-gain schedule (docs/camming.md "The relearn schedule"): the memory learns with
    # k_relearn (the largest robustly stable gain of its Q) for relearn_revs master revolutions after a
    # switch into the controller, and after the master's period moves by more than relearn_speed_rel
    # from the one the memory learned at; k_r (the least predicted steady error) otherwise
    "relearn_revs": 20,             # revolutions at k_relearn after a speed change (ramp 300 -> 600 r/min, seeds 0-2: 10 and 15
                                    # leave more unlearned 15-20 revolutions after it, 25 and 30 more noise; docs/camming.md)
    "relearn_speed_rel": 0.05,      # 5 %: above the +-2 % cutting-load ripple (which stays at k_r), far below a ramp
    "relearn_switch_revs": 0,       # revolutions at k_relearn after an automatic switch into the controller (0: none;
                                    # 20 fixed one auto-ramp switch by 1.2 um but put the seed-2 phase map's A -> E auto
                                    # at 0.8 2.0 um further over, 10 -> 20 of 50 phases: off, docs/camming.md) ...
    "relearn_switch_delay_revs": 0, # ... once this many revolutions have passed (2 lost the auto ramps' gain; docs/camming.md)
    "relearn_manual_switch": 0,     # 1: a manual switch opens the window too (measured: the phase map's A->F and F->A at
                                    # constant scale, rig seed 2, 10 -> 50 of 50 phases over; tests/test_firmware_switch_phases.py)
    # the speed-derivative memory (docs/camming.md "A speed-aware correction"): u_rc = m0(theta) + delta m1(theta),
    # delta = omega / omega_ref - 1 from the master-lag period against its slow mean; m1 learns from the same error
    # with regressor delta normalised by a running mean of delta^2 (so it learns only while the speed moves; at a
    # constant speed delta is exactly 0 and the build is the one without it, bit for bit)
    "rc_speed": 1,                  # 1: the m1 memory (a second memory and stream: 2 HC_RC_SIZE reals of RAM)
    "rc_speed_tau_s": 2.0,          # time constant of omega_ref and of the mean of delta^2: twice the period of the slowest
                                    # ripple asked (1 Hz); measured +-2 % at 1/2/5 Hz: 1 s 5.07/8.81/11.45 um, 2 s 5.36/9.13/8.49
    "rc_speed_dmin": 0.005,         # the mean of delta^2 is floored at dmin^2 (from 0 its growth scaled up what m1 had learned:
                                    # 0.4 mm RMS at 2 Hz); 1 % and 2 % gave 9.57 and 10.16 um at 2 Hz against 9.13 (0.5 %)
    "rc_speed_quad": 1,             # 1: and the quadrature memory m2, u_rc = m0 + delta m1 + q m2, q = delta - its fast mean
                                    # (measured +-2 % at 1/2/5 Hz, seed 0: m1 alone 5.36/9.13/8.49 um, m1 + m2 4.32/4.59/3.88; the
                                    # residual of m1 alone at 2 Hz was 6.9 um in quadrature with delta, 5.0 in phase); 2 more memories
    "rc_speed_tau_q_s": 0.032,      # the fast mean's time constant: 1 / (2 pi 5 Hz), so q leads delta by 79/68/45 deg at 1/2/5 Hz
                                    # (80 ms: 4.52/4.63/8.48 um)
    "rc_speed_qmin": 0.001,         # the mean of q^2 is floored at qmin^2 (as dmin: q is 0.2-0.7 delta at 1-5 Hz)
    "rc_speed_rho": 2.0,            # delta^2 / mean(delta^2) (and q^2 / mean(q^2)) is capped at this (2: a sine's peak); the
                                    # gain of m1 and m2 is then (k_relearn / k_r - 1) / (rho n), n = 1 + rc_speed_quad regressors,
                                    # so k_r (1 + sum of gain x^2 / mean(x^2)) <= k_relearn, the design's robustly stable gain
    "auto_rc_transfer": 0,          # automatic switches reset the repetitive memory (keep: 1.4 mm after E -> D
                                    # on the scale ramp; reset: within the incoming controller's own error),
                                    # measured: tests/test_firmware_auto_ramp.py
}


def _derive_config(cfg: dict, model: dict) -> dict:
    """Check the safety configuration against the model; add the per-tick values the C needs."""
    dt = model["dt"]
    for k in ("end_stop_m", "soft_limit_m", "v_max_m_s", "enc_jump_margin_m", "stuck_ms", "stuck_error_m",
              "sat_fault_ms", "link_timeout_s"):
        v = cfg[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise InputError(f"firmware configuration {k} must be a finite number >= 0, got {v!r}")
    if not 0 < cfg["soft_limit_m"] < cfg["end_stop_m"]:
        raise InputError(f"soft_limit_m {cfg['soft_limit_m']} must lie inside the end stops "
                         f"+-{cfg['end_stop_m']} m")
    if abs(cfg["safe_pos_m"]) >= cfg["soft_limit_m"]:
        raise InputError(f"safe_pos_m {cfg['safe_pos_m']} must lie inside the soft limits +-{cfg['soft_limit_m']} m")
    peak = max(abs(x) for t in [model["cam"]["table_m"], *model["cam"].get("alt_m", [])] for x in t) \
        * max(1.0, cfg["init_scale"])
    if peak >= cfg["soft_limit_m"]:
        raise InputError(f"cam table reaches {peak:.6g} m, beyond the soft limits +-{cfg['soft_limit_m']} m")
    for key in ("relearn_revs", "relearn_switch_revs", "relearn_switch_delay_revs"):
        if not (isinstance(cfg[key], int) and 0 <= cfg[key] <= 1000):
            raise InputError(f"{key} {cfg[key]!r}: give a whole number of revolutions, 0-1000")
    if not (isinstance(cfg["switch_shadow_rc"], int) and not isinstance(cfg["switch_shadow_rc"], bool)
            and 0 <= cfg["switch_shadow_rc"] <= 8):
        raise InputError(f"switch_shadow_rc {cfg['switch_shadow_rc']!r}: give a whole number of revolutions, 0 (off) to 8")
    for key in ("switch_record_wait", "switch_shadow_skip", "switch_shadow_kfb", "rc_speed", "rc_speed_quad"):
        if cfg[key] not in (0, 1):
            raise InputError(f"{key} {cfg[key]!r}: give 0 or 1")
    # the revolutions of the build's own period that fit the warm-up (a build for a slow master has
    # longer revolutions: at 250 r/min 480 ticks, so one of the 800-tick warm-up's); 0 turns it off.
    # At run time the shadow learns over the last HC_SWITCH_SHADOW_REVS periods in force, or the
    # whole warm-up where they do not fit (a smaller step)
    cfg["switch_shadow_revs"] = min(cfg["switch_shadow_rc"], int(cfg["switch_warmup_ticks"]) // _sizes(model)["rc_n"])
    if cfg["rc_speed_quad"] and not cfg["rc_speed"]:
        raise InputError("rc_speed_quad 1 needs rc_speed 1")
    for key in ("rc_speed_tau_s", "rc_speed_rho", "rc_speed_dmin", "rc_speed_tau_q_s", "rc_speed_qmin"):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputError(f"firmware configuration {key} must be a finite number > 0, got {v!r}")
    cfg["rc_speed_alpha"] = min(1.0, dt / float(cfg["rc_speed_tau_s"]))
    cfg["rc_speed_alpha_q"] = min(1.0, dt / float(cfg["rc_speed_tau_q_s"]))
    if not 0 < cfg["relearn_speed_rel"] < 1:
        raise InputError(f"relearn_speed_rel {cfg['relearn_speed_rel']!r}: give a fraction of the period, 0-1")
    if cfg["max_enc_step_counts"] is None:
        cfg["max_enc_step_counts"] = int(math.ceil((cfg["v_max_m_s"] * dt + cfg["enc_jump_margin_m"])
                                                   / cfg["encoder_m_per_count"]))
    cfg["stuck_ticks"] = int(math.ceil(cfg["stuck_ms"] * 1e-3 / dt - 1e-9))
    cfg["sat_fault_ticks"] = int(math.ceil(cfg["sat_fault_ms"] * 1e-3 / dt - 1e-9))
    cfg["link_timeout_ticks"] = int(math.ceil(cfg["link_timeout_s"] / dt - 1e-9))
    return cfg


def _c_literal(x: float, real: str) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise InputError(f"non-finite coefficient {x} cannot be generated")
    s = f"{x:.9g}" if real == "float" else f"{x:.17g}"
    if not re.search(r"[.eEn]", s):
        s += ".0"
    return s + ("F" if real == "float" else "")


def _environment(real: str) -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)), undefined=jinja2.StrictUndefined,
        block_start_string="[%", block_end_string="%]", variable_start_string="[[",
        variable_end_string="]]", comment_start_string="[#", comment_end_string="#]",
        trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True, autoescape=False)
    env.filters["lit"] = lambda x: _c_literal(x, real)
    env.filters["f32lit"] = lambda x: _c_literal(x, "float")
    env.filters["cname"] = lambda s: re.sub(r"\b([a-z_]+)\b", lambda m: "HC_" + m.group(1).upper(), s).replace(" 1", " 1u")
    return env


def handover_window(table_m, margin: int, accel_frac: float, entry: int | None = None) -> list[int]:
    """Per cam-table index: 1 where a switch may hand over.  The incoming controller takes over the
    outgoing's command and the plant's state, so the outgoing's error there carries over (docs/operator.md
    section 7): the handover is allowed only where the reference's acceleration |r''| (second difference of
    the periodic table) stays at most accel_frac of its peak over `margin` indices before and after (the
    outgoing's error decays and the transfer offset runs out there).  Derived from the cam alone: any cam
    gets its own window; where no index has that margin (a cam with no dwell) the margin shrinks until one has.
    entry: keep only each window's first `entry` indices (the most quiet time ahead of the handover: measured,
    docs/operator.md section 7, a handover 19 indices into the window was 0.1-1 um over where its first index
    was within); it must cover the indices one tick advances at the fastest master speed."""
    n = len(table_m)
    r = [float(x) for x in table_m]
    acc = [abs(r[(i + 1) % n] - 2.0 * r[i] + r[i - 1]) for i in range(n)]
    peak = max(acc)
    if n < 3 or peak <= 0.0:
        return [1] * n
    quiet = [a <= accel_frac * peak for a in acc]
    for m in range(min(margin, n // 2), -1, -1):
        ok = [int(all(quiet[(i + j) % n] for j in range(-m, m + 1))) for i in range(n)]
        if any(ok):
            if entry is None or all(ok):
                return ok
            return [int(ok[i] and any(not ok[(i - j) % n] for j in range(1, entry + 1))) for i in range(n)]
    return [int(a == min(acc)) for a in acc]


def handover_flags(model: dict, config: dict | None = None, table: int = 0) -> list[int]:
    """The build's hc_handover_ok row of one cam table (0: the cam, 1...: select_cam's alternatives):
    handover_window on that table, the margin the transfer's length (rebase_tau_s) in table indices at
    the design's speed (rc period N ticks a revolution), each window's first indices as many as a tick
    advances at the top master speed."""
    cfg = {**DEFAULT_CONFIG, **(config or {})}
    n = int(model["cam"]["n"])
    if not cfg["switch_window"]:
        return [1] * n
    tables = [model["cam"]["table_m"], *model["cam"].get("alt_m", [])]
    margin = int(math.ceil(cfg["rebase_tau_s"] / model["dt"] * n / _sizes(model)["rc_n"]))
    entry = int(math.ceil(n / master_block(model)["lag_min"]))
    return handover_window(tables[table], margin, cfg["switch_window_accel"], entry)


def _crc_entry(i: int) -> int:
    crc = i << 8
    for _ in range(8):
        crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


LAG_DEADBAND_TICKS = 0.01   # 6x the count quantisation's jitter at 540 r/min (1/590 tick); see hc_ctrl.c master_lag


def master_block(model: dict) -> dict:
    """The master-lag block's constants: the speed range's periods (with 0.1 % for the count
    quantisation: the fault bounds), its history and interpolator (a model without a master
    record: the project's speed range)."""
    from generator.core.master import SPEED_RANGE_RPM, ticks_per_rev
    m = model.get("master") or {"rpm_min": SPEED_RANGE_RPM[0], "rpm_max": SPEED_RANGE_RPM[1], "interp": 4}
    lag_min = ticks_per_rev(m["rpm_max"]) * (1 - 1e-3)
    lag_max = ticks_per_rev(m["rpm_min"]) * (1 + 1e-3)
    return {"rpm_min": float(m["rpm_min"]), "rpm_max": float(m["rpm_max"]), "interp": int(m.get("interp", 4)),
            "lag_min": lag_min, "lag_max": lag_max, "hist": int(math.ceil(lag_max)) + 2,
            "deadband": LAG_DEADBAND_TICKS,
            # ticks inside the dead band before the period steps once onto the estimate's mean over
            # them: a revolution at the slowest speed of the range, so the mean covers a whole
            # revolution of the count quantisation's pattern at any speed in range (master_lag)
            "settle": int(math.ceil(lag_max))}


def _sizes(model: dict) -> dict:
    cs = model["controllers"]
    ns = {c["rc"]["n"] for c in cs}
    if len(ns) != 1:
        raise InputError(f"all controllers must share the repetitive period N, got {sorted(ns)}")
    mb = master_block(model)

    def rc_size(rc) -> int:        # the longest period of the speed range, its tail, the interpolator's 2 + 1
        tail = max(len(rc["g_taps"]) - 1 - rc["g_lead"], len(rc["q_taps"]) - 1 - rc["q_lead"], 0)
        return max(rc["size"], int(math.ceil(mb["lag_max"])) + tail + 3, len(rc["g_taps"]))
    return {"max_stages": max(len(c["sos"]) for c in cs), "rc_n": ns.pop(),
            "rc_size": max(rc_size(c["rc"]) for c in cs), "rc_full": max(c["rc"]["size"] for c in cs),
            "rc_ysize": max(rc_size(c["rc"]) for c in cs) if any(c["rc"].get("sec") for c in cs) else 1,
            "p_max": max(c["ff"]["p"] for c in cs),
            "hist_max": max(1, max(c["ff"]["hist_len"] for c in cs)),
            "uhist_max": max(1, max(len(c["ff"]["b_a"]) - 1 for c in cs)),
            "bp_max": max(1, max(2 * len(c["rc"].get("sec", [])) for c in cs))}


def _banner(model: dict, target: str, comment: tuple[str, str]) -> str:
    a, b = comment
    lines = [f"DO NOT EDIT: generated by hydracam firmware generator {model['generator_version']}",
             f"suite {model['suite_hash']}, target {target}; regenerate with `hydracam generate`."]
    if b:
        return f"{a} " + "\n * ".join(lines) + f" {b}"
    return "\n".join(f"{a} {ln}" for ln in lines)


def render(model: dict, target: str, out_dir, config: dict | None = None) -> list[Path]:
    """Write the tree for `target` into out_dir; returns the files written."""
    if target not in TARGETS:
        raise InputError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}")
    fwmodel.record(model)                 # schema check: a misspelt or missing key fails here
    cfg = dict(DEFAULT_CONFIG)
    unknown = set(config or {}) - set(cfg)
    if unknown:
        raise InputError(f"unknown firmware configuration keys: {', '.join(sorted(unknown))}")
    cfg.update(config or {})
    cfg["rebase_decay"] = math.exp(-model["dt"] / cfg["rebase_tau_s"])
    cfg["rebase_ticks"] = int(round(5 * cfg["rebase_tau_s"] / model["dt"]))
    _derive_config(cfg, model)
    cfg["handover_ok"] = handover_flags(model, cfg)
    cfg["handover_ok_tables"] = [handover_flags(model, cfg, k) for k in range(1 + len(model["cam"].get("alt_m", [])))]
    mb = master_block(model)
    cfg["switch_window_max_wait"] = int(math.ceil(mb["lag_max"])) + 1     # a revolution at the slowest speed
    if model.get("selection") is None:
        raise InputError("firmware model has no selection table (made by an older generator): build it again")
    tgt = TARGETS[target]
    ctx = {
        "selection_rows": selection.describe(model["selection"]),
        "model": {**model, "master": master_block(model)}, "target": tgt, "cfg": cfg, "sizes": _sizes(model), "proto": protocol.c_model(),
        "pil": protocol.pil_c_model(),
        "crc_table": [_crc_entry(i) for i in range(256)],
        "proto_tlm_batch": protocol.BY_NAME["telemetry"].max_records,
        "suite_hash32": int(model["suite_hash"][:8], 16) if re.fullmatch(r"[0-9a-f]{8,}", model["suite_hash"]) else 0,
        "banner_c": _banner(model, target, ("/*", "*/")),
        "banner_make": _banner(model, target, ("#", "")),
        "banner_md": _banner(model, target, ("<!--", "-->")),
        "core_c": CORE_C, "warn": WARN,
    }
    env = _environment(tgt["real"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in tgt["files"]:
        plain = TEMPLATE_DIR / name
        if plain.exists():              # real C (no Jinja): copied under the banner
            text = ctx["banner_c"] + "\n" + plain.read_text()
        else:
            text = env.get_template(name + ".j2").render(**ctx)
        path = out / name
        path.write_text(text)
        written.append(path)
    return written


def tree_digest(files) -> str:
    h = hashlib.sha256()
    for p in sorted(Path(f) for f in files):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.hexdigest()

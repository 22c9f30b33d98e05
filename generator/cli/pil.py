"""`hydracam pil`: the generated Cortex-M4F firmware on QEMU's mps2-an386 against the rig.

Lock-step (default): one Table III case, the rig on the host and hc_step() on the emulated M4,
one PIL frame each way per sample over the emulated UART1 (sim/boards/pil.py); prints the metrics as
`track` / `emulate --batch` do, the agreement with the host build and the target's instruction
count.  --free: the same image free-running (SysTick) with its telemetry on a pty, for
`hydracam supervise --port PATH`, until Ctrl-C or --duration.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time

from generator.core.errors import InputError

TOLERANCE = 0.02               # issue 18: Table III figures within 2 % of emulate --batch
MEAN_KEYS = ("max_um", "rms_um", "c2c_um")


def register(sub) -> None:
    from .common import add_inputs as _common
    p = sub.add_parser("pil", help="processor-in-the-loop: the Cortex-M4F firmware on QEMU against the rig",
                       description="Build the cortex-m4f-qemu image (the cortex-m4f control code with the "
                                   "mps2-an386 HAL), boot it in qemu-system-arm and run it against the rig "
                                   "model: lock-step (one PIL frame each way per 0.5 ms sample over the "
                                   "emulated UART; Table III metrics, agreement with the host build, "
                                   "instructions per hc_step) or --free (timer-driven, telemetry on a pty "
                                   "for `hydracam supervise --port`).")
    _common(p)
    p.add_argument("--controller", help="lock-step: A-F; --free: the one active at start (default the first)")
    p.add_argument("--scale", type=float, default=1.0, help="cam scale in (0, 1]")
    p.add_argument("--plugins", default="fb,rc,ff", help="fb plus rc and/or ff")
    p.add_argument("--json", action="store_true", help="lock-step: print the results as one JSON object")
    p.add_argument("--no-compare", action="store_true",
                   help="lock-step: skip the host runs (emulate --batch and the replay of the inputs)")
    p.add_argument("--reply-timeout", type=float, default=None,
                   help="lock-step: seconds without an answer before the target is declared dead "
                        "(default 0.5; more on a heavily loaded machine)")
    p.add_argument("--free", action="store_true", help="free-running board on a pty until Ctrl-C")
    p.add_argument("--realtime", action="store_true",
                   help="--free: QEMU's clock is the wall clock (late samples are read twice); default: "
                        "the virtual clock stands still while the host computes each sample")
    p.add_argument("--port", default=None, help="--free: a path for a symlink to QEMU's pty")
    p.add_argument("--controllers", default="all", help="--free: comma-separated names or 'all'")
    p.add_argument("--duration", type=float, default=None, help="--free: stop after this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.boards.pil import missing_tools
    from .common import read_inputs as _inputs
    suite, params, cam = _inputs(args)
    why = missing_tools()
    if why:
        from generator.core.errors import NumericalError
        raise NumericalError(f"processor-in-the-loop needs {why}")
    return _free(args, suite, params, cam) if args.free else _lockstep(args, suite, params, cam)


def _say(msg: str) -> None:
    print(f"pil: {msg}", file=sys.stderr, flush=True)


def _lockstep(args, suite, params, cam) -> int:
    from sim.boards import pil
    from sim.boards.emulator import run_case_c
    from sim.experiments.table3 import METRIC_KEYS

    from .common import tracking_case, unstable_label

    case = tracking_case(args, suite, "--controller is required (lock-step PIL runs one Table III case)")
    from .common import master_profile, whole_ticks
    master = master_profile(args, suite)
    if not whole_ticks(master):
        return _lockstep_master(args, suite, params, cam, case, master)

    def hooks(tgt):
        _say(f"{pil.QEMU} -M {pil.MACHINE} pid {tgt.qemu.pid} booted {tgt.qemu.elf}")

    def progress(sim_s, wall_s):
        _say(f"{sim_s:.1f} s simulated in {wall_s:.1f} s ({sim_s / wall_s:.2f} simulated s / wall s)")

    timeout = pil.REPLY_TIMEOUT_S if args.reply_timeout is None else args.reply_timeout
    if not 0 < timeout <= 60:
        raise InputError(f"--reply-timeout: must be in (0, 60] s, got {timeout:g}")
    res = pil.run_case_pil(suite, case, params, cam, progress=progress, hooks=hooks, timeout_s=timeout)
    speed = res["sim_s"] / res["wall_s"]
    instr = res["step_instructions"]
    out = {"controller": case.controller, "scale": case.scale, "plugins": ",".join(case.plugins),
           "target": pil.TARGET, "machine": pil.MACHINE, "sim_s": round(res["sim_s"], 4),
           "wall_s": round(res["wall_s"], 3), "speed_sim_per_wall": round(speed, 4),
           "samples": res["ticks"], "settle_cycles": res["settle_cycles"],
           "hc_step_instructions_mean": round(float(instr.mean()), 1),
           "hc_step_instructions_max": round(float(instr.max()), 1)}
    if res["unstable"]:
        out.update({"unstable": True, "reason": res["reason"]})
        print(json.dumps(out) if args.json else f"{case.label()} on the target: {unstable_label(res['reason'])}")
        return 1
    m = res["metrics"]
    out.update({k: round(float(m[k]), 4) for k in METRIC_KEYS})
    ok = True
    if not args.no_compare:
        v_host = pil.host_replay(res)
        du = float(abs(v_host - res["v_target"]).max())
        out["max_abs_u_target_minus_host_m"] = du
        same = int((pil.host_replay(res, "generic-f32") == res["v_target"]).sum())
        out["samples_identical_to_generic_f32"] = same
        ref = run_case_c(suite, case, params, cam)
        if ref["unstable"]:
            out["host"] = {"unstable": True, "reason": ref["reason"]}
            ok = False
        else:
            hm = ref["metrics"]
            e_host = pil.host_trace(suite, case, res["ticks"], params, cam)[-res["error_m"].size:]
            bound = pil.agreement_bound(res["error_m"], e_host, len(res["error_m"]) // 5)
            rel = {k: (m[k] - hm[k]) / hm[k] if hm[k] else 0.0 for k in METRIC_KEYS}
            out["host"] = {k: round(float(hm[k]), 4) for k in METRIC_KEYS}
            out["host"]["settle_cycles"] = ref["settle_cycles"]
            out["relative_difference"] = {k: round(float(v), 6) for k, v in rel.items()}
            out["bound_um"] = {k: round(float(v), 6) for k, v in bound.items()}
            out["bound_relative"] = {k: round(float(bound[k] / hm[k]), 6) if hm[k] else 0.0 for k in METRIC_KEYS}
            # the means; the parenthesised spreads of five cycles are reported (README: float32
            # moves them by up to 25 % over seeds 0-5, as a different noise realisation would)
            ok = all(abs(rel[k]) <= TOLERANCE for k in MEAN_KEYS)
            out["within_tolerance"] = ok
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{case.label()} on the target: max {m['max_um']:.1f} ({m['max_std_um']:.1f}) um, "
              f"RMS {m['rms_um']:.2f} ({m['rms_std_um']:.2f}) um, "
              f"cycle-to-cycle {m['c2c_um']:.2f} ({m['c2c_std_um']:.2f}) um")
        print(f"{pil.TARGET} on {pil.QEMU} -M {pil.MACHINE}: {res['sim_s']:.2f} s simulated "
              f"({res['ticks']} samples, {res['settle_cycles']} settling cycles) in {res['wall_s']:.1f} s "
              f"({speed:.2f} simulated s / wall s)")
        print(f"hc_step on the emulated M4: mean {instr.mean():.0f}, max {instr.max():.0f} instructions "
              f"(QEMU -icount; instructions retired, not cycles)")
        if "host" in out and "relative_difference" in out:
            print(f"host build (double) fed the same inputs: max |u_target - u_host| = "
                  f"{out['max_abs_u_target_minus_host_m']:.3g} m; the float32 host build (generic-f32): "
                  f"identical on {out['samples_identical_to_generic_f32']} of {res['ticks']} samples")
            h = out["host"]
            print(f"emulate --batch: max {h['max_um']:.1f} ({h['max_std_um']:.1f}) um, RMS {h['rms_um']:.2f} "
                  f"({h['rms_std_um']:.2f}) um, cycle-to-cycle {h['c2c_um']:.2f} ({h['c2c_std_um']:.2f}) um")
            print("difference (bound): " + ", ".join(
                f"{k} {100 * out['relative_difference'][k]:+.2f} % ({100 * out['bound_relative'][k]:.2f} %)"
                for k in METRIC_KEYS))
            print(f"max, RMS and cycle-to-cycle within {100 * TOLERANCE:.0f} % of emulate --batch: "
                  f"{'yes' if ok else 'NO'}")
        elif "host" in out:
            print(f"emulate --batch: UNSTABLE ({out['host']['reason']})")
    return 0 if ok else 1


def _free(args, suite, params, cam) -> int:
    from sim.boards.pil import FreeRunningBoard
    from .common import board_options, scale as _scale

    if getattr(args, "master", None):
        raise InputError("--master: `pil --free` runs a constant --rpm (lock-step `pil` and `emulate --serve` "
                         "take master profiles)")
    names = board_options(args)
    board = FreeRunningBoard(suite, names, params, cam, args.rpm, _scale(args.scale), args.seed,
                             args.port, args.controller, realtime=args.realtime)
    done = threading.Event()
    previous = {s: signal.signal(s, lambda *_: done.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    try:
        board.start()
        print(f"target {','.join(board.controllers)} free-running in QEMU (pid {board.qemu.pid}) on "
              f"{board.port_path}; supervise with: hydracam supervise --port {board.port_path}; Ctrl-C to stop",
              flush=True)
        while not done.wait(0.2):
            if not board.running:
                break
            if args.duration is not None and time.monotonic() - t0 >= args.duration:
                break
    finally:
        board.stop()
        for s, h in previous.items():
            signal.signal(s, h)
    st = board.stats()
    print(f"stopped after {st['sim_s']:.2f} s simulated ({st['ticks']} ticks) in {time.monotonic() - t0:.1f} s: "
          f"{st['late']} ticks read a late sample, {st['rejected']} rejected, {st['frame_errors']} bad frames",
          flush=True)
    if board.error is not None:
        print(f"hydracam pil: failed: {board.error}", file=sys.stderr)
        return 1
    return 0


def _lockstep_master(args, suite, params, cam, case, master) -> int:
    """Lock-step PIL with a master profile (--master, or an --rpm of no whole number of ticks a
    revolution), against the emulator's generic-f32 build (the target's arithmetic) on the same
    profile: the metrics of both and their relative difference."""
    from sim.boards import pil
    from sim.boards.emulator import MasterRun
    from sim.steady import settle_and_record
    from generator.core.metrics import PAPER_CYCLES, tracking_metrics
    from sim.experiments.table3 import METRIC_KEYS

    timeout = pil.REPLY_TIMEOUT_S if args.reply_timeout is None else args.reply_timeout
    if not 0 < timeout <= 60:
        raise InputError(f"--reply-timeout: must be in (0, 60] s, got {timeout:g}")
    _say(f"master {master.label()}: lock-step on {pil.MACHINE}")
    res = pil.run_master_case_pil(suite, case, master, params, cam, timeout_s=timeout)
    out = {"controller": case.controller, "scale": case.scale, "plugins": ",".join(case.plugins),
           "master": master.label(), "sim_s": round(res["sim_s"], 4), "wall_s": round(res["wall_s"], 3),
           "settle_cycles": res["settle_cycles"]}
    if res["unstable"]:
        out.update({"unstable": True, "reason": res["reason"]})
        print(json.dumps(out) if args.json else f"{case.label()} on the target: {res['reason']}")
        return 1
    out.update({k: round(float(res["metrics"][k]), 4) for k in METRIC_KEYS})
    if not args.no_compare:
        run = MasterRun(suite, case, master, params, cam, target="generic-f32")
        st = settle_and_record(run.run_revs, run.m, res["settle_cycles"], PAPER_CYCLES)
        if st.reason:
            out["host_f32"] = {"unstable": True, "reason": st.reason}
        else:
            hm = tracking_metrics(st.error_m[-PAPER_CYCLES * run.m:], run.m, PAPER_CYCLES)
            out["host_f32"] = {k: round(float(hm[k]), 4) for k in METRIC_KEYS}
            out["rms_rel_diff"] = round(abs(res["metrics"]["rms_um"] - hm["rms_um"]) / hm["rms_um"], 6)
    if args.json:
        print(json.dumps(out))
    else:
        m = res["metrics"]
        print(f"{case.label()} ({master.label()}) on the target: max {m['max_um']:.1f} um, RMS {m['rms_um']:.2f} um"
              + (f"; emulator generic-f32 RMS {out['host_f32'].get('rms_um', float('nan')):.2f} um"
                 if "host_f32" in out else ""))
    return 0

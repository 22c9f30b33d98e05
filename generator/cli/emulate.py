"""`hydracam emulate`: the generated firmware against the rig model, in batch or in real time.

--batch runs one cam-tracking case entirely in C (sim.boards.emulator) and prints the same metrics as
`hydracam track`, so the two engines can be compared line for line; --serve runs the board and
rig paced to the wall clock behind a pty or loopback socket (sim.boards.realtime) until SIGINT/SIGTERM.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading



def register(sub) -> None:
    from sim.boards.realtime import DEFAULT_BAUD
    from .common import add_inputs
    from generator.reference.controllers import BASELINE

    p = sub.add_parser("emulate", help="the generated C firmware against the rig model (batch or real time)",
                       description="Compile the suite's host firmware with the rig model and run it: "
                                   "--batch tracks the cam once, all in C, and prints the Table III metrics "
                                   "(as `track`); --serve runs it in real time at 2 kHz behind a "
                                   "pseudo-terminal or a loopback TCP socket, as a board's UART.")
    add_inputs(p)
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--batch", action="store_true", help="one tracking run, as fast as possible")
    mode.add_argument("--serve", action="store_true", help="real time behind a serial port until Ctrl-C")
    p.add_argument("--controller", help=f"batch: A-F (or {BASELINE}, run by the Python loop); "
                                        "serve: the one active at start (default the first)")
    p.add_argument("--scale", type=float, default=1.0, help="cam scale in (0, 1]")
    p.add_argument("--plugins", default="fb,rc,ff", help="batch: fb plus rc and/or ff")
    p.add_argument("--json", action="store_true", help="batch: print the metrics as one JSON object")
    p.add_argument("--port", default="pty",
                   help="serve: 'pty' (print the path), a path for a symlink to the pty, or "
                        "socket://127.0.0.1:PORT (0 picks a free port)")
    p.add_argument("--controllers", default="all", help="serve: comma-separated names or 'all'")
    p.add_argument("--baud", type=float, default=DEFAULT_BAUD,
                   help="serve: link rate the output is paced to; telemetry is decimated to fit")
    p.add_argument("--duration", type=float, default=None, help="serve: stop after this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .common import read_inputs
    suite, params, cam = read_inputs(args)
    return _batch(args, suite, params, cam) if args.batch else _serve(args, suite, params, cam)


def _batch(args, suite, params, cam) -> int:
    from sim.boards.emulator import run_case_c
    from sim.experiments.table3 import METRIC_KEYS

    from .common import master_profile, tracking_case, unstable_label, warn_cam, warn_saturation, whole_ticks

    case = tracking_case(args, suite, "--batch needs --controller")
    master = master_profile(args, suite)
    from generator.codegen.fwmodel import speed_range
    warn_cam(cam, master.speed_bounds(master.t0_s + master.duration_s + 1.0)[1], case.scale, params,
             rpm_max=speed_range(suite)[1])
    if whole_ticks(master):
        res = run_case_c(suite, case, params, cam)
    else:                                   # a master profile, or a revolution of no whole number of ticks
        from sim.boards.emulator import run_master_case_c
        res = run_master_case_c(suite, case, master, params, cam)
    warn_saturation(res, case.label())
    if res["engine"] == "c":
        speed = (f"{res['engine']} engine: {res['sim_s']:.2f} s simulated in {res['wall_s']:.3f} s "
                 f"({res['sim_s'] / res['wall_s']:.0f}x real time)")
    else:
        speed = f"python engine ({case.controller} is not in the firmware): {res['wall_s']:.2f} s"
    if res["unstable"]:
        print(json.dumps({"unstable": True, "reason": res["reason"], "saturation": res.get("saturation")})
              if args.json else f"{case.label()}: {unstable_label(res['reason'])}")
        print(speed, file=sys.stderr if args.json else sys.stdout)
        return 1
    m = res["metrics"]
    if args.json:
        print(json.dumps({**{k: round(float(m[k]), 4) for k in METRIC_KEYS}, "saturation": res.get("saturation")}))
        print(speed, file=sys.stderr)
    else:
        print(f"{case.label()}: max {m['max_um']:.1f} ({m['max_std_um']:.1f}) um, "
              f"RMS {m['rms_um']:.2f} ({m['rms_std_um']:.2f}) um, "
              f"cycle-to-cycle {m['c2c_um']:.2f} ({m['c2c_std_um']:.2f}) um")
        print(speed)
    return 0


def _serve(args, suite, params, cam) -> int:
    from sim.boards.realtime import RealtimeEmulator
    from .common import board_options, master_profile, scale

    names = board_options(args)
    master = master_profile(args, suite)
    emu = RealtimeEmulator(suite, names, params, cam, master.rpm0, scale(args.scale), args.port,
                           args.baud, args.seed, args.controller, master=master)
    done = threading.Event()
    previous = {s: signal.signal(s, lambda *_: done.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        emu.start()
        print(f"emulating {','.join(emu.controllers)} on {emu.port_path} "
              f"({args.baud:g} baud, telemetry decimation {emu.decimation}, master {master.label()}); "
              "Ctrl-C to stop", flush=True)
        reported, t_report = 0, -10.0
        while not done.wait(0.2):
            if not emu.running:
                break
            st = emu.stats()
            if st["samples_dropped"] > reported and st["running_s"] - t_report >= 5.0:
                t_report = st["running_s"]
                # the client is not reading fast enough (or none is connected): say so as it happens
                print(f"t = {st['running_s']:.1f} s: {st['samples_dropped'] - reported} samples dropped "
                      f"(no client, or it is not keeping up; {st['samples_dropped']} in total)", flush=True)
                reported = st["samples_dropped"]
            if args.duration is not None and st["running_s"] >= args.duration:
                break
    finally:
        emu.stop()
        for s, h in previous.items():
            signal.signal(s, h)
    st = emu.stats()
    print(f"stopped after {st['sim_s']:.2f} s simulated ({st['ticks']} ticks): {st['late_ticks']} late ticks, "
          f"worst lag {st['worst_lag_s'] * 1e3:.1f} ms, {st['bytes_out']} bytes out, {st['bytes_in']} in, "
          f"{st['bytes_dropped']} dropped ({st['samples_dropped']} samples in {st['frames_dropped']} frames), "
          f"largest send queue {st['queue_peak_bytes']} bytes", flush=True)
    if emu.error is not None:
        print(f"hydracam emulate: failed: {st.get('error')}", file=sys.stderr)
        return 1
    return 0

"""What the rig-facing subcommands share: the suite/rig/cam/seed options, reading those inputs,
and the checks of a controller name and a cam scale (every problem an InputError: one line, exit 2)."""
from __future__ import annotations

from generator.reference.controllers import BASELINE
from generator.core.errors import InputError


def add_inputs(p) -> None:
    p.add_argument("--suite", required=True, help="suite JSON written by `hydracam design`")
    p.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    p.add_argument("--cam", help="cam profile CSV: angle_deg,lift_mm points (equidistant or not), or "
                                      "angle_deg,lift_mm,vel_mm_per_deg,acc_mm_per_deg2 points joined by "
                                      "quintic segments (default: the synthesised lobe)")
    p.add_argument("--rpm", type=float, default=600.0,
                   help="master speed, r/min, any real value in the suite's speed range (250-900 by default); "
                        "a revolution that is not a whole number of ticks runs on the C engine")
    p.add_argument("--master", default=None,
                   help="master profile instead of a constant --rpm (track --engine c, emulate, pil): ramp:R0:R1:SECONDS[:T0], "
                        "step:R0:R1:T0, ripple:R:FRACTION:HZ, csv:PATH (time_s,angle_deg or time_s,rpm)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settle-cycles", type=int, default=None,
                   help="cycles run before the five recorded ones (default: until steady state, "
                        "20-300 cycles, see sim/steady.py)")


def read_inputs(args):
    from generator.core.cam import load_cam_file
    from generator.core.suitefile import load_suite
    from sim.rigparams import load_rig

    suite = load_suite(args.suite)
    params = load_rig(args.rig) if args.rig else None
    master = master_profile(args, suite)
    n = _cam_points(master)
    cam = load_cam_file(args.cam, n) if args.cam else None
    if args.settle_cycles is not None and args.settle_cycles < 1:
        raise InputError("--settle-cycles: at least 1")
    return suite, params, cam


def master_profile(args, suite: dict):
    """The run's master profile (--master, else a constant --rpm), refused with one line when it
    leaves the suite's speed range (generator.codegen.fwmodel.speed_range)."""
    from generator.codegen.fwmodel import speed_range
    from generator.core.master import check_speed, constant, parse_master

    spec = getattr(args, "master", None)
    prof = parse_master(spec) if spec else constant(args.rpm)
    if not prof.is_constant and getattr(args, "command", "track") not in ("track", "pil", "emulate"):
        raise InputError("--master: `track --engine c`, `emulate --batch/--serve` and lock-step `pil` run master "
                         "profiles; give a constant --rpm")
    t_end = max(prof.t0_s + prof.duration_s, prof.table_t_s[-1] if prof.table_t_s else 0.0, 1.0)
    lo, hi = prof.speed_bounds(t_end)
    check_speed(lo, hi, speed_range(suite), "--master" if spec else "--rpm")
    return prof


def whole_ticks(prof) -> bool:
    """A constant master whose revolution is a whole number of ticks (one table point a tick)."""
    from generator.core.master import ticks_per_rev
    n = ticks_per_rev(prof.rpm0)
    return prof.is_constant and abs(n - round(n)) < 1e-9


def _cam_points(prof) -> int:
    from generator.core.master import ticks_per_rev
    if whole_ticks(prof):
        return int(round(ticks_per_rev(prof.rpm0)))
    from sim.boards.emulator import DENSE_TABLE_N
    return DENSE_TABLE_N


def check_controller(suite: dict, name: str) -> None:
    if name != BASELINE and name not in suite["controllers"]:
        raise InputError(f"--controller: {name!r} is not in the suite (it has "
                         f"{', '.join(suite['controllers'])}, or {BASELINE})")


def scale(x: float) -> float:
    if not (0 < x <= 1):
        raise InputError(f"--scale: must be in (0, 1], got {x:g}")
    return float(x)


def unstable_label(reason: str) -> str:
    """'unstable (limit cycle at 144 Hz)' and the like (sim.verdicts)."""
    from sim.verdicts import unstable_label as label
    return label(reason)


def warn_cam(cam, rpm: float, scale: float, params, rpm_max: float | None = None) -> None:
    """Warn on stderr when the cam asks more force or flow than the rig has (sim.camcheck), at
    rpm and, given the build's top speed rpm_max, at that speed too."""
    import sys

    from sim.camcheck import cam_warnings, top_speed_warnings
    lines = cam_warnings(cam, rpm, scale, params)
    if rpm_max is not None and rpm_max > rpm:
        lines += top_speed_warnings(cam, scale, params, rpm_max)
    for line in lines:
        print(line, file=sys.stderr)


def warn_saturation(res: dict, what: str) -> None:
    """The run's saturation warning on stderr (sim.verdicts), if it has one."""
    import sys

    from sim.verdicts import saturation_warning
    line = saturation_warning(res.get("saturation"), what)
    if line:
        print(line, file=sys.stderr)


def tracking_case(args, suite: dict, missing: str):
    """The one cam-tracking case that track, emulate --batch and pil run, from their common
    options (--controller, --scale, --plugins, --seed, --rpm, --settle-cycles); `missing` is the
    message when --controller is absent."""
    from generator.reference.controllers import parse_plugins
    from sim.experiments.tracking import TrackingCase

    if not getattr(args, "controller", None):
        raise InputError(missing)
    check_controller(suite, args.controller)
    return TrackingCase(args.controller, scale(args.scale), parse_plugins(args.plugins),
                        args.seed, args.rpm, args.settle_cycles)


def board_options(args) -> list[str] | None:
    """The emulated boards' shared options (emulate --serve, pil --free): the --controllers list
    (None for 'all') and a positive --duration; each problem an InputError."""
    names = None
    if args.controllers.strip().lower() != "all":
        names = [s.strip() for s in args.controllers.split(",") if s.strip()]
        if not names:
            raise InputError("--controllers: give names like A,F or 'all'")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be > 0 s, got {args.duration:g}")
    return names

"""What the rig-facing subcommands share: the suite/rig/cam/seed options, reading those inputs,
and the checks of a controller name and a cam scale (every problem an InputError: one line, exit 2)."""
from __future__ import annotations

from generator.reference.controllers import BASELINE
from generator.core.errors import InputError


def add_inputs(p) -> None:
    p.add_argument("--suite", required=True, help="suite JSON written by `hydracam design`")
    p.add_argument("--rig", help="rig TOML (default: the embedded default rig)")
    p.add_argument("--cam", help="cam profile CSV with header angle_deg,lift_mm (default: the synthesised lobe)")
    p.add_argument("--rpm", type=float, default=600.0, help="master speed, r/min (N = 120000 / rpm must be an integer)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settle-cycles", type=int, default=None,
                   help="cycles run before the five recorded ones (default: until steady state, "
                        "20-300 cycles, see sim/steady.py)")


def read_inputs(args):
    from generator.core.cam import load_cam_csv, points_per_rev
    from generator.core.suitefile import load_suite
    from sim.rigparams import load_rig

    suite = load_suite(args.suite)
    params = load_rig(args.rig) if args.rig else None
    n = points_per_rev(args.rpm)
    cam = load_cam_csv(args.cam, n) if args.cam else None
    if args.settle_cycles is not None and args.settle_cycles < 1:
        raise InputError("--settle-cycles: at least 1")
    return suite, params, cam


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


def warn_cam(cam, rpm: float, scale: float, params) -> None:
    """Warn on stderr when the cam asks more force or flow than the rig has (sim.camcheck)."""
    import sys

    from sim.camcheck import cam_warnings
    for line in cam_warnings(cam, rpm, scale, params):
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
    from sim.tracking import TrackingCase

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

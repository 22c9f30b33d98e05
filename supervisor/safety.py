"""Which operator requests may be sent at all; each refusal names its reason.

Why on the host as well as on the board: the board rejects an out-of-range argument, but only
after the request has crossed the link; a request the supervisor already knows to be unsafe (a
controller that was not generated, a cam scale outside (0, 1]) is refused here, at once, with a
reason the operator can act on.  The board's own checks stay the last line.
"""
from __future__ import annotations

import math

from .state import BoardInfo, LinkInfo

CONTROLLER_LETTERS = "ABCDEF"        # the keys a-f (the paper's six designs)


def controller_names(board: BoardInfo) -> list[str] | None:
    """Names of the board's controllers in firmware order (index 0 first), or None before its
    first PONG: the board tells them (PONG `names`); the supervisor never guesses a mapping."""
    if not board.controller_names:
        return None
    names = list(board.controller_names)
    n = board.n_controllers
    if n and len(names) < n and n % len(names) == 0:     # a banded board: one band's ranges, "F1" = F of band 1
        return [f"{r}{b}" for b in range(n // len(names)) for r in names]
    return names


def link_refusal(link: LinkInfo) -> str | None:
    if link.read_only:
        return "replay is read-only: commands go to a live board only"
    if not link.connected:
        return "link is down: nothing can be sent"
    return None


def check_controller(name: str, board: BoardInfo, link: LinkInfo) -> tuple[str | None, int | None]:
    """(refusal, index): refusal is None when the switch may be sent."""
    why = link_refusal(link)
    if why:
        return why, None
    names = controller_names(board)
    if names is None:
        return "the board has not said which controllers it carries yet (no PONG)", None
    if name not in names:
        return f"controller {name} was not generated (this board has {', '.join(names)})", None
    idx = names.index(name)
    if board.n_controllers is not None and idx >= board.n_controllers:
        return f"controller {name} is index {idx}, the board has {board.n_controllers}", None
    if board.faults:
        return "a fault is latched: clear it first (x)", None
    return None, idx


def check_resume(board: BoardInfo, link: LinkInfo) -> str | None:
    """Resume from the hold; the board checks the same and says why in its ACK."""
    from generator.core import wire as protocol
    why = link_refusal(link)
    if why:
        return why
    if board.faults:
        return "a fault is latched: clear it first (x), then resume"
    if board.status & protocol.STATUS_BITS["STOPPING"]:
        return "the stop ramp has not reached the hold yet: resume when HOLDING"
    if board.sample_index is not None and not board.status & protocol.STATUS_BITS["HOLDING"]:
        return "already tracking"
    return None


def parse_scale_request(text) -> tuple[float, float | None]:
    """'0.8' (slew at the board's rate) or '0.8 at 0.03' / '0.8@0.03' (ramp at 0.03 per second):
    (scale, rate or None).  ValueError names what is wrong."""
    if isinstance(text, (int, float)):
        return float(text), None
    parts = str(text).replace("@", " at ").split()
    if len(parts) == 1:
        words = [parts[0]]
    elif len(parts) == 3 and parts[1].lower() == "at":
        words = [parts[0], parts[2]]
    else:
        raise ValueError(f"{text!r}: give a scale (0.8) or a scale and a rate per second (0.8 at 0.03)")
    try:
        vals = [float(w.removesuffix("/s")) for w in words]
    except ValueError:
        raise ValueError(f"{text!r}: not a number") from None
    return vals[0], (vals[1] if len(vals) == 2 else None)


def check_scale_rate(rate: float, link: LinkInfo) -> str | None:
    """The protocol's range for set_scale_rate; the board rejects a rate above its build's own
    maximum (scale_rate_per_s) with 'out of range'."""
    from generator.core.wire import BY_NAME
    why = link_refusal(link)
    if why:
        return why
    f = BY_NAME["set_scale_rate"].fields[0]
    if not (isinstance(rate, (int, float)) and math.isfinite(rate)):
        return f"scale rate {rate!r} is not a number"
    if not f.lo <= rate <= f.hi:
        return f"scale rate {rate:g}/s is outside [{f.lo:g}, {f.hi:g}]/s"
    return None


def check_scale(scale: float, link: LinkInfo) -> str | None:
    why = link_refusal(link)
    if why:
        return why
    if not (isinstance(scale, (int, float)) and math.isfinite(scale)):
        return f"cam scale {scale!r} is not a number"
    if not 0.0 < scale <= 1.0:
        return f"cam scale {scale:g} is outside (0, 1]"
    return None

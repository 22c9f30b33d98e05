"""Firmware configuration overrides written KEY=VALUE (render.DEFAULT_CONFIG keys, numeric
values), as the study tools' --set and --fix take them (tools/ripple_eval.py, ripple_search.py,
ripple_spectrum.py, relearn_sweep.py).  Its own module, not render.py, so that a new parser does
not change the source digest of every built library."""
from __future__ import annotations

from generator.core.errors import InputError


def parse_value(text: str) -> int | float:
    """A number: int when written as one ("3"), else float ("0.5", "2e-3")."""
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"value {text!r} is not a number") from None
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def parse_overrides(pairs) -> dict:
    """{key: number} from ["KEY=VALUE", ...]; InputError (one line) on an unknown key or a bad value."""
    from generator.codegen.render import DEFAULT_CONFIG
    out = {}
    for kv in pairs:
        key, _, val = kv.partition("=")
        if key not in DEFAULT_CONFIG or not val:
            raise InputError(f"{kv!r}: give KEY=VALUE with a render.DEFAULT_CONFIG key")
        out[key] = parse_value(val)
    return out

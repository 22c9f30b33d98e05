"""Suite JSON -> the flat firmware model the C templates render (schema "hydracam-fwmodel/3").

Why a separate model: the templates must not do arithmetic.  Everything the C needs (biquad
rows, repetitive taps g = M * Q with their lead and 1/B^+ sections, ZPETC numerator and B^a, cam table) is computed
here once, with exactly the index conventions of the Python reference (generator.reference.blocks:
SosFilter, RepetitiveController, ZpetcFeedforward), so the C and the
Python cannot disagree on anything but rounding.
"""
from __future__ import annotations

import hashlib
import pickle

import numpy as np

from generator.core import records
from generator.core.errors import InputError, NumericalError
from generator.core.master import SPEED_RANGE_RPM, ticks_per_rev
from generator.core.timebase import TICK_S
from generator.core import wire as protocol

from generator.design import plugins as plugins_mod
from generator.design import repetitive

from . import selection

SCHEMA = "hydracam-fwmodel/3"      # 2: the repetitive 1/B^+ as DF2T sections (`sec`), not a recursion (`bp`); 3: the master's speed range (`master`)
MEMORY_INTERP = 4          # cubic Lagrange between ticks (measured against linear: docs/camming.md)


def speed_range(suite: dict) -> tuple[float, float]:
    """The master speeds (r/min) a suite serves: its own speed_range_rpm, else the project's."""
    rng = suite.get("speed_range_rpm") if isinstance(suite, dict) else None
    return (float(rng[0]), float(rng[1])) if rng else SPEED_RANGE_RPM
GENERATOR_VERSION = "0.1.0"
DT_S = TICK_S
U_LIMIT_M = 0.02


def _floats(a) -> list:
    return [float(x) for x in np.ravel(np.asarray(a, float))]


def _controller_records(suite: dict) -> dict:
    ctrls = suite.get("controllers")
    if isinstance(ctrls, dict):
        return ctrls
    return {k: v for k, v in suite.items() if isinstance(v, dict) and "kfb_sos" in v}


def _plugins_for(name: str, rec: dict, n_per_rev: int, dt: float) -> dict:
    """The plug-ins for the cam table's N (generator.design.plugins.plugins_for_n: the suite's own
    when made for N, else designed now from its nominal plant, K_fb, W_r and M(w))."""
    try:
        return plugins_mod.plugins_for_n(rec, n_per_rev)
    except (KeyError, TypeError):
        raise InputError(f"controller {name}: no plug-ins for N = {n_per_rev} and no "
                         "nominal_plant.discrete/kfb_z/wr to design them from") from None
    except NumericalError:
        raise                                   # no plug-in exists for this loop: exit 1
    except ValueError as exc:
        raise InputError(f"controller {name}: plug-in design failed ({exc})") from None


def _sos_rows(name: str, sos) -> list:
    rows = np.atleast_2d(np.asarray(sos, float))
    if rows.ndim != 2 or rows.shape[1] != 6 or rows.shape[0] == 0:
        raise InputError(f"controller {name}: kfb_sos must be rows [b0, b1, b2, 1, a1, a2]")
    if not np.allclose(rows[:, 3], 1.0):
        raise InputError(f"controller {name}: kfb_sos rows must have a0 = 1")
    return [[float(r[0]), float(r[1]), float(r[2]), float(r[4]), float(r[5])] for r in rows]


def relearn_gain(rc: dict) -> float:
    """The relearn gain k_relearn of a suite's repetitive record: the largest learning gain of its
    Q that the design found robustly stable (its k_r_rule candidates: each passed the level < 1
    against the measured plants, generator.design.plugins.choose_robust_q); k_r itself for a suite
    of the former rule (k_r was then already the largest).  The firmware learns with it in a relearn
    window (render.DEFAULT_CONFIG relearn_revs, relearn_speed_rel; docs/camming.md)."""
    k_r = float(rc["k_r"])
    rule = rc.get("k_r_rule") or {}
    stable = [float(c["k_r"]) for c in rule.get("candidates", []) if float(c["level"]) < 1.0]
    return max([k_r, *stable])


_REALISED: dict[bytes, repetitive.RcRealisation] = {}
_REALISED_MAX = 64


def _realised(rc: dict) -> repetitive.RcRealisation:
    """repetitive.realise of the record, memoised on the record's bytes (pickle of its keys and
    values: a record that differs in any bit, or only in a value's type, is realised again).

    The realisation and its check against the design (REALISATION_TOL on a 2049-point grid) were
    80 ms of every firmware model, built again for each emulator case and campaign case on the same
    suite; the result is a pure function of the record, and the record's fields are only read
    (_rc_record copies them into lists)."""
    key = hashlib.sha256(pickle.dumps(rc, protocol=4)).digest()
    real = _REALISED.get(key)
    if real is None:
        real = repetitive.realise(repetitive.design_from_json(rc))
        if len(_REALISED) >= _REALISED_MAX:
            _REALISED.pop(next(iter(_REALISED)))
        _REALISED[key] = real
    return real


def _rc_record(name: str, rc: dict, n_per_rev: int) -> dict:
    n = int(rc["n"])
    if n != n_per_rev:
        raise InputError(f"controller {name}: repetitive N = {n} but the cam table has {n_per_rev} points")
    b_plus = np.atleast_1d(np.asarray(rc.get("b_plus", [1.0]), float))
    if b_plus.size == 0 or abs(b_plus[0] - 1.0) > 1e-12:
        raise InputError(f"controller {name}: repetitive B^+ must be monic, got {b_plus[:1]}")
    if b_plus.size > 1 and np.any(np.abs(np.roots(b_plus)) >= 1):
        raise InputError(f"controller {name}: repetitive B^+ has zeros on or outside the unit circle")
    try:
        # g = M Q (the FIR part) and 1/B^+ as DF2T sections (generator.design.repetitive.realise)
        real = _realised({**rc, "b_plus": b_plus})
    except (KeyError, TypeError) as exc:
        raise InputError(f"controller {name}: repetitive record incomplete ({exc})") from None
    except ValueError as exc:
        raise NumericalError(f"controller {name}: {exc}") from None
    if n <= real.g_lead:
        raise InputError(f"controller {name}: repetitive N = {n} must exceed the advance {real.g_lead}")
    return {"n": n, "g_taps": _floats(real.g_taps), "g_lead": real.g_lead, "q_taps": _floats(real.q_taps),
            "q_lead": real.q_lead, "size": n + real.tail, "sec": [_floats(r) for r in real.sections],
            **({"relearn_beta": beta} if (beta := relearn_gain(rc) / float(rc["k_r"])) != 1.0 else {})}


def _ff_record(name: str, ff: dict) -> dict:
    num = np.asarray(ff["num"], float)
    b_a = np.asarray(ff["b_a"], float)
    preview = int(ff["preview"])
    if b_a.size == 0 or b_a[0] == 0:
        raise InputError(f"controller {name}: ZPETC B^a must start with a non-zero coefficient")
    if b_a.size > 1 and np.any(np.abs(np.roots(b_a)) >= 1):
        raise InputError(f"controller {name}: ZPETC B^a has zeros on or outside the unit circle")
    return {"num": _floats(num), "preview": preview, "p": max(preview, 1), "b_a": _floats(b_a),
            "hist_len": max(num.size - preview, 0)}


def controller_order(available, requested=None) -> list[str]:
    """The one rule for the order of a board's controllers (index = set_controller argument).

    requested None, "all" or empty: the suite's controllers sorted by name; otherwise the names as
    given (a str "F,A" or a sequence), which must be in the suite.  Every tool that builds a board
    (generate, emulate, pil) uses this; every tool that talks to one reads the board's own names
    (PONG `names`, hc_controller_names()) instead of rebuilding the mapping."""
    avail = list(available)
    if requested is None or (isinstance(requested, str) and requested.strip().lower() == "all"):
        return sorted(avail)
    names = ([s.strip() for s in requested.split(",") if s.strip()] if isinstance(requested, str)
             else [str(s) for s in requested])
    if not names:
        raise InputError("--controllers: give names like A,F or 'all'")
    unknown = [c for c in names if c not in avail]
    if unknown:
        raise InputError(f"controllers {', '.join(unknown)} not in the suite (has {', '.join(sorted(avail))})")
    return names


# select_cam (docs/camming.md "Table change"): a change of cam table blends over a quarter
# revolution of the master, a quintic in angle (C2: no step in the command, and at 600 r/min
# its extra acceleration is at most 5.77 x (10 rev/s / 0.25 rev)^2 = 9.2 m/s^2 per mm of the
# tables' difference, against the cam's own 1000 m/s^2)
CAM_BLEND_REV = 0.25


def board_names(model: dict) -> list[str]:
    """The names a board rendered from `model` reports (PONG `names`), index order."""
    return [c["name"] for c in model["controllers"]]


def build_firmware_model(suite: dict, controllers: list[str], cam_table_m: np.ndarray, *,
                         suite_hash: str, u_limit_m: float = U_LIMIT_M, validation: dict | None = None,
                         n_per_rev: int | None = None, speed_range_rpm=None, interp: int = MEMORY_INTERP,
                         cam_alt_m=(), cam_blend_rev: float = CAM_BLEND_REV) -> dict:
    """Flat, JSON-able model: one entry per generated controller, in the order given.

    validation: the results of `hydracam validate` for this suite (or None): which controllers
    the automatic selection may use (generator.codegen.selection).  n_per_rev: the repetitive
    period at the nominal speed (default: the cam table's length, one point a tick); the
    firmware's period then follows the master over speed_range_rpm (default the suite's range,
    generator.core.master.SPEED_RANGE_RPM), interpolated by `interp` points.  cam_alt_m: further cam
    tables of the same length, for the board's select_cam (1..), blended over cam_blend_rev."""
    recs = _controller_records(suite)
    if not controllers:
        raise InputError("no controllers selected")
    bands, band_of, board = _bands(suite, controllers)
    if bands:
        controllers = [c for b in bands for c in b.pop("keys")]
    unknown = [c for c in controllers if c not in recs]
    if unknown:
        raise InputError(f"controllers {', '.join(unknown)} not in the suite (has {', '.join(sorted(recs))})")
    if len(set(controllers)) != len(controllers):
        raise InputError("a controller is selected twice")
    if len(controllers) > MAX_CONTROLLERS:
        raise InputError(f"at most {MAX_CONTROLLERS} controllers can be generated, {len(controllers)} asked")
    try:
        protocol.encode_names(pong_names(board) if board else controllers)   # the board reports them in PONG
    except ValueError as exc:
        raise InputError(str(exc)) from None
    cam = np.asarray(cam_table_m, float)
    if cam.ndim != 1 or cam.size < 16 or not np.all(np.isfinite(cam)):
        raise InputError("cam table must be a finite 1-D array of >= 16 points")
    alts = [np.asarray(a, float) for a in cam_alt_m]
    if any(a.shape != cam.shape or not np.all(np.isfinite(a)) for a in alts):
        raise InputError(f"every further cam table must be finite and of the first's {cam.size} points")
    if len(alts) > 15:
        raise InputError("at most 16 cam tables can be generated")
    if not 0 < float(cam_blend_rev) <= 4:           # (the board counts its progress in an int32)
        raise InputError(f"cam blend {cam_blend_rev:g} rev: give 0 < blend <= 4 revolutions")
    dt = float(suite.get("sample_time_s", DT_S))
    if abs(dt - DT_S) > 1e-12:
        raise InputError(f"suite sample time {dt} s; the firmware runs at {DT_S} s")
    n_nom = int(cam.size if n_per_rev is None else n_per_rev)
    lo, hi = speed_range(suite) if speed_range_rpm is None else (float(speed_range_rpm[0]), float(speed_range_rpm[1]))
    if not 0 < lo <= hi:
        raise InputError(f"speed range {lo:g}-{hi:g} r/min: need 0 < lowest <= highest")
    out = []
    for name in controllers:
        rec = recs[name]
        plug = _plugins_for(name, rec, n_nom, dt)
        rc = _rc_record(name, plug["rc"], n_nom)
        if ticks_per_rev(hi) < rc["g_lead"] + 2:
            raise InputError(f"controller {name}: at {hi:g} r/min a revolution ({ticks_per_rev(hi):.4g} ticks) "
                             f"is shorter than the repetitive advance {rc['g_lead']} + 2 (lower the top speed)")
        out.append({"name": board[len(out)] if board else name, "sos": _sos_rows(name, rec["kfb_sos"]),
                    "rc": rc, "ff": _ff_record(name, plug["ff"])})
    model = {
        "schema": SCHEMA, "suite_hash": str(suite_hash), "generator_version": GENERATOR_VERSION,
        "dt": DT_S, "cam": {"n": int(cam.size), "table_m": _floats(cam),
                                  **({"alt_m": [_floats(a) for a in alts], "blend_rev": float(cam_blend_rev)}
                                     if alts else {})},
        "u_limit_m": float(u_limit_m), "controllers": out,
        "selection": selection.build_selection(recs, list(controllers), cam, validation, band_of=band_of),
        "master": {"rpm_min": lo, "rpm_max": hi, "interp": int(interp)},
    }
    if bands:
        model["bands"] = bands
        model["pong_names"] = ",".join(pong_names(board))
    record(model)
    return model


MAX_CONTROLLERS = 32     # controllers a board carries (a banded board: bands x ranges)


def pong_names(board: list[str]) -> list[str]:
    """What a banded board reports in PONG `names`: one band's range names (its board names are
    range and band index, "F1"; supervisor.safety.controller_names expands them again)."""
    out = []
    for n in board:
        if n[0] in out:
            break
        out.append(n[0])
    return out


def _bands(suite: dict, controllers: list[str]):
    """([band records of the model], [band of each controller], [board names]) of a banded suite
    (schema hydracam-suite/2), ([], None, None) of a one-band suite.  A banded board carries every
    band's controllers, band by band in the suite's order and the same ranges in each (index =
    band x ranges + range: set_condition moves a manual choice to the same range of the new band);
    its board names are range and band index ("F0", "A1")."""
    if not suite.get("bands"):
        return [], None, None
    if sorted(controllers) != sorted(suite["controllers"]):
        raise InputError("a banded suite's firmware carries every band's controllers (--controllers all)")
    bands, band_of, board = [], [], []
    for i, b in enumerate(suite["bands"]):
        rngs = sorted(b["controllers"])
        keys = [b["controllers"][r] for r in rngs]
        rec = {"name": b["name"], "keys": keys, "controllers": list(range(len(board), len(board) + len(keys)))}
        for k in ("oil_temp_c", "mass_kg"):
            if k in b.get("ranges", {}):
                rec[k] = [float(x) for x in b["ranges"][k]]
        bands.append(rec)
        band_of += [i] * len(keys)
        board += [f"{r}{i}" for r in rngs]
    return bands, band_of, board


def record(model: dict) -> records.FirmwareModel:
    """The typed record of a firmware model; a model that does not match the schema is refused."""
    if not isinstance(model, dict) or model.get("schema") != SCHEMA:
        found = model.get("schema") if isinstance(model, dict) else type(model).__name__
        raise InputError(f"firmware model schema must be {SCHEMA}, got {found!r}")
    return records.check(model, records.FirmwareModel, "firmware model")

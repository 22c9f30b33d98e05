"""The automatic selection table of the firmware (paper, Table III and Conclusion).

The paper's finding: "as the maximum amplitude of the reference trajectory increases, the best
tracking performance is obtained using the controllers designed from the model corresponding to a
larger range of actuator motion", and its Table III picks, per cam scale, the controller whose
range just covers the motion.  The rule generated here, from the suite and (when given) the
validation results:

* the motion's amplitude is a = scale x A_cam, A_cam = (max - min) / 2 of the cam table: the
  amplitude of a sine with the same excursion, the quantity the ranges A-F are made of (swept sines
  of 0.5 ... 5 mm).  The paper's full-scale lobe (9.4 mm lift, A_cam 4.7 mm) then falls in F (5 mm),
  3/4 scale in E (4 mm), 1/2 scale in D (3 mm), as its Table III found;
* a controller covers amplitudes up to the top of its design range, max(range_amplitudes_mm);
* eligible are the controllers the validation on the rig found valid: Table I column 2 (condition
  (11) on the measured closed-loop sensitivity) at some amplitude, and no unstable step (Table II).
  Without validation results every generated controller is eligible;
* the choice: the smallest eligible range with top >= a (1 + margin); beyond every range, the
  largest;  hysteresis: a switch down happens only once a (1 + margin) < top (1 - hysteresis) of
  the smaller range, so a scale hovering at a boundary does not chatter.

* the motion at master speed ratio rho = (speed / the design speed, one revolution in the
  repetitive period of N ticks) demands velocity ~ rho and acceleration ~ rho^2 of the same excursion:
  the amplitude it is compared with is a max(rho, rho^2), so a faster master moves to a larger
  range (issue 29, item 5).  rho = 1 (the design speed: 600 r/min for N = 200) multiplies by 1
  exactly: the choice there is what the scale alone gives.  rho = 0 (master not moving, or the
  first tick) also counts as 1: a stopped master demands no motion, the choice stays the scale's;
* a banded suite (schema hydracam-suite/2): each table row belongs to a band; the board puts a
  band in force from the measured condition (set_condition: oil temperature, tool mass;
  `select_band`, firmware hc_select_band) and `select` then chooses among that band's rows only.

`select` is the Python twin of firmware_templates/hc_select.c.j2 (same arithmetic, same reason
codes, protocol.SELECT_REASON); tests/test_firmware_select.py runs the two side by side.
"""
from __future__ import annotations

import numpy as np

from generator.core.errors import InputError

from generator.core.wire import SELECT_REASON

MARGIN = 0.05          # the motion's amplitude times 1.05 must fit under the range's top
HYSTERESIS = 0.10      # switch down only below 90 % of the smaller range's top


def cam_amplitude_m(cam_table_m) -> float:
    """Half the peak-to-peak excursion of one revolution of the cam table (m)."""
    t = np.asarray(cam_table_m, float)
    return float((t.max() - t.min()) / 2.0)


def _validation_verdict(name: str, validation: dict | None) -> str:
    """'' if the controller is valid on the rig, else why not (one phrase)."""
    if validation is None:
        return ""
    ctrls = validation.get("controllers", validation)
    if not isinstance(ctrls, dict) or name not in ctrls:
        raise InputError(f"validation results: no entry for controller {name} (validate the same suite)")
    v = ctrls[name]
    if not isinstance(v, dict) or "max_allowable_amplitude_mm" not in v:
        raise InputError(f"validation results: controller {name} has no max_allowable_amplitude_mm")
    if v["max_allowable_amplitude_mm"] is None:
        return "condition (11) met at no amplitude on the rig (Table I column 2: none)"
    bad = sorted(float(a) for a, s in (v.get("steps") or {}).items() if isinstance(s, dict) and s.get("unstable"))
    if bad:
        return f"unstable step at {bad[0]:g} mm (Table II)"
    return ""


def build_selection(suite_controllers: dict, names: list[str], cam_table_m, validation: dict | None = None,
                    margin: float = MARGIN, hysteresis: float = HYSTERESIS, band_of: list[int] | None = None) -> dict:
    """The table for the generated controllers `names` (index = position in names); band_of[i]:
    the band of controller i (None: one band), rows sorted by band, then by range top."""
    if not (0 <= margin < 1 and 0 <= hysteresis < 1):
        raise InputError(f"selection margin {margin} and hysteresis {hysteresis} must lie in [0, 1)")
    rows, excluded = [], []
    for i, name in enumerate(names):
        amps = suite_controllers[name].get("range_amplitudes_mm") or []
        if not amps:
            raise InputError(f"controller {name}: no range_amplitudes_mm, its range is unknown")
        why = _validation_verdict(name, validation)
        if why:
            excluded.append({"name": name, "why": why})
            continue
        rows.append({"index": i, "name": name, "top_m": float(max(amps)) * 1e-3,
                     **({"band": int(band_of[i])} if band_of and band_of[i] else {})})
    note = ""
    if not rows:                      # nothing validated: the ranges alone (say so)
        note = "no generated controller passed the validation: the table uses all of them by range alone"
        rows = [{"index": i, "name": n, "top_m": float(max(suite_controllers[n]["range_amplitudes_mm"])) * 1e-3,
                 **({"band": int(band_of[i])} if band_of and band_of[i] else {})}
                for i, n in enumerate(names)]
        excluded = []
    rows.sort(key=lambda r: (r.get("band", 0), r["top_m"], r["index"]))
    return {"cam_amp_m": cam_amplitude_m(cam_table_m), "margin": float(margin), "hysteresis": float(hysteresis),
            "validated": validation is not None, "table": rows, "excluded": excluded, "note": note}


def speed_factor(rho: float) -> float:
    """max(rho, rho^2), 1 at rho = 0 (see the module doc)."""
    rho = abs(float(rho))
    if rho == 0.0:
        return 1.0
    return rho * rho if rho > 1.0 else rho


def select(sel: dict, current: int, scale: float, cam_amp_m: float | None = None, speed_ratio: float = 1.0,
           band: int = 0) -> tuple[int, int]:
    """(controller index, SELECT_REASON) for the motion scale x cam_amp_m at master speed ratio
    speed_ratio, among the rows of `band`, the controller in use being `current` (an index; one
    not in the band's rows counts as none).  The firmware's hc_select()."""
    amp = sel["cam_amp_m"] if cam_amp_m is None else cam_amp_m
    need = abs(scale) * amp * (1.0 + sel["margin"]) * speed_factor(speed_ratio)
    rows = [r for r in sel["table"] if r.get("band", 0) == band]
    if not rows:                      # no row in this band (not generated): keep
        return current, SELECT_REASON["HOLD"]
    tops = [r["top_m"] for r in rows]
    idx = [r["index"] for r in rows]
    n = len(tops)
    k_up = next((k for k in range(n) if tops[k] >= need), None)
    if k_up is None:
        return idx[n - 1], SELECT_REASON["ABOVE_ALL"]
    k_cur = idx.index(current) if current in idx else None
    if k_cur is None or k_up == k_cur:
        return idx[k_up], SELECT_REASON["IN_RANGE"]
    if k_up > k_cur:
        return idx[k_up], SELECT_REASON["UP"]
    k_dn = next(k for k in range(n) if tops[k] * (1.0 - sel["hysteresis"]) >= need or k == k_cur)
    if k_dn < k_cur:
        return idx[k_dn], SELECT_REASON["DOWN"]
    return current, SELECT_REASON["HOLD"]


def describe(sel: dict) -> list[str]:
    """Lines for the generated README: the table and how it was derived."""
    amp = sel["cam_amp_m"]
    lines = []
    lo = 0.0
    for r in sel["table"]:
        hi = r["top_m"] / (amp * (1 + sel["margin"])) if amp > 0 else float("inf")
        lines.append(f"| {r['name']} | {r['top_m'] * 1e3:g} | {lo:.3f} - {min(hi, 1.0):.3f} | "
                     f"{r['top_m'] * (1 - sel['hysteresis']) / (amp * (1 + sel['margin'])):.3f} |")
        lo = hi
        if lo >= 1.0:
            break
    return lines


def select_band(bands: list[dict], oil_temp_c: float, mass_kg: float, current: int = 0) -> tuple[int, bool]:
    """(band index, accepted) for a measured condition: the first band (model order) whose every
    range holds it (inclusive; "oil_temp_c", "mass_kg" as [low, high], absent = unbounded);
    outside every band: (current, False), the band in force is kept.  The firmware's
    hc_select_band() and its set_condition."""
    for i, b in enumerate(bands):
        t, m = b.get("oil_temp_c"), b.get("mass_kg")
        if (t is None or t[0] <= oil_temp_c <= t[1]) and (m is None or m[0] <= mass_kg <= m[1]):
            return i, True
    return current, False

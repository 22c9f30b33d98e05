"""Operating conditions of the rig: what moves the plant between one day's sweeps and the next.

A rig file describes the rig at its reference condition.  Three conditions move it in service,
each with its physical source:

* oil temperature (oil_temp_c, deg C): the effective bulk modulus (oil with its entrained air)
  falls as the oil warms, and the viscous friction of the seal films with the oil's viscosity;
  both linear about the reference temperature, with the coefficients of the rig file's
  [conditions] section (COEFFICIENTS: default 40 C, -1.25 %/K on the bulk modulus (0.6-1.0 GPa
  over 20-60 C about 0.8 GPa, issue 25's tolerance spec), -1.5 %/K on the viscous friction
  (+-30 % over 20-60 C));
* the tool on the carrier (mass_kg, kg): the whole moving mass (piston, rod, carrier and tool);
* the supply pressure setting (p_supply_pa, Pa): the pump compensator's setting.

A condition is a dict of any of these keys; the ones left out stay at the rig file's values.
`apply` gives the rig at a condition; `label` names one ("oil_temp_c=60,mass_kg=8.1").  The
[conditions] section is optional: a rig file without it uses the defaults of COEFFICIENTS (older
files load unchanged).
"""
from __future__ import annotations

import math
import tomllib

from generator.core.errors import InputError

from sim.rigparams import RigParams

KEYS = {"oil_temp_c": ("deg C", -20.0, 120.0), "mass_kg": ("kg", 0.01, 1e4), "p_supply_pa": ("Pa", 1e5, 1e8)}
# [conditions] key -> (unit, default, source of the default, plausible range)
COEFFICIENTS = {
    "t_ref": ("degC", 40.0, "the rig file's values are at 40 C oil (ISO VG 32 is rated at 40 C)", (-20.0, 120.0)),
    "beta_temp_coeff": ("1/K", -0.0125,
                        "effective bulk modulus of the oil with its entrained air: 1.0 GPa at 20 C to 0.6 GPa at "
                        "60 C about 0.8 GPa (issue 25's tolerance spec; Merritt ch. 2: 0.7-1.4 GPa effective)",
                        (-0.05, 0.0)),
    "viscous_temp_coeff": ("1/K", -0.015,
                           "seal-film viscous friction follows the oil's viscosity in part: +-30 % over 20-60 C "
                           "(ISO VG 32's kinematic viscosity roughly halves from 20 to 60 C)", (-0.05, 0.0)),
}


def coefficients(rig: RigParams) -> dict[str, float]:
    """The rig file's [conditions] coefficients (defaults of COEFFICIENTS where absent)."""
    out = {k: v[1] for k, v in COEFFICIENTS.items()}
    try:
        doc = tomllib.loads(rig.path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return out
    table = doc.get("conditions", {})
    if not isinstance(table, dict):
        raise InputError(f"{rig.path}: [conditions] must be a table")
    for key, entry in table.items():
        place = f"{rig.path}: [conditions] {key}"
        if key not in COEFFICIENTS:
            raise InputError(f"{place}: unknown parameter (expected {', '.join(COEFFICIENTS)})")
        unit, _, _, (lo, hi) = COEFFICIENTS[key]
        if not isinstance(entry, dict) or entry.get("unit") != unit or not str(entry.get("source", "")).strip():
            raise InputError(f"{place}: expected {{ value = ..., unit = \"{unit}\", source = \"...\" }}")
        v = entry.get("value")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
            raise InputError(f"{place}: value must be a number in [{lo:g}, {hi:g}] {unit}, found {v!r}")
        out[key] = float(v)
    return out


def parse(text: str) -> dict[str, float]:
    """'oil_temp_c=60,mass_kg=8.1' -> {"oil_temp_c": 60.0, "mass_kg": 8.1} (InputError on bad text)."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        key, sep, val = part.partition("=")
        key = key.strip()
        if not sep or key not in KEYS:
            raise InputError(f"--condition: expected KEY=VALUE with KEY one of {', '.join(KEYS)}, found {part!r}")
        try:
            v = float(val)
        except ValueError:
            raise InputError(f"--condition: {key}: not a number: {val!r}") from None
        unit, lo, hi = KEYS[key]
        if not (math.isfinite(v) and lo <= v <= hi):
            raise InputError(f"--condition: {key} = {v:g} {unit} is outside [{lo:g}, {hi:g}] {unit}")
        if key in out:
            raise InputError(f"--condition: {key} given twice")
        out[key] = v
    return out


def label(cond: dict) -> str:
    """The condition as text ('' for the reference condition)."""
    return ",".join(f"{k}={cond[k]:g}" for k in KEYS if k in cond)


def apply(rig: RigParams, cond: dict) -> RigParams:
    """The rig at the condition (a RigParams whose name carries the label)."""
    if not cond:
        return rig
    c = coefficients(rig)
    v = dict(rig.values)
    if "oil_temp_c" in cond:
        dt = cond["oil_temp_c"] - c["t_ref"]
        v["hydraulics_beta"] = rig.values["hydraulics_beta"] * (1 + c["beta_temp_coeff"] * dt)
        v["actuator_b_viscous"] = rig.values["actuator_b_viscous"] * (1 + c["viscous_temp_coeff"] * dt)
        if v["hydraulics_beta"] <= 0 or v["actuator_b_viscous"] < 0:
            raise InputError(f"condition {label(cond)}: outside the temperature model's range "
                             f"(bulk modulus {v['hydraulics_beta']:g} Pa)")
    if "mass_kg" in cond:
        v["actuator_mass"] = cond["mass_kg"]
    if "p_supply_pa" in cond:
        v["hydraulics_p_supply"] = cond["p_supply_pa"]
    return RigParams(rig.path, f"{rig.name}@{label(cond)}", v)


def condition_model(rig: RigParams) -> dict:
    """What maps a rig's values to the condition the machine senses (sensed): the rig file's
    reference bulk modulus and its temperature model (a JSON-able dict, for campaign workers)."""
    c = coefficients(rig)
    return {"t_ref": c["t_ref"], "beta_temp_coeff": c["beta_temp_coeff"],
            "beta_ref": float(rig.values["hydraulics_beta"])}


def sensed(model: dict, values: dict) -> dict[str, float]:
    """The condition the machine reports for a rig with these values: the oil temperature at
    which the temperature model gives the rig's bulk modulus (the sensor's reading; the model
    inverted), and the tool mass (the tool in use is known: the moving mass).  A tolerance spec
    draws the bulk modulus and the viscous friction independently, so the viscous friction (and
    the supply) drift inside a band, unseen by the selection."""
    beta = float(values["hydraulics_beta"])
    t = model["t_ref"] + (beta / model["beta_ref"] - 1.0) / model["beta_temp_coeff"]
    return {"oil_temp_c": float(t), "mass_kg": float(values["actuator_mass"])}

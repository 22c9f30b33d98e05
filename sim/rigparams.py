"""Rig parameter files: TOML, one entry per physical constant with value, unit and source.

The schema below is the single list of what a rig file must hold; the loader checks each entry's
unit and a physically plausible range, so a file written in mm or bar instead of SI fails loudly.
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from generator.core.errors import InputError

SCHEMA = "hydracam-rig/1"
DEFAULT_RIG = Path(__file__).with_name("rigs") / "default.toml"

# (section, key, unit, min, max): plausible ranges, wide enough for any real rig of this class.
PARAMETERS: tuple[tuple[str, str, str, float, float], ...] = (
    ("amplifier", "k_p", "V/V", 0.01, 100.0),
    ("amplifier", "k_xu", "V/m", 1.0, 1e4),
    ("amplifier", "k_a", "A/V", 1e-5, 10.0),
    ("amplifier", "i_max", "A", 1e-4, 10.0),
    ("amplifier", "tau_coil", "s", 1e-6, 0.1),
    ("lvdt", "a2", "1/s", 1.0, 1e7),
    ("lvdt", "a1", "1/s^2", 1.0, 1e14),
    ("lvdt", "a0", "1/s^3", 1.0, 1e20),
    ("lvdt", "noise_rms", "V", 0.0, 1.0),
    ("lvdt", "noise_bandwidth", "Hz", 1.0, 1e5),
    ("valve", "k_torque", "m/A", 1e-6, 1.0),
    ("valve", "k_feedback", "1", 1e-4, 10.0),
    ("valve", "f_armature", "Hz", 10.0, 2e4),
    ("valve", "zeta_armature", "1", 0.01, 5.0),
    ("valve", "x_flapper_max", "m", 1e-7, 1e-3),
    ("valve", "k_pilot", "1/s", 1.0, 1e7),
    ("valve", "x_spool_max", "m", 1e-5, 0.01),
    ("valve", "w_area", "m", 1e-4, 1.0),
    ("valve", "c_d", "1", 0.1, 1.0),
    ("valve", "x_leak", "m", 0.0, 1e-3),
    ("valve", "null_width", "m", 0.0, 1e-3),
    ("valve", "null_gain_deficit", "1", 0.0, 0.95),
    ("valve", "dp_laminar", "Pa", 1e2, 1e7),
    ("hydraulics", "p_supply", "Pa", 1e5, 1e8),
    ("hydraulics", "p_tank", "Pa", 0.0, 5e6),
    ("hydraulics", "ripple_rel", "1", 0.0, 0.2),
    ("hydraulics", "ripple_freq", "Hz", 0.0, 1e4),
    ("hydraulics", "rho", "kg/m^3", 500.0, 1500.0),
    ("hydraulics", "beta", "Pa", 1e7, 1e10),
    ("hydraulics", "v_dead", "m^3", 1e-8, 1e-2),
    ("hydraulics", "c_leak", "m^3/(s Pa)", 0.0, 1e-9),
    ("hydraulics", "p_min", "Pa", 0.0, 1e6),
    ("hydraulics", "air_fraction", "1", 0.0, 0.2),
    ("hydraulics", "air_polytropic", "1", 1.0, 1.4),
    ("actuator", "area", "m^2", 1e-6, 0.1),
    ("actuator", "half_stroke", "m", 1e-3, 1.0),
    ("actuator", "mass", "kg", 0.01, 1e4),
    ("actuator", "b_viscous", "N s/m", 0.0, 1e6),
    ("actuator", "f_coulomb", "N", 0.0, 1e5),
    ("actuator", "f_static", "N", 0.0, 1e5),
    ("actuator", "v_stribeck", "m/s", 1e-6, 1.0),
    ("actuator", "v_smooth", "m/s", 1e-6, 1.0),
    ("actuator", "k_stop", "N/m", 1e3, 1e11),
    ("actuator", "c_stop", "N s/m", 0.0, 1e8),
    ("encoder", "resolution", "m", 1e-9, 1e-3),
    ("integrator", "dt", "s", 1e-5, 0.01),
    ("integrator", "substeps", "1", 1, 1000),
    ("integrator", "scheme", "1", 1, 2),
)

# Entries added to the schema after files were written against it: a file without one gets the
# value that reproduces what the model did before the entry existed (so an old file gives the
# numbers it gave then).  (section, key) -> (value, what the default means).
ADDED_DEFAULTS: dict[tuple[str, str], tuple[float, str]] = {
    ("hydraulics", "air_fraction"): (0.0, "no free air (the model before entrained air was added)"),
    ("hydraulics", "air_polytropic"): (1.0, "isothermal; unused without free air"),
    ("integrator", "scheme"): (1, "RK4 with the inputs held over each of `substeps` sub-steps (the "
                                  "integrator before scheme 2)"),
}


@dataclass(frozen=True)
class RigParams:
    """A validated rig: values by C field name (``section_key``), plus provenance."""

    path: Path
    name: str
    values: dict[str, float]
    defaulted: tuple[str, ...] = ()
    """Entries the file lacks that got their ADDED_DEFAULTS value (``section.key``)."""

    @property
    def dt(self) -> float:
        return self.values["integrator_dt"]

    def digest(self) -> str:
        """Content hash of the values, so reports can say which rig they came from."""
        blob = json.dumps(self.values, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def with_values(self, **changes: float) -> "RigParams":
        """A copy with some values changed (for what-if studies and fault injection)."""
        unknown = set(changes) - set(self.values)
        if unknown:
            raise KeyError(f"unknown rig parameters: {sorted(unknown)}")
        return RigParams(self.path, self.name + "*", {**self.values, **changes}, self.defaulted)


def load_rig(path: str | Path | None = None) -> RigParams:
    """Read and validate a rig TOML file (the default rig when path is None)."""
    path = Path(path) if path is not None else DEFAULT_RIG
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such rig file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read rig file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    if doc.get("schema") != SCHEMA:
        raise InputError(f"{path}: schema must be \"{SCHEMA}\", found {doc.get('schema')!r}")
    values: dict[str, float] = {}
    defaulted: list[str] = []
    for section, key, unit, lo, hi in PARAMETERS:
        place = f"{path}: [{section}] {key}"
        entry = doc.get(section, {}).get(key) if isinstance(doc.get(section), dict) else None
        if entry is None and (section, key) in ADDED_DEFAULTS:
            values[f"{section}_{key}"] = ADDED_DEFAULTS[section, key][0]
            defaulted.append(f"{section}.{key}")
            continue
        if not isinstance(entry, dict) or "value" not in entry:
            raise InputError(f"{place}: missing; expected {{ value = ..., unit = \"{unit}\", source = \"...\" }}")
        if entry.get("unit") != unit:
            raise InputError(f"{place}: unit must be \"{unit}\", found {entry.get('unit')!r}")
        if not str(entry.get("source", "")).strip():
            raise InputError(f"{place}: source is missing (say where the value comes from)")
        value = entry["value"]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{place}: value must be a finite number, found {value!r}")
        if not lo <= value <= hi:
            raise InputError(f"{place}: {value:g} {unit} is outside the plausible range [{lo:g}, {hi:g}]")
        values[f"{section}_{key}"] = float(value)
    known = {(s, k) for s, k, *_ in PARAMETERS}
    for section, table in doc.items():
        if section == "conditions":          # operating-condition coefficients: sim.conditions checks them
            continue
        if isinstance(table, dict):
            for key in table:
                if (section, key) not in known:
                    raise InputError(f"{path}: [{section}] {key}: unknown parameter (typo?)")
    if values["actuator_f_static"] < values["actuator_f_coulomb"]:
        raise InputError(f"{path}: [actuator] f_static must be >= f_coulomb")
    if values["integrator_substeps"] != int(values["integrator_substeps"]):
        raise InputError(f"{path}: [integrator] substeps must be a whole number")
    if values["integrator_scheme"] not in (1.0, 2.0):
        raise InputError(f"{path}: [integrator] scheme must be 1 (held inputs) or 2 (continuous inputs)")
    return RigParams(path=path, name=str(doc.get("name", path.stem)), values=values,
                     defaulted=tuple(defaulted))

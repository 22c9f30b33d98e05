"""The campaign file: schema, loading and validation (one line naming the place on any error).

    schema = "hydracam-campaign/1"
    suite = "../build/demo/suite.json"        # relative paths: from the campaign file's folder
    controllers = ["F", "A"]
    scales = [1.0, 0.1]
    samples = 50                               # sample rigs; cases = samples x controllers x scales
    seed = 2026
    [vary.hydraulics]
    p_supply = { dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }
    beta = { dist = "normal", kind = "absolute", mean = 0.8e9, std = 0.05e9, low = 0.7e9, high = 0.9e9 }

The master: `rpm = 600` (a constant, the default) or `master = "ripple:600:0.02:2"`, a profile in
the syntax of `hydracam track --master` (generator.core.master.parse_master: a constant r/min,
ramp:R0:R1:SECONDS[:T0], step:R0:R1:T0, ripple:R:FRACTION:HZ, csv:PATH relative to the campaign
file): every case runs with it (sim.boards.emulator.run_master_case_c), within the suite's range.

Every varied parameter is a rig-file entry ([section] key of sim.rigparams.PARAMETERS) in the rig
file's unit.  kind "relative": low, high (and mean, std for a normal) are factors of the rig
file's value (0.9 = -10 %); kind "absolute": values in the rig file's unit.  A normal is truncated
to [low, high].  Both bounds must lie in the parameter's plausible range (sim.rigparams).
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from generator.core.errors import InputError
from sim.rigparams import PARAMETERS, load_rig

SCHEMA = "hydracam-campaign/1"
# the verdict rules a row was judged by (sim.verdicts: the excess-error verdict and its
# prediction): part of the identity, so rows judged by other rules are never mixed on a resume
VERDICTS = "excess-error-5x-wr-ff/1"
DISTS = ("uniform", "normal")
KINDS = ("relative", "absolute")
# rig entries that are not tolerances of a physical rig: the solver's settings, and the encoder
# count size, which is a build constant of the firmware (one library per value)
NOT_VARIED = {("integrator", "dt"): "the solver's time step, not a rig tolerance",
              ("integrator", "substeps"): "the solver's sub-steps, not a rig tolerance",
              ("integrator", "scheme"): "the solver's scheme, not a rig tolerance",
              ("encoder", "resolution"): "a build constant of the firmware (the count size), not a tolerance"}
TOP_KEYS = ("schema", "name", "description", "suite", "rig", "cam", "controllers", "scales", "plugins",
            "samples", "seed", "rpm", "master", "settle_cycles", "supervision", "vary")
RANGES = {(s, k): (unit, lo, hi) for s, k, unit, lo, hi in PARAMETERS}


@dataclass(frozen=True)
class Dist:
    """One parameter's distribution, resolved to absolute bounds in the rig file's unit."""

    name: str            # C field name, section_key (as RigParams.values)
    place: str           # "vary.section.key", for messages
    unit: str
    dist: str            # uniform | normal
    kind: str            # relative | absolute (as written; the numbers below are absolute)
    nominal: float       # the rig file's value
    low: float
    high: float
    mean: float | None = None
    std: float | None = None

    def to_json(self) -> dict:
        return {"name": self.name, "unit": self.unit, "dist": self.dist, "kind": self.kind,
                "nominal": self.nominal, "low": self.low, "high": self.high, "mean": self.mean, "std": self.std}


@dataclass(frozen=True)
class Campaign:
    path: Path
    name: str
    suite: Path
    rig: Path | None                 # None: the embedded default rig
    cam: Path | None                 # None: the synthesised lobe
    controllers: tuple[str, ...]
    scales: tuple[float, ...]
    plugins: tuple[str, ...]
    samples: int
    seed: int
    rpm: float
    settle_cycles: int | None        # None: until steady state (sim/steady.py)
    supervision: str                 # reference (as emulate --batch) | board (the board's fault stops)
    dists: tuple[Dist, ...] = field(default_factory=tuple)
    master: str | None = None        # the master profile of every case (parse_master); None: constant rpm

    @property
    def n_cases(self) -> int:
        return self.samples * len(self.controllers) * len(self.scales)

    def identity(self, suite_hash: str, rig_digest: str, cam_digest: str) -> str:
        """What decides every row: a resumed campaign must have the same (else it is another one).

        The number of samples is not part of it: a case's index and numbers do not depend on it,
        so a campaign grown to more samples keeps the rows it has and runs only the new ones."""
        doc = {"schema": SCHEMA, "suite": suite_hash, "rig": rig_digest, "cam": cam_digest,
               "controllers": self.controllers, "scales": self.scales, "plugins": self.plugins,
               "seed": self.seed, "rpm": self.rpm,
               "settle_cycles": self.settle_cycles, "supervision": self.supervision,
               "dists": [d.to_json() for d in self.dists], "verdicts": VERDICTS}
        if self.master is not None:           # (absent otherwise: the identities of constant-speed campaigns stay)
            doc["master"] = self.master
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _num(place: str, v, what: str = "a number") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{place}: must be {what}, found {v!r}")
    return float(v)


def _int(place: str, v, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise InputError(f"{place}: must be a whole number >= {lo}, found {v!r}")
    return int(v)


def _path(base: Path, place: str, v) -> Path:
    if not isinstance(v, str) or not v.strip():
        raise InputError(f"{place}: must be a file path (a string), found {v!r}")
    p = Path(v).expanduser()
    return p if p.is_absolute() else (base / p)


def _dist(path: Path, section: str, key: str, entry, nominal: float) -> Dist:
    place = f"{path}: vary.{section}.{key}"
    if (section, key) in NOT_VARIED:
        raise InputError(f"{place}: cannot be varied ({NOT_VARIED[section, key]})")
    if (section, key) not in RANGES:
        known = sorted(k for s, k in RANGES if s == section)
        hint = f" ([{section}] has {', '.join(known)})" if known else \
            f" (sections: {', '.join(sorted({s for s, _ in RANGES}))})"
        raise InputError(f"{place}: unknown rig parameter{hint}")
    unit, lo_ok, hi_ok = RANGES[section, key]
    if not isinstance(entry, dict):
        raise InputError(f"{place}: expected a table like {{ dist = \"uniform\", kind = \"relative\", "
                         f"low = 0.9, high = 1.1 }}, found {entry!r}")
    allowed = {"dist", "kind", "low", "high", "mean", "std"}
    extra = sorted(set(entry) - allowed)
    if extra:
        raise InputError(f"{place}: unknown key {extra[0]!r} (expected {', '.join(sorted(allowed))})")
    dist = entry.get("dist")
    if dist not in DISTS:
        raise InputError(f"{place}: dist must be one of {', '.join(DISTS)}, found {dist!r}")
    kind = entry.get("kind")
    if kind not in KINDS:
        raise InputError(f"{place}: kind must be one of {', '.join(KINDS)} "
                         f"(factors of the rig file's value, or values in {unit}), found {kind!r}")
    for k in ("low", "high"):
        if k not in entry:
            raise InputError(f"{place}: {k} bound missing")
    low = _num(f"{place}: low", entry["low"])
    high = _num(f"{place}: high", entry["high"])
    for k, v in (("low", low), ("high", high)):
        if v < 0:
            raise InputError(f"{place}: {k} bound is negative ({v:g}); bounds are "
                             + ("factors of the rig file's value (0.9 = -10 %)" if kind == "relative"
                                else f"values in {unit}"))
    if not low < high:
        raise InputError(f"{place}: low ({low:g}) must be below high ({high:g})")
    f = nominal if kind == "relative" else 1.0
    a_low, a_high = low * f, high * f
    mean = std = None
    if dist == "normal":
        if "std" not in entry:
            raise InputError(f"{place}: a normal needs std")
        std = _num(f"{place}: std", entry["std"]) * f
        if not std > 0:
            raise InputError(f"{place}: std must be > 0, found {entry['std']!r}")
        mean = _num(f"{place}: mean", entry.get("mean", 1.0 if kind == "relative" else nominal)) * f
        if not a_low <= mean <= a_high:
            raise InputError(f"{place}: mean {mean:g} {unit} is outside [low, high] = [{a_low:g}, {a_high:g}]")
    elif "mean" in entry or "std" in entry:
        raise InputError(f"{place}: mean and std are for dist = \"normal\", not \"uniform\"")
    for k, v in (("low", a_low), ("high", a_high)):
        if not lo_ok <= v <= hi_ok:
            raise InputError(f"{place}: {k} bound {v:g} {unit} is outside the plausible range "
                             f"[{lo_ok:g}, {hi_ok:g}] {unit} (sim/rigparams.py)")
    return Dist(f"{section}_{key}", f"vary.{section}.{key}", unit, dist, kind, nominal,
                a_low, a_high, mean, std)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file; any problem is an InputError naming file and place."""
    from generator.core.cam import PAPER_SCALES, points_per_rev

    from generator.reference.controllers import PLUGIN_NAMES
    from sim.boards.emulator import SUPERVISION

    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: no such campaign file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read campaign file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    if doc.get("schema") != SCHEMA:
        raise InputError(f"{path}: schema must be \"{SCHEMA}\", found {doc.get('schema')!r}")
    extra = sorted(set(doc) - set(TOP_KEYS))
    if extra:
        raise InputError(f"{path}: {extra[0]}: unknown key (expected {', '.join(TOP_KEYS)})")
    base = path.parent
    if "suite" not in doc:
        raise InputError(f"{path}: suite: missing; expected the path of a suite JSON written by "
                         "`hydracam design` (relative to the campaign file)")
    suite = _path(base, f"{path}: suite", doc["suite"])
    rig = _path(base, f"{path}: rig", doc["rig"]) if "rig" in doc else None
    cam = _path(base, f"{path}: cam", doc["cam"]) if "cam" in doc else None

    ctrls = doc.get("controllers")
    if (not isinstance(ctrls, list) or not ctrls or not all(isinstance(c, str) and c for c in ctrls)
            or len(set(ctrls)) != len(ctrls)):
        raise InputError(f"{path}: controllers: expected a list of distinct names like [\"F\", \"A\"], found {ctrls!r}")
    scales = doc.get("scales", [1.0])
    if not isinstance(scales, list) or not scales:
        raise InputError(f"{path}: scales: expected a list like {list(PAPER_SCALES)}, found {scales!r}")
    for s in scales:
        v = _num(f"{path}: scales", s)
        if not 0 < v <= 1:
            raise InputError(f"{path}: scales: each must be in (0, 1], found {v:g}")
    if len(set(scales)) != len(scales):
        raise InputError(f"{path}: scales: listed twice: {scales!r}")
    plugins = doc.get("plugins", ["fb", "rc", "ff"])
    if (not isinstance(plugins, list) or "fb" not in plugins
            or any(p not in PLUGIN_NAMES for p in plugins) or len(set(plugins)) != len(plugins)):
        raise InputError(f"{path}: plugins: expected fb plus any of rc, ff (e.g. [\"fb\", \"rc\", \"ff\"]), "
                         f"found {plugins!r}")
    if "samples" not in doc:
        raise InputError(f"{path}: samples: missing (the number of sample rigs, >= 1)")
    samples = _int(f"{path}: samples", doc["samples"], 1)
    if "seed" not in doc:
        raise InputError(f"{path}: seed: missing (every draw is seeded; any whole number >= 0)")
    seed = _int(f"{path}: seed", doc["seed"], 0)
    master = None
    if "master" in doc:
        from generator.core.master import parse_master
        if "rpm" in doc:
            raise InputError(f"{path}: master: give rpm (a constant) or master (a profile), not both")
        spec = doc["master"]
        if not isinstance(spec, str) or not spec.strip():
            raise InputError(f"{path}: master: expected a profile string like \"ripple:600:0.02:2\", found {spec!r}")
        if spec.strip().lower().startswith("csv:"):
            spec = "csv:" + str(_path(base, f"{path}: master", spec.strip()[4:]))
        try:
            prof = parse_master(spec)
        except InputError as exc:
            raise InputError(f"{path}: master: {exc}") from None
        master, rpm = spec, float(prof.rpm0)
    else:
        rpm = _num(f"{path}: rpm", doc.get("rpm", 600.0))
        try:
            points_per_rev(rpm)
        except InputError as exc:
            raise InputError(f"{path}: rpm: {exc}") from None
    settle = doc.get("settle_cycles")
    settle = None if settle is None else _int(f"{path}: settle_cycles", settle, 1)
    supervision = doc.get("supervision", "reference")
    if supervision not in SUPERVISION:
        raise InputError(f"{path}: supervision: must be one of {', '.join(SUPERVISION)}, found {supervision!r}")

    vary = doc.get("vary", {})
    if not isinstance(vary, dict):
        raise InputError(f"{path}: vary: expected tables like [vary.hydraulics]")
    nominal = load_rig(rig).values
    dists = []
    for section in vary:
        table = vary[section]
        if not isinstance(table, dict):
            raise InputError(f"{path}: vary.{section}: expected a table of parameters, found {table!r}")
        for key, entry in table.items():
            dists.append(_dist(path, section, key, entry, nominal.get(f"{section}_{key}", float("nan"))))
    order = {f"{s}_{k}": i for i, (s, k, *_) in enumerate(PARAMETERS)}
    dists.sort(key=lambda d: order[d.name])
    by = {d.name: d for d in dists}
    fc_hi = by["actuator_f_coulomb"].high if "actuator_f_coulomb" in by else nominal["actuator_f_coulomb"]
    fs_lo = by["actuator_f_static"].low if "actuator_f_static" in by else nominal["actuator_f_static"]
    if fs_lo < fc_hi:
        raise InputError(f"{path}: vary.actuator: f_static can be drawn below f_coulomb "
                         f"({fs_lo:g} N < {fc_hi:g} N); the rig needs f_static >= f_coulomb")
    return Campaign(path, str(doc.get("name", path.stem)), suite, rig, cam, tuple(ctrls),
                    tuple(float(s) for s in scales), tuple(p for p in PLUGIN_NAMES if p in plugins), samples, seed, rpm, settle,
                    supervision, tuple(dists), master)

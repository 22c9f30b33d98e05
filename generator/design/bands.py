"""A suite of operating bands: one set of controllers per band of oil temperature and tool mass.

One controller cannot cover a hydraulic mode that moves by a factor 1.5 over the tolerance spec
and still learn the cam's harmonics through it (docs/robust.md); a band narrow enough in the
conditions that move the mode can.  The machine knows both: the oil temperature is a sensor, the
tool in use is known (its mass).  What is left to drift inside a band (supply, viscous friction,
a few per cent of mass) is what the band's verification draws.

The band spec (TOML, schema "hydracam-bands/1"; examples/bands-drift.toml):

    schema = "hydracam-bands/1"
    ranges = ["A", "F"]                  # the ranges every band carries (default: A-F)
    [[band]]
    name = "t20-m85"                     # letters, digits, '-' and '_'
    oil_temp_c = [20.0, 30.0]            # inclusive condition ranges (deg C, kg); a key left
    mass_kg = [8.075, 9.025]             # out is not bounded
    frf = ["frf/t25-m855.csv"]           # this band's sweeps (relative to the spec file)
    designed_at = ["oil_temp_c=25,mass_kg=8.55"]   # the condition of each sweep, as measured
    [band.frf_by_range]                  # optional: a range designed from other sweeps, e.g.
    A = ["frf/t20-m808.csv", "frf/t28-m903.csv"]   # A over the band's stiffest and softest corners
    memory_frf = ["frf/t20-m808.csv", "frf/t28-m903.csv"]  # optional: the repetitive memory of
                                         # the ranges designed from `frf` is chosen robustly stable
                                         # against these sweeps' plants too (bandmemory.recheck)

`build_banded_suite` designs each band's ranges from its own FRF family (generator.design.suite
build_suite: one store entry per band, so a band designed before is reused) and assembles the
schema hydracam-suite/2 document: controllers keyed "BAND/RANGE", `bands` in the spec's order
(the order the firmware tests them in).
"""
from __future__ import annotations

import hashlib
import re
import tomllib
from pathlib import Path

from generator.core.errors import InputError
from generator.core.suitefile import BAND_KEYS, SCHEMA_BANDS

from .ranges import RANGES

SPEC_SCHEMA = "hydracam-bands/1"
_NAME = re.compile(r"^[A-Za-z0-9_-]{1,24}$")


def _parse_condition(text: str, where: str) -> dict[str, float]:
    out = {}
    for part in (p.strip() for p in str(text).split(",") if p.strip()):
        k, sep, v = part.partition("=")
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise InputError(f"{where}: designed_at {text!r}: expected KEY=VALUE,...") from None
        if not sep:
            raise InputError(f"{where}: designed_at {text!r}: expected KEY=VALUE,...")
    return out


def load_band_spec(path) -> dict:
    """{"path", "ranges", "bands": [{"name", "ranges", "frf": [Path], "designed_at": [str]}]};
    every problem is one InputError naming the file and the place."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read the band spec ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a TOML band spec ({exc})") from None
    if doc.get("schema") != SPEC_SCHEMA:
        raise InputError(f"{path}: schema must be {SPEC_SCHEMA!r}, found {doc.get('schema')!r}")
    unknown = sorted(set(doc) - {"schema", "ranges", "band", "description"})
    if unknown:
        raise InputError(f"{path}: unknown key(s) {', '.join(unknown)} (expected schema, description, ranges, band)")
    names = doc.get("ranges", list(RANGES))
    if not isinstance(names, list) or not names or any(n not in RANGES for n in names) or len(set(names)) != len(names):
        raise InputError(f"{path}: ranges: a list of distinct names of {', '.join(RANGES)}, found {names!r}")
    raw = doc.get("band")
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{path}: needs at least one [[band]]")
    bands, seen = [], set()
    for i, b in enumerate(raw):
        where = f"{path}: band[{i}]"
        if not isinstance(b, dict):
            raise InputError(f"{where}: must be a table")
        extra = sorted(set(b) - {"name", "frf", "designed_at", "frf_by_range", "memory_frf", *BAND_KEYS})
        if extra:
            raise InputError(f"{where}: unknown key(s) {', '.join(extra)} (expected name, frf, designed_at, memory_frf, "
                             f"{', '.join(BAND_KEYS)})")
        name = b.get("name")
        if not isinstance(name, str) or not _NAME.match(name) or name in seen:
            raise InputError(f"{where}: name must be 1-24 letters, digits, '-' or '_', once each; found {name!r}")
        seen.add(name)
        ranges = {}
        for key, unit in BAND_KEYS.items():
            if key not in b:
                continue
            r = b[key]
            if (not isinstance(r, list) or len(r) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                            for x in r) or not r[0] <= r[1]):
                raise InputError(f"{where} ({name}): {key} must be [low, high] in {unit} with low <= high, found {r!r}")
            ranges[key] = [float(r[0]), float(r[1])]
        frf = b.get("frf")
        if not isinstance(frf, list) or not frf or not all(isinstance(f, str) for f in frf):
            raise InputError(f"{where} ({name}): frf must be a non-empty list of FRF CSV files")
        at = b.get("designed_at", [])
        if not isinstance(at, list) or (at and len(at) != len(frf)):
            raise InputError(f"{where} ({name}): designed_at must give one condition per frf file")
        for text in at:
            cond = _parse_condition(text, f"{where} ({name})")
            for key, (lo, hi) in ranges.items():
                if key in cond and not lo <= cond[key] <= hi:
                    raise InputError(f"{where} ({name}): a sweep at {key} = {cond[key]:g} lies outside the "
                                     f"band's [{lo:g}, {hi:g}]")
        by = b.get("frf_by_range", {})
        if (not isinstance(by, dict) or any(r not in names for r in by)
                or any(not isinstance(v, list) or not v or not all(isinstance(f, str) for f in v) for v in by.values())):
            raise InputError(f"{where} ({name}): frf_by_range maps ranges of `ranges` to non-empty lists of FRF files")
        mem = b.get("memory_frf", [])
        if not isinstance(mem, list) or not all(isinstance(f, str) for f in mem):
            raise InputError(f"{where} ({name}): memory_frf must be a list of FRF files")
        bands.append({"name": name, "ranges": ranges, "frf": [(path.parent / f) for f in frf],
                      "memory_frf": [(path.parent / f) for f in mem],
                      "designed_at": [str(t) for t in at],
                      "frf_by_range": {r: [(path.parent / f) for f in v] for r, v in by.items()}})
    return {"path": path, "ranges": list(names), "bands": bands}


def assemble(spec: dict, band_suites: list[dict]) -> dict:
    """The schema hydracam-suite/2 document from each band's one-band suite (without its hash)."""
    first = band_suites[0]
    controllers, bands, timing = {}, [], {}
    for b, s in zip(spec["bands"], band_suites):
        for k in ("sample_time_s", "k_wp", "lvdt", "plugin_n_per_rev"):
            if s.get(k) != first.get(k):
                raise InputError(f"band {b['name']}: its suite's {k} differs from band {spec['bands'][0]['name']}'s")
        keys = {}
        for rng in spec["ranges"]:
            keys[rng] = f"{b['name']}/{rng}"
            controllers[keys[rng]] = s["controllers"][rng]
        bands.append({"name": b["name"], "ranges": b["ranges"], "controllers": keys,
                      "frf": [p.name for p in b["frf"]], "designed_at": b["designed_at"],
                      **({"note": "; ".join([f"{r} from {', '.join(p.name for p in v)}"
                                             for r, v in b["frf_by_range"].items()]
                                            + ([f"memory checked against {', '.join(p.name for p in b['memory_frf'])}"]
                                               if b.get("memory_frf") else []))}
                         if b.get("frf_by_range") or b.get("memory_frf") else {})})
        timing[b["name"]] = s.get("timing")
    return {
        "schema": SCHEMA_BANDS,
        "source": spec["path"].name,
        "frf_sha256": hashlib.sha256("".join(s["frf_sha256"] for s in band_suites).encode()).hexdigest(),
        "sample_time_s": first["sample_time_s"], "k_wp": first.get("k_wp"), "lvdt": first.get("lvdt"),
        "plugin_n_per_rev": first.get("plugin_n_per_rev"),
        "controllers": controllers, "bands": bands, "timing": {"bands": timing},
    }


def build_banded_suite(spec: dict, read_frf, *, seed: int = 0, log=print) -> dict:
    """Design every band of the spec (read_frf(path) -> FrfSet, the CLI's checked reader) and
    assemble the banded suite (see module doc)."""
    from generator.core.frf import family

    from .suite import build_suite
    suites = []
    for i, b in enumerate(spec["bands"]):
        rng = ", ".join(f"{k} {lo:g}-{hi:g}" for k, (lo, hi) in b["ranges"].items()) or "unbounded"
        log(f"band {i + 1}/{len(spec['bands'])} {b['name']} ({rng}): ranges {','.join(spec['ranges'])} "
            f"from {', '.join(p.name for p in b['frf'])}")
        def one(paths, names):
            frfs = [read_frf(p) for p in paths]
            frf = frfs[0] if len(frfs) == 1 else family(frfs, [p.stem for p in paths])
            return build_suite(frf, names=tuple(names), seed=seed)
        s = one(b["frf"], spec["ranges"])
        if b.get("memory_frf"):                 # the memory checked against the band's corners
            from .bandmemory import recheck
            centre = read_frf(b["frf"][0]) if len(b["frf"]) == 1 else None
            if centre is None:
                raise InputError(f"band {b['name']}: memory_frf needs a band designed from one sweep")
            corners = [read_frf(p) for p in b["memory_frf"]]
            for rng in spec["ranges"]:
                if rng in b.get("frf_by_range", {}):
                    continue
                old = s["controllers"][rng]["plugins"]["rc"]["q_name"]
                s = {**s, "controllers": {**s["controllers"], rng: recheck(s["controllers"][rng], rng, centre, corners)}}
                log(f"  band {b['name']}: {rng}'s memory against {', '.join(p.name for p in b['memory_frf'])}: "
                    f"Q {old} -> {s['controllers'][rng]['plugins']['rc']['q_name']}")
        for rng, paths in b.get("frf_by_range", {}).items():     # a range from its own sweeps
            log(f"  band {b['name']}: {rng} from {', '.join(p.name for p in paths)}")
            s = {**s, "controllers": {**s["controllers"], rng: one(paths, [rng])["controllers"][rng]}}
        suites.append(s)
    return assemble(spec, suites)

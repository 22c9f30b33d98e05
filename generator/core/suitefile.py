"""The suite file: schema "hydracam-suite/1", canonical JSON, content hash, load and write.

File layout: keys sorted, "content_hash" = sha256 of the canonical JSON (sorted keys, compact
separators, no NaN) of the document without that field and without "timing" (wall-clock figures
that vary run to run).  Reading a suite needs only the standard library: the supervisor and the
firmware generator load it without importing the design numerics.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from . import records
from .errors import InputError

SCHEMA = "hydracam-suite/1"
SCHEMA_BANDS = "hydracam-suite/2"   # 2: `bands`, controllers per operating band (a /1 suite is one band)
SCHEMAS = (SCHEMA, SCHEMA_BANDS)
# the conditions a band is bounded in: the oil temperature sensor and the tool on the carrier (its
# mass), both known to the machine (sim/conditions.py KEYS names the same quantities)
BAND_KEYS = {"oil_temp_c": "deg C", "mass_kg": "kg"}
CONTROLLER_KEYS = ("range_amplitudes_mm", "break_frequency_rad_s", "rp_peak", "kfb_z", "kfb_sos",
                   "nominal_plant", "wr", "uncertainty", "order_full", "order_kept",
                   "regularisation", "condition_11", "stable", "plugins")


def canonical(doc: dict) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)


def content_hash(doc: dict) -> str:
    body = {k: v for k, v in doc.items() if k not in ("content_hash", "timing")}
    return hashlib.sha256(canonical(body).encode()).hexdigest()


def write_suite(doc: dict, path) -> dict:
    """Adds content_hash and writes atomically (sorted keys)."""
    doc = {k: v for k, v in doc.items() if k != "content_hash"}
    doc["content_hash"] = content_hash(doc)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    return doc


def _check_finite(x, where: str) -> None:
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return
    if isinstance(x, (int, float)):
        if not math.isfinite(x):
            raise InputError(f"{where}: non-finite number")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _check_finite(v, f"{where}[{i}]")
    elif isinstance(x, dict):
        for k, v in x.items():
            _check_finite(v, f"{where}.{k}")


def load_suite(path) -> dict:
    """Read and validate a suite file; every problem is one InputError line naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read suite ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 text file (byte {exc.start}); expected suite JSON") from None
    try:
        doc = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    except ValueError as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: top level must be an object")
    if doc.get("schema") not in SCHEMAS:
        raise InputError(f"{path}: schema must be one of {', '.join(map(repr, SCHEMAS))}, found {doc.get('schema')!r}")
    if doc.get("content_hash") != content_hash(doc):
        raise InputError(f"{path}: content_hash does not match the content (file altered or corrupt)")
    _check_finite(doc, path.name)
    ctrls = doc.get("controllers")
    if not isinstance(ctrls, dict) or not ctrls:
        raise InputError(f"{path}: 'controllers' must be a non-empty object")
    for name, c in ctrls.items():
        missing = [k for k in CONTROLLER_KEYS if not isinstance(c, dict) or k not in c]
        if missing:
            raise InputError(f"{path}: controller {name} lacks {', '.join(missing)}")
        kz = c["kfb_z"]
        if not (isinstance(kz, dict) and kz.get("num") and kz.get("den") and kz.get("dt") == doc.get("sample_time_s")):
            raise InputError(f"{path}: controller {name}: kfb_z needs num, den and dt = sample_time_s")
        if not all(isinstance(s, list) and len(s) == 6 for s in c["kfb_sos"]):
            raise InputError(f"{path}: controller {name}: kfb_sos rows must have 6 coefficients")
        records.check(c, records.Controller, f"{path}: controller {name}")
    records.check({**doc, "controllers": {}}, records.Suite, str(path))
    check_bands(doc, str(path))
    return doc


def check_bands(doc: dict, where: str) -> None:
    """A /2 suite's bands: named once each, ranges of BAND_KEYS with low <= high, every band the same
    range names, each naming controllers of the suite, every controller in one band; a /1 suite has none."""
    bands = doc.get("bands")
    if doc.get("schema") == SCHEMA:
        if bands is not None:
            raise InputError(f"{where}: 'bands' needs schema {SCHEMA_BANDS!r}")
        return
    if not isinstance(bands, list) or not bands:
        raise InputError(f"{where}: schema {SCHEMA_BANDS} needs a non-empty 'bands' list")
    seen, used = set(), {}
    first = None
    for i, b in enumerate(bands):
        rec = records.check(b, records.Band, f"{where}: bands[{i}]")
        if rec.name in seen or not rec.name.strip():
            raise InputError(f"{where}: bands[{i}]: band name {rec.name!r} empty or given twice")
        seen.add(rec.name)
        for key, (lo, hi) in rec.ranges.items():
            if key not in BAND_KEYS:
                raise InputError(f"{where}: band {rec.name}: unknown condition {key!r} (expected {', '.join(BAND_KEYS)})")
            if not lo <= hi:
                raise InputError(f"{where}: band {rec.name}: {key} range [{lo:g}, {hi:g}] is empty")
        if first is None:
            first = sorted(rec.controllers)
        elif sorted(rec.controllers) != first:
            raise InputError(f"{where}: band {rec.name} has ranges {sorted(rec.controllers)}, band "
                             f"{bands[0]['name']} {first}: every band carries the same ranges")
        for rng, key in rec.controllers.items():
            if key not in doc["controllers"]:
                raise InputError(f"{where}: band {rec.name}: controller {key!r} ({rng}) is not in the suite")
            if key in used:
                raise InputError(f"{where}: controller {key!r} is in bands {used[key]} and {rec.name}")
            used[key] = rec.name
    extra = sorted(set(doc["controllers"]) - set(used))
    if extra:
        raise InputError(f"{where}: controllers {', '.join(extra)} belong to no band")


def bands(doc: dict) -> list[dict]:
    """The suite's bands; a /1 suite is one band, "design", unbounded (it records no condition
    ranges: it claims nothing about the condition, and every condition selects it), its
    controllers by their own names."""
    if doc.get("bands"):
        return [dict(b) for b in doc["bands"]]
    return [{"name": "design", "ranges": {}, "controllers": {n: n for n in doc["controllers"]},
             "note": "a one-condition suite (schema hydracam-suite/1): no condition ranges recorded"}]


def band_of(band_list: list[dict], cond: dict) -> dict | None:
    """The first band whose every range holds the condition (keys of BAND_KEYS; a bounded key the
    condition does not give does not hold), or None: the condition is outside every band."""
    for b in band_list:
        if all(k in cond and lo <= cond[k] <= hi for k, (lo, hi) in b.get("ranges", {}).items()):
            return b
    return None


def band_suite(doc: dict, band: dict) -> dict:
    """One band of a suite as a one-band (/1) suite document: its controllers by their range names
    (what one band's firmware runs), with its own content hash."""
    out = {k: v for k, v in doc.items() if k not in ("bands", "content_hash", "timing")}
    out["schema"] = SCHEMA
    out["controllers"] = {rng: doc["controllers"][key] for rng, key in band["controllers"].items()}
    out["source"] = f"{doc.get('source', '')} band {band['name']}".strip()
    out["content_hash"] = content_hash(out)
    return out


def suite_record(doc: dict) -> records.Suite:
    """The typed record of a loaded (checked) suite document."""
    return records.check(doc, records.Suite, "suite")

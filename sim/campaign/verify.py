"""Proof before firmware ships: a designed suite against its tolerance spec.

`verify_suite` runs the tolerance campaign (a campaign file, examples/campaign-drift.toml by
default: oil 20-60 C, tool mass, supply) on the suite with the campaign machinery (Dask, seeded,
Parquet; sim.campaign.runner), then the corner rigs of issue 25's table (CORNERS: one rig-file
change at a time, each well inside its catalogue class) for F at every scale of the spec, and
judges the criteria:

* every controller of the spec (those the firmware's automatic selection offers at its scales,
  and F) is stable on 100 % of the drawn rigs at each scale;
* F meets the paper's full-scale figures (Table III: 26 / 6.8 / 4.6 um) on at least
  MEETS_PAPER_SHARE of them;
* F is stable on every corner rig at every scale.

"Stable" is the campaign's status "ok": no divergence, fault or limit cycle, and an error within
sim.verdicts.ERROR_FACTOR of what the nominal model predicts (eq. 21).  The verification file
(JSON, schema hydracam-verification/1) carries the suite's content hash, the spec's identity, each
criterion with its figure, the corner rows and `passed`; `hydracam generate` reads it.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

SCHEMA = "hydracam-verification/1"
DEFAULT_SPEC = Path(__file__).resolve().parents[2] / "examples" / "campaign-drift.toml"
MEETS_PAPER_SHARE = 0.95
STABLE_SHARE = 1.0
PAPER_CONTROLLER = "F"
TARGET = "generic-f32"      # the build that ships: the float32 firmware a Cortex-M4F runs, bit for bit

# issue 25's table: (label, physical cause, {rig value: factor of the nominal rig's value})
CORNERS = (
    ("none", "the nominal rig", {}),
    ("mass -10 %", "a lighter tool", {"actuator_mass": 0.9}),
    ("bulk modulus +10 %", "less entrained air", {"hydraulics_beta": 1.1}),
    ("bulk modulus +20 %", "colder oil, less air", {"hydraulics_beta": 1.2}),
    ("bulk modulus -20 %", "warm oil, more air", {"hydraulics_beta": 0.8}),
    ("mass -10 % and bulk modulus +10 %", "both", {"actuator_mass": 0.9, "hydraulics_beta": 1.1}),
)


def verification_path(suite_path) -> Path:
    """Where `hydracam verify` writes, and `hydracam generate` looks for, a suite's verification."""
    p = Path(suite_path)
    return p.with_name(p.stem + ".verify.json")


def in_spec(values: dict, dists, rig) -> bool:
    """The corner rig (the rig file's values with `values` changed) lies inside the spec: every
    varied parameter within its range, every other one at the rig file's value."""
    by = {d.name: d for d in dists}
    for k, v in values.items():
        if k not in by and abs(v - rig.values[k]) > 1e-12 * abs(rig.values[k]):
            return False
    for name, d in by.items():
        v = values.get(name, rig.values[name])
        if not d.low * (1 - 1e-12) <= v <= d.high * (1 + 1e-12):
            return False
    return True


def corner_rows(suite: dict, rig, cam, scales, rpm: float, controller: str = PAPER_CONTROLLER,
                log=print, dists=None, target: str = TARGET) -> list[dict]:
    """F (all plug-ins, C engine of `target`, noise seed 0) on each corner rig at each scale, with
    its band's F in a banded suite (the corner's condition selects the band, as on the board);
    "in_spec" says whether the corner lies inside the spec's ranges (dists; None: all do)."""
    from generator.core.suitefile import band_of, band_suite, bands
    from sim.conditions import condition_model, label as cond_label, sensed
    from sim.boards.emulator import run_case_c
    from sim.experiments.tracking import TrackingCase

    rows = []
    band_list = bands(suite) if suite.get("bands") else []
    for label, cause, change in CORNERS:
        values = {k: rig.values[k] * f for k, f in change.items()}
        inside = dists is None or in_spec(values, dists, rig)
        params = rig.with_values(**values) if values else rig
        run_suite, band_name, cond = suite, "", {}
        if band_list:
            cond = sensed(condition_model(rig), params.values)
            band = band_of(band_list, cond)
            band_name = band["name"] if band else ""
            run_suite = band_suite(suite, band) if band else None
        for scale in scales:
            if run_suite is None:
                rows.append({"row": label, "cause": cause, "change": change, "controller": controller,
                             "scale": float(scale), "status": "no band",
                             "reason": f"condition {cond_label(cond)} is outside every band", "band": "",
                             "max_um": None, "rms_um": None, "size_max_um": None, "size_rms_um": None,
                             "predicted_rms_um": None, "in_spec": inside})
                log(f"  corner {label} ({cause}), {controller} x{scale:g}: {describe_row(rows[-1])}")
                continue
            res = run_case_c(run_suite, TrackingCase(controller, float(scale), ("fb", "rc", "ff"), 0, rpm), params,
                             cam, target=target)
            size = res.get("size") or {}
            status = ("fault" if res.get("fault") else "failed" if res.get("failed")
                      else "unstable" if res["unstable"] else "ok")
            m = res.get("metrics") or {}
            row = {"row": label, "cause": cause, "change": change, "controller": controller, "scale": float(scale),
                   "status": status, "reason": res.get("reason") or "",
                   "max_um": m.get("max_um"), "rms_um": m.get("rms_um"),
                   "size_max_um": size.get("size_max_um"), "size_rms_um": size.get("size_rms_um"),
                   "predicted_rms_um": res.get("predicted_rms_um"), "in_spec": inside, "band": band_name}
            rows.append(row)
            log(f"  corner {label} ({cause}), {controller}{' of band ' + band_name if band_name else ''} "
                f"x{scale:g}: {describe_row(row)}"
                + ("" if inside else " (outside the spec's ranges: reported, not required)"))
    return rows


def describe_row(row: dict) -> str:
    if row["status"] == "ok":
        return f"stable, {row['max_um']:.1f} / {row['rms_um']:.2f} um max / RMS"
    if row["status"] == "no band":
        return f"no band: {row['reason']}"
    size = "" if row.get("size_rms_um") is None else f" ({row['size_max_um']:.0f} / {row['size_rms_um']:.0f} um max / RMS)"
    return f"{row['status']}: {row['reason']}{size}"


def auto_choice(suite: dict, cam, rpm: float, scales) -> dict:
    """{scale: the controller the firmware's automatic selection runs at that scale}
    (generator.codegen.selection over every controller of the suite, from none in use)."""
    from generator.codegen import fwmodel, selection
    from generator.core.cam import CamReference

    if suite.get("bands"):                # every band carries the same ranges: the choice is a range name
        from generator.core.suitefile import band_suite, bands
        suite = band_suite(suite, bands(suite)[0])
    names = fwmodel.controller_order(suite["controllers"], "all")
    sel = selection.build_selection(suite["controllers"], names, CamReference(cam, rpm=rpm).samples)
    return {float(s): names[selection.select(sel, -1, float(s))[0]] for s in scales}


def judge(summary: dict, corners: list[dict], auto: dict | None = None) -> list[dict]:
    """The criteria, each {"what", "figure", "holds"}: F at every scale and the automatic
    selection's controller at each scale (auto: {scale: name}; None: every group) stable on every
    rig, F's full-scale figures, the corner rigs."""
    out = []
    have = {(g["controller"], g["scale"]) for g in summary["groups"]}
    for scale, name in sorted((auto or {}).items()):
        if (name, scale) not in have:
            out.append({"what": f"{name} (auto's choice at x{scale:g}) in the campaign", "figure": 0.0,
                        "holds": False})
    for g in summary["groups"]:
        if auto is not None and g["controller"] != PAPER_CONTROLLER and auto.get(g["scale"]) != g["controller"]:
            continue                          # reported, not required: auto does not run it at this scale
        share = g["stable_fraction"] or 0.0
        out.append({"what": f"{g['controller']} x{g['scale']:g} stable on {STABLE_SHARE:.0%} of {g['n']} rigs",
                    "figure": share, "holds": share >= STABLE_SHARE})
        if g["controller"] == PAPER_CONTROLLER and g["scale"] == 1.0:
            meets = g["meets_paper_fraction"] or 0.0
            out.append({"what": f"F x1 meets the paper's full-scale figures on >= {MEETS_PAPER_SHARE:.0%} of rigs",
                        "figure": meets, "holds": meets >= MEETS_PAPER_SHARE})
    req = [r for r in corners if r.get("in_spec", True)]
    bad = [f"{r['row']} x{r['scale']:g}" for r in req if r["status"] != "ok"]
    n_rows = len({r["row"] for r in req})
    out.append({"what": f"F stable on the {n_rows} corner rigs inside the spec at every scale",
                "figure": (len(req) - len(bad)) / len(req) if req else 1.0, "holds": not bad,
                "failing": bad})
    return out


def verify_suite(suite_path, spec_path=None, out_dir=None, samples: int | None = None, workers: int | None = 1,
                 scheduler: str | None = None, show_progress: bool = True, log=print) -> dict:
    """Run the tolerance campaign and the corner rows on the suite; write and return the
    verification document (see the module docstring)."""
    from generator.core.errors import InputError

    from sim.campaign.runner import prepare, run_campaign
    from sim.campaign.spec import load_campaign
    from sim.campaign.store import Store
    from sim.campaign.summary import summarize, write_report

    suite_path = Path(suite_path)
    spec_path = Path(spec_path) if spec_path else DEFAULT_SPEC
    c = replace(load_campaign(spec_path), suite=suite_path)
    if samples is not None:
        if samples < 1:
            raise InputError(f"--samples: at least 1, got {samples}")
        c = replace(c, samples=int(samples))
    if c.master is not None:
        raise InputError(f"{spec_path}: master: a tolerance spec runs the paper's constant rpm (its corner rigs "
                         "and Table III figures are at one speed); run a master profile with `hydracam campaign`")
    if PAPER_CONTROLLER not in c.controllers:
        raise InputError(f"{spec_path}: controllers: a tolerance spec must run {PAPER_CONTROLLER} "
                         f"(the paper's figures are F's), found {list(c.controllers)}")
    inp = prepare(c, TARGET)
    out = Path(out_dir) if out_dir else suite_path.parent / f"verify-{inp.identity}"
    info = run_campaign(c, out, scheduler, workers, show_progress=show_progress, log=log, target=TARGET)
    if info["interrupted"] or info["failed"]:
        from generator.core.errors import NumericalError
        raise NumericalError(f"the tolerance campaign did not complete ({info['failed']} cases given up, "
                             f"interrupted: {info['interrupted']}); run the same command to resume")
    store = Store(out, inp.manifest)
    table = store.read()
    summary = summarize(table, store.manifest)
    report = write_report(table, summary, out)
    log(f"corner rigs of issue 25 ({len(CORNERS)} rows x {len(c.scales)} scales, {PAPER_CONTROLLER}):")
    corners = corner_rows(inp.suite, inp.rig, inp.cam, c.scales, c.rpm, log=log, dists=c.dists)
    criteria = judge(summary, corners, auto_choice(inp.suite, inp.cam, c.rpm, c.scales))
    per_band = band_groups(table, store.manifest, inp) if inp.payload.get("bands") else []
    doc = {"schema": SCHEMA, "suite": str(suite_path), "suite_hash": inp.suite.get("content_hash"),
           "spec": str(spec_path), "campaign_identity": inp.identity, "samples": c.samples, "seed": c.seed,
           "controllers": list(c.controllers), "scales": list(c.scales), "results": str(out),
           "report": str(report),
           "groups": [{k: g[k] for k in ("controller", "scale", "n", "status", "stable_fraction",
                                         "meets_paper_fraction", "paper_target_um", "worst", "percentiles_um")}
                      for g in summary["groups"]],
           "corners": corners, "criteria": criteria, "passed": all(x["holds"] for x in criteria),
           "target": TARGET, "bands": per_band}
    path = verification_path(suite_path)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)
    doc["path"] = str(path)
    return doc


def band_groups(table, manifest: dict, inp) -> list[dict]:
    """Per band of a banded suite: its ranges, the rigs the condition put in it, and the
    campaign's groups (controller x scale) over those rigs; rigs outside every band last."""
    import numpy as np

    from sim.campaign.runner import case_band
    from sim.campaign.summary import summarize
    params = manifest["parameters"]
    cols = {p: table.column(p).to_pylist() for p in params}
    names = []
    for i in range(table.num_rows):
        values = {**inp.rig.values, **{p: cols[p][i] for p in params}}
        band, _ = case_band(inp.payload, values)
        names.append(band["name"] if band else "")
    names = np.array(names, dtype=object)
    out = []
    for b in inp.payload["bands"] + [{"name": "", "ranges": {}}]:
        idx = np.flatnonzero(names == b["name"])
        if not idx.size:
            continue
        sub = summarize(table.take(idx), manifest)
        out.append({"band": b["name"] or "(outside every band)", "ranges": b["ranges"],
                    "n_cases": int(idx.size),
                    "groups": [{k: g[k] for k in ("controller", "scale", "n", "stable_fraction",
                                                  "meets_paper_fraction", "percentiles_um")}
                               for g in sub["groups"]]})
    return out


def format_bands(doc: dict) -> list[str]:
    """Lines of the per-band table of a verification (empty for a one-band suite)."""
    lines = []
    for b in doc.get("bands") or []:
        rng = ", ".join(f"{k} {lo:g}-{hi:g}" for k, (lo, hi) in b["ranges"].items())
        cells = []
        for g in b["groups"]:
            st = "-" if g["stable_fraction"] is None else f"{g['stable_fraction']:.0%}"
            mp = ("" if g["controller"] != PAPER_CONTROLLER or g["scale"] != 1.0 or g["meets_paper_fraction"] is None
                  else f", meets the paper {g['meets_paper_fraction']:.0%}")
            cells.append(f"{g['controller']} x{g['scale']:g} stable {st} of {g['n']}{mp}")
        lines.append(f"  band {b['band']}{' (' + rng + ')' if rng else ''}: " + "; ".join(cells))
    return lines


def load_verification(path, suite: dict) -> dict:
    """A verification file, checked to belong to this suite (InputError otherwise)."""
    from generator.core.errors import InputError
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError(f"{p}: no verification of this suite (run `hydracam verify --suite SUITE`, "
                         "or pass --unverified to generate firmware without one)") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: cannot read the verification ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise InputError(f"{p}: not a verification file (schema {SCHEMA!r})")
    if doc.get("suite_hash") != suite.get("content_hash"):
        raise InputError(f"{p}: verification of suite {str(doc.get('suite_hash'))[:12]}, not of this suite "
                         f"{str(suite.get('content_hash'))[:12]}: run `hydracam verify` again")
    return doc


def failed_criteria(doc: dict) -> list[str]:
    """One phrase per criterion that does not hold, with its figure."""
    out = []
    for x in doc.get("criteria", []):
        if not x["holds"]:
            extra = f" ({', '.join(x['failing'])})" if x.get("failing") else ""
            out.append(f"{x['what']}: {x['figure']:.0%}{extra}")
    return out

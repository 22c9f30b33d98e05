"""The README and docs/*.md are what `hydracam docs` renders from docs/figures.json (no design, no run)."""
import copy
import json
from pathlib import Path

import jinja2
import pytest

from generator.reporting import docs

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def figures():
    return json.loads(docs.FIGURES.read_text())


def test_committed_pages_equal_a_fresh_render(figures):
    stale = docs.stale_pages(figures)
    assert not stale, (f"{stale} differ from a fresh render of docs/figures.json: edit docs/src/*.md.j2 "
                       f"(or re-collect the figures), then run `hydracam docs --render-only`")


def test_figures_file_is_what_collect_writes(figures):
    assert figures["schema"] == docs.SCHEMA
    assert docs.FIGURES.read_text() == docs.dumps(figures)       # sorted keys, the one serialisation
    assert figures["recorded"] == json.loads(docs.RECORDED.read_text())
    assert figures["derived"] == docs.derived(figures)
    assert figures["paper"] == docs.paper_section()
    # the sources named in it are hashed, and timings carry their machine and date
    assert figures["sources"]["demo"]["table3.json"]["sha256"]
    for sec in ("demo", "bench"):
        assert figures[sec]["date"] and figures[sec]["machine"]["cpus"]


def test_readme_is_a_landing_page():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200, len(lines)
    text = "\n".join(lines)
    for page in ("design", "rig", "results", "firmware", "operation", "pil", "campaign", "benchmarks", "known-gaps"):
        assert f"(docs/{page}.md)" in text


def test_every_template_is_a_page():
    assert {p.name for p in docs.SRC.glob("*.md.j2")} == set(docs.PAGES)
    assert all((ROOT / out).exists() for out in docs.PAGES.values())


def test_hand_copied_figures_that_drifted_are_gone():
    """The three figures issue 27 found drifted (hand-typed in two places): now one rendered value each."""
    texts = {p: p.read_text() for p in [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), ROOT / "tests" / "test_demo.py"]}
    for p, t in texts.items():
        assert "470 instead of 439" not in t and "110-130x" not in t and "about 40 s" not in t, p


def test_a_missing_figure_fails_the_render(figures):
    broken = copy.deepcopy(figures)
    del broken["table3"]["F"]["1"]
    with pytest.raises(jinja2.UndefinedError):
        docs.render_all(broken)


def test_the_drift_comparison_can_fail(figures):
    """compare_deterministic accepts the stored figures and rejects each kind of drift."""
    stored = {k: figures[k] for k in ("table1", "table2", "table3")}
    assert docs.compare_deterministic(stored, copy.deepcopy(stored)) == []

    def drifted(path, factor):
        fresh = copy.deepcopy(stored)
        node = fresh
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = node[path[-1]] * factor
        return docs.compare_deterministic(stored, fresh)

    assert drifted(("table1", "F", "inv_tau"), 1.005) == []                    # within one bisection bracket
    assert drifted(("table1", "F", "inv_tau"), 1.03)                           # three brackets off
    assert drifted(("table2", "A", "4"), 1.5)
    f_full = stored["table3"]["F"]["1"]["long"]
    tol = docs.T3_SIGMAS * 2 ** 0.5 * f_full["rms_se"] + docs.T3_REL * f_full["rms_mean"]
    assert drifted(("table3", "F", "1", "long", "rms_mean"), 1 + 0.5 * tol / f_full["rms_mean"]) == []
    assert drifted(("table3", "F", "1", "long", "rms_mean"), 1 + 2 * tol / f_full["rms_mean"])
    fresh = copy.deepcopy(stored)
    fresh["table3"]["A"]["0.1"]["unstable"] = not fresh["table3"]["A"]["0.1"]["unstable"]
    assert docs.compare_deterministic(stored, fresh)


def test_a_marginal_plug_in_choice_is_noted_not_failed(figures):
    """A repetitive plug-in chosen within RC_MARGINAL of its stability bound may be chosen otherwise
    after a rounding-level change: that controller's Table III is then another design's and is
    not compared (said in the notes); a non-marginal change of choice fails."""
    stored = {k: copy.deepcopy(figures[k]) for k in ("table1", "table2", "table3")}
    fresh = copy.deepcopy(stored)
    name = min(stored["table1"], key=lambda n: stored["table1"][n]["rc_margin"])
    fresh["table1"][name]["k_r"] = 0.123
    fresh["table3"][name]["1"]["long"]["rms_mean"] *= 3
    stored["table1"][name]["rc_margin"] = docs.RC_MARGINAL / 2
    notes = []
    assert docs.compare_deterministic(stored, fresh, notes) == []
    assert len(notes) == 1 and name in notes[0]
    stored["table1"][name]["rc_margin"] = fresh["table1"][name]["rc_margin"] = 2 * docs.RC_MARGINAL
    bad = docs.compare_deterministic(stored, fresh)
    assert any("repetitive plug-in" in b for b in bad) and any("Table III" in b for b in bad)

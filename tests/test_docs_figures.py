"""The deterministic figures of docs/figures.json (Tables I-III, seed 0) are what the pipeline gives now.

The pipeline is `make demo`'s (tests/conftest.py, pipeline_suite): the session's seed-0 measurement written to and
read from the FRF CSV (12 digits, as `hydracam measure` writes it and `hydracam design --frf`
reads it), designed, validated, and Table III through the generated C.  The comparison allows
what is not deterministic across machines and rounding (generator/reporting/docs.py says why each
tolerance is what it is): 1/tau to one bisection bracket, Table III to the long-run means'
standard errors; which cells are unstable, the repetitive plug-in's choice and column 2 (away from
a marginal point) must agree exactly.
"""
import json

import pytest

from generator.reporting import docs


@pytest.fixture(scope="module")
def stored():
    return json.loads(docs.FIGURES.read_text())


@pytest.fixture(scope="module")
def fresh(pipeline_suite):
    from sim.experiments.table3 import run_table3_cases, table3_cases
    from sim.experiments.validate_suite import validate_suite

    from generator.reporting.tables import is_table3_cell
    doc, path = pipeline_suite
    names = list(doc["controllers"])
    val = validate_suite(path, names, None, 0, jobs=2, show_progress=False)
    cases = [c for c in table3_cases(names, docs.SCALES, 0) if c.plugins == ("fb", "rc", "ff")]
    rows = run_table3_cases(path, cases, None, None, "c", jobs=2, show_progress=False)
    return docs.deterministic(doc, val, [r for r in rows if is_table3_cell(r)])


@pytest.fixture(scope="module")
def comparison(stored, fresh):
    notes = []
    bad = docs.compare_deterministic(stored, fresh, notes)
    for n in notes:
        print(n)
    return bad


def _only(bad, prefix):
    return [b for b in bad if b.startswith(prefix)]


def test_table1_as_committed(comparison):
    assert not _only(comparison, "Table I "), "\n".join(comparison)


def test_table2_as_committed(comparison):
    assert not _only(comparison, "Table II "), "\n".join(comparison)


def test_table3_as_committed(stored, fresh, comparison):
    assert not _only(comparison, "Table III "), "\n".join(comparison)
    assert {n: sorted(c) for n, c in fresh["table3"].items()} == {n: sorted(c) for n, c in stored["table3"].items()}

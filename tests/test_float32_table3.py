"""Table III on the float32 build (generic-f32: what the Cortex-M4F computes, bit for bit) against
the double host build, every cell of the default suite (issue 26): the 50-cycle means of max, RMS
and cycle-to-cycle error within 5 %, or, where a cell sits on its noise floor, within two
standard errors of the difference of the means.  60 runs of about 60 cycles each."""
import pytest
from scipy.stats import norm

from generator.core.metrics_long import long_means_disagree
from generator.core.paper import SCALES

REL = 0.05
# Two standard errors per figure was a 5 % false-alarm rate for each of the 90 figures (30 cells x
# max, RMS, c2c) whose 50-cycle means two independent noise paths give: the test flipped with the
# noise (measured 2026-12-18 after the learning-gain rule: A x1 RMS 5.453 double vs 5.163 float32,
# 5.6 % and 2.06 SE apart, every other figure within).  The family of 90 at a 5 % false-alarm rate
# in all (Bonferroni, two-sided): each figure beyond 5 % and beyond the normal quantile of 1 - 0.05 /
# (2 x 90), 3.45 standard errors.  A real float32 defect (a cell unstable, or a figure off by many
# SE) still fails; test_long_means_disagree_flags_what_it_should keeps the rule's own check at 2 SE.
N_FIGURES = 30 * 3
K_SE = float(norm.isf(0.05 / (2 * N_FIGURES)))


@pytest.fixture(scope="module")
def both_builds(pipeline_suite):
    """The suite `make demo` ships (tests/conftest.py): the same store cells as the demo's Table III
    (c-f32) and the figures test's (c), made once for the three."""
    from sim.experiments.table3 import run_table3_cases, table3_cases
    cases = [c for c in table3_cases(list("ABCDEF"), SCALES) if c.plugins == ("fb", "rc", "ff")
             and c.controller in "ABCDEF"]
    return {engine: run_table3_cases(pipeline_suite[1], cases, engine=engine, show_progress=False)
            for engine in ("c", "c-f32")}


def test_float32_build_holds_to_double_on_every_table3_cell(both_builds):
    bad = []
    assert 3 * len(both_builds["c"]) == N_FIGURES and 3.4 < K_SE < 3.5
    for dbl, f32 in zip(both_builds["c"], both_builds["c-f32"]):
        label = f"{dbl['case']['controller']} x{dbl['case']['scale']:g}"
        assert dbl["case"] == f32["case"]
        assert not dbl["unstable"], f"{label}: double build {dbl['reason']}"
        if f32["unstable"]:
            bad.append(f"{label}: float32 build {f32['reason']}")
            continue
        bad += [f"{label}: {m}" for m in long_means_disagree(dbl["long"], f32["long"], REL, K_SE)]
    assert not bad, "; ".join(bad)


def test_long_means_disagree_flags_what_it_should():
    dbl = {"max_um_mean": 10.0, "max_um_se": 0.1, "rms_um_mean": 1.0, "rms_um_se": 0.05,
           "c2c_um_mean": 1.0, "c2c_um_se": 0.2}
    assert long_means_disagree(dbl, dict(dbl)) == []
    off = {**dbl, "max_um_mean": 11.0, "rms_um_mean": 1.08, "c2c_um_mean": 1.3}
    # max: 10 % and 7 SE off; rms: 8 % but within 2 SE (noise floor); c2c: 30 % but within 2 SE
    assert [m.split()[0] for m in long_means_disagree(dbl, off)] == ["max"]

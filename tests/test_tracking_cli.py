"""Cam tracking on the default rig with the default suite: CLI contract and the paper's pattern."""
import json

import pytest

from generator.cli import main
from sim.experiments.table3 import METRIC_KEYS, table3_cases
from generator.reference.controllers import BASELINE
from sim.experiments.tracking import TrackingCase, run_case


def test_track_json_has_the_six_metrics(default_suite_file, capsys):
    assert main(["track", "--suite", str(default_suite_file), "--controller", "F", "--scale", "0.1",
                 "--json", "--settle-cycles", "10"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == set(METRIC_KEYS) | {"saturation"}
    assert all(out[k] >= 0 for k in METRIC_KEYS)
    assert set(out["saturation"]) == {"load_pressure", "cavitation", "current", "spool_stroke", "samples"}
    assert all(0 <= out["saturation"][k] <= 1 for k in ("load_pressure", "cavitation", "current", "spool_stroke"))


@pytest.mark.parametrize("argv, needle", [
    (["--controller", "G"], "not in the suite"),
    (["--controller", "F", "--scale", "1.5"], "(0, 1]"),
    (["--controller", "F", "--plugins", "rc"], "including fb"),
    (["--controller", "F", "--rpm", "700"], "whole number"),
])
def test_track_refuses_bad_arguments(default_suite_file, capsys, argv, needle):
    assert main(["track", "--suite", str(default_suite_file), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_table3_has_every_case_baseline_and_ablations():
    cases = table3_cases(list("ABCDEF"), (0.1, 0.3, 0.5, 0.75, 1.0))
    assert len(cases) == 30 + 1 + 6
    assert TrackingCase(BASELINE, 1.0, ("rc",)) in cases
    assert TrackingCase("F", 1.0, ("fb", "rc")) in cases


def test_plugins_do_their_jobs_at_full_scale(default_suite):
    """Repetitive control removes most of the feedback-only error; ZPETC improves F."""
    rms = {p: run_case(default_suite, TrackingCase("F", 1.0, p, settle_cycles=30))["metrics"]["rms_um"]
           for p in (("fb",), ("fb", "ff"), ("fb", "rc", "ff"))}
    assert rms[("fb", "rc", "ff")] < rms[("fb",)] / 10
    assert rms[("fb", "ff")] < rms[("fb",)] / 3


def test_same_seed_same_numbers(default_suite):
    a = run_case(default_suite, TrackingCase("A", 0.3, settle_cycles=5, seed=4))["metrics"]
    b = run_case(default_suite, TrackingCase("A", 0.3, settle_cycles=5, seed=4))["metrics"]
    c = run_case(default_suite, TrackingCase("A", 0.3, settle_cycles=5, seed=5))["metrics"]
    assert a == b and a != c

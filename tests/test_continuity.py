"""A design continuous in its data (issue 26): the default FRF perturbed by 1e-9 relative (another
machine's rounding, two seeded draws) and within its own standard errors (another measurement),
designed again, gives the same controller, and the float32 build of each tracks the cam alike.

Range F only (the widest range, six amplitudes, the split repetitive design with 1/B^+ sections):
four designs and eight closed-loop runs (50-cycle means), about 3 min of CPU."""
import numpy as np
import pytest

from generator.design.suite import design_range

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")

NAME = "F"
DRAWS = {"1e-9 #1": (1, 1e-9), "1e-9 #2": (2, 1e-9), "std_err #1": (1, None)}
GRID_Z = np.exp(1j * np.linspace(1e-3, 0.999 * np.pi, 1500))


def _k(rec):
    k = rec["kfb_z"]
    return np.polyval(k["num"], GRID_Z) / np.polyval(k["den"], GRID_Z)


def _mt(rec):
    from generator.design.repetitive import design_from_json
    des = design_from_json(rec["plugins"]["rc"])
    w = np.angle(GRID_Z)
    return des.m(w) * des.q(w) * des.t_o(w)


@pytest.fixture(scope="module")
def designs(default_frf):
    out = {"base": design_range(default_frf, NAME, log=lambda m: None)}
    for label, (seed, rel) in DRAWS.items():
        out[label] = design_range(default_frf.perturbed(seed, rel), NAME, log=lambda m: None)
    return out


@pytest.mark.parametrize("label", [k for k, v in DRAWS.items() if v[1] is not None])
def test_rounding_sized_perturbation_gives_the_same_controller(designs, label):
    base, d = designs["base"], designs[label]
    assert d["break_frequency_rad_s"] == pytest.approx(base["break_frequency_rad_s"], rel=1e-6)
    assert (d["order_full"], d["order_kept"]) == (base["order_full"], base["order_kept"])
    assert d["plugins"]["rc"]["q_name"] == base["plugins"]["rc"]["q_name"]
    assert len(d["plugins"]["rc"]["b_plus"]) == len(base["plugins"]["rc"]["b_plus"])
    assert d["rp_peak"] == pytest.approx(base["rp_peak"], abs=1e-5)
    # the controller itself, not only its figures: before GAMMA_BACKOFF it moved by 0.26 %
    assert np.max(np.abs(_k(d) / _k(base) - 1)) < 1e-5
    assert np.max(np.abs(_mt(d) - _mt(base))) < 1e-5


def test_measurement_sized_perturbation_moves_table_i_by_under_one_percent(designs):
    base, d = designs["base"], designs["std_err #1"]
    assert d["break_frequency_rad_s"] == pytest.approx(base["break_frequency_rad_s"], rel=0.01)
    assert 0 < d["rp_peak"] < 1


def _suite(rec: dict) -> dict:
    from generator.core.suitefile import SCHEMA, content_hash
    doc = {"schema": SCHEMA, "sample_time_s": 0.0005, "controllers": {NAME: rec}}
    doc["content_hash"] = content_hash(doc)
    return doc


CASE_ARGS = (NAME, 1.0, ("fb", "rc", "ff"))


def _run(rec: dict, target: str) -> dict:
    """F at full scale on one build, with the 50-cycle means (the five-cycle figures right after
    steady state wander by 10-25 % between runs that the long means resolve to 2 %)."""
    from generator.core.metrics_long import LONG_CYCLES
    from sim.boards.emulator import run_case_c
    from sim.experiments.tracking import TrackingCase
    res = run_case_c(_suite(rec), TrackingCase(*CASE_ARGS, seed=0, long_cycles=LONG_CYCLES), target=target)
    assert not res["unstable"], f"{target}: {res['reason']}"
    return res["long"]


@pytest.fixture(scope="module")
def runs(designs):
    return {(label, target): _run(rec, target) for label, rec in designs.items()
            for target in ("host", "generic-f32")}


@pytest.mark.parametrize("label", ["base", *DRAWS])
def test_float32_build_of_each_design_tracks_like_its_double_build(runs, label):
    """F at full scale, fb + rc + ff: the float32 build (what the M4F runs) against the double
    build of the same design, 50-cycle means within 5 % or 2 standard errors."""
    from generator.core.metrics_long import long_means_disagree
    assert long_means_disagree(runs[(label, "host")], runs[(label, "generic-f32")]) == []


@pytest.mark.parametrize("label", list(DRAWS))
def test_perturbed_design_tracks_like_the_design(runs, label):
    """The double build of each perturbed design against the unperturbed one: the same figures
    (for the standard-error draw, whose Q may differ, within 5 % or 2 standard errors too)."""
    from generator.core.metrics_long import long_means_disagree
    assert long_means_disagree(runs[("base", "host")], runs[(label, "host")]) == []

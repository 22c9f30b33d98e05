"""Campaign files: validation on load (one line, exit 2) and the seeded draws."""
import numpy as np
import pytest

from generator.cli import main
from sim.campaign.draw import all_cases, draw_sample
from sim.campaign.spec import load_campaign
from generator.core.errors import InputError
from sim.rigparams import load_rig

HEAD = '''schema = "hydracam-campaign/1"
suite = "suite.json"
controllers = ["F", "A"]
scales = [1.0, 0.1]
samples = {samples}
seed = {seed}
'''
VARY = '''[vary.hydraulics]
p_supply = { dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }
beta = { dist = "normal", kind = "absolute", mean = 0.8e9, std = 0.05e9, low = 0.7e9, high = 0.9e9 }
[vary.actuator]
mass = { dist = "uniform", kind = "absolute", low = 8.5, high = 10.5 }
'''


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_file_resolves_bounds_in_rig_units(tmp_path):
    c = load_campaign(write(tmp_path, HEAD.format(samples=5, seed=3) + VARY))
    rig = load_rig().values
    d = {x.name: x for x in c.dists}
    assert c.n_cases == 5 * 2 * 2 and c.suite == tmp_path / "suite.json"
    assert d["hydraulics_p_supply"].low == pytest.approx(0.9 * rig["hydraulics_p_supply"])
    assert d["hydraulics_p_supply"].high == pytest.approx(1.1 * rig["hydraulics_p_supply"])
    assert (d["actuator_mass"].low, d["actuator_mass"].high) == (8.5, 10.5)
    assert d["hydraulics_beta"].mean == 0.8e9 and d["hydraulics_beta"].std == 0.05e9


BAD = [
    ("unknown parameter", VARY.replace("p_supply", "p_suply"), "vary.hydraulics.p_suply: unknown rig parameter"),
    ("unknown section", "[vary.hydraulic]\np_supply = { dist = \"uniform\", kind = \"relative\", low = 0.9, high = 1.1 }\n",
     "vary.hydraulic.p_supply: unknown rig parameter"),
    ("negative bound", VARY.replace("low = 8.5", "low = -1"), "vary.actuator.mass: low bound is negative"),
    ("outside plausible range", VARY.replace("high = 0.9e9", "high = 2e10").replace("mean = 0.8e9, ", ""),
     "vary.hydraulics.beta: high bound 2e+10 Pa is outside the plausible range"),
    ("low above high", VARY.replace("low = 0.9, high = 1.1", "low = 1.1, high = 0.9"), "vary.hydraulics.p_supply: low"),
    ("bad dist", VARY.replace('dist = "uniform", kind = "absolute"', 'dist = "lognormal", kind = "absolute"'),
     "vary.actuator.mass: dist must be one of uniform, normal"),
    ("solver setting", "[vary.integrator]\ndt = { dist = \"uniform\", kind = \"relative\", low = 0.9, high = 1.1 }\n",
     "vary.integrator.dt: cannot be varied"),
    ("friction order", "[vary.actuator]\nf_coulomb = { dist = \"uniform\", kind = \"absolute\", low = 5, high = 8 }\n",
     "f_static can be drawn below f_coulomb"),
]


@pytest.mark.parametrize("what, vary, expect", BAD, ids=[b[0] for b in BAD])
def test_bad_parameter_is_one_line_exit_2(tmp_path, capsys, what, vary, expect):
    path = write(tmp_path, HEAD.format(samples=5, seed=3) + vary)
    assert main(["campaign", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"hydracam campaign: error: {path}: ") and expect in err, err


TOP = [
    ("zero samples", HEAD.format(samples=0, seed=1), "samples: must be a whole number >= 1, found 0"),
    ("missing suite", HEAD.format(samples=5, seed=1).replace('suite = "suite.json"\n', ""), "suite: missing"),
    ("missing seed", HEAD.format(samples=5, seed=1).replace("seed = 1\n", ""), "seed: missing"),
    ("scale above 1", HEAD.format(samples=5, seed=1).replace("[1.0, 0.1]", "[1.5]"), "scales: each must be in (0, 1]"),
    ("unknown key", HEAD.format(samples=5, seed=1) + "sample = 3\n", "sample: unknown key"),
    ("wrong schema", HEAD.format(samples=5, seed=1).replace("campaign/1", "campaign/9"), "schema must be"),
    ("not TOML", "samples = = 3", "not valid TOML"),
    ("rpm and master", HEAD.format(samples=5, seed=1) + 'rpm = 600\nmaster = "ripple:600:0.02:2"\n',
     "master: give rpm (a constant) or master (a profile), not both"),
    ("bad master", HEAD.format(samples=5, seed=1) + 'master = "wobble:600"\n', "master: --master: expected"),
    ("master not a string", HEAD.format(samples=5, seed=1) + "master = 600\n", "master: expected a profile string"),
]


@pytest.mark.parametrize("what, text, expect", TOP, ids=[t[0] for t in TOP])
def test_bad_campaign_is_one_line_exit_2(tmp_path, capsys, what, text, expect):
    path = write(tmp_path, text + VARY)
    assert main(["campaign", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and expect in err, err


def test_missing_suite_file_is_one_line_exit_2(tmp_path, capsys):
    path = write(tmp_path, HEAD.format(samples=2, seed=1) + VARY)
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "suite.json" in err


def test_draws_depend_on_seed_and_sample_only(tmp_path):
    small = load_campaign(write(tmp_path, HEAD.format(samples=4, seed=7) + VARY, "a.toml"))
    big = load_campaign(write(tmp_path, HEAD.format(samples=40, seed=7) + VARY, "b.toml"))
    other = load_campaign(write(tmp_path, HEAD.format(samples=4, seed=8) + VARY, "c.toml"))
    a, b = all_cases(small), all_cases(big)
    assert a == b[:len(a)]                                  # same rigs, same noise, same order
    assert [k.index for k in b] == list(range(big.n_cases))
    assert draw_sample(big, 17) == (b[17 * 4].noise_seed, dict(b[17 * 4].values))
    assert all(k.values == b[4 * k.sample].values for k in b)  # every controller and scale: same rig
    assert draw_sample(other, 0) != draw_sample(small, 0)
    # adding a parameter leaves the others' draws where they were
    fewer = load_campaign(write(tmp_path, HEAD.format(samples=4, seed=7) + VARY.split("[vary.actuator]")[0], "d.toml"))
    for s in range(4):
        n1, v1 = draw_sample(fewer, s)
        n2, v2 = draw_sample(small, s)
        assert n1 == n2 and v1 == {k: v2[k] for k in v1}


def test_draws_follow_their_distributions(tmp_path):
    c = load_campaign(write(tmp_path, HEAD.format(samples=2000, seed=11) + VARY))
    vals = {d.name: np.array([draw_sample(c, s)[1][d.name] for s in range(c.samples)]) for d in c.dists}
    ps = load_rig().values["hydraulics_p_supply"]
    u = vals["hydraulics_p_supply"] / ps
    assert u.min() >= 0.9 and u.max() <= 1.1
    assert abs(u.mean() - 1.0) < 0.005 and abs(u.std() - 0.2 / np.sqrt(12)) < 0.003
    b = vals["hydraulics_beta"]
    assert b.min() >= 0.7e9 and b.max() <= 0.9e9
    # N(0.8, 0.05) truncated at +-2 sigma: std 0.88 sigma
    assert abs(b.mean() - 0.8e9) < 0.005e9 and abs(b.std() - 0.88 * 0.05e9) < 0.003e9


def test_campaign_errors_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such campaign file"):
        load_campaign(tmp_path / "none.toml")


def test_shipped_example_is_the_200_case_study():
    from pathlib import Path

    c = load_campaign(Path(__file__).resolve().parents[1] / "examples" / "campaign-tolerances.toml")
    assert c.n_cases == 200 and c.controllers == ("F", "A") and c.scales == (1.0, 0.1)
    assert {d.name for d in c.dists} == {"hydraulics_p_supply", "hydraulics_beta", "actuator_mass",
                                         "actuator_f_coulomb", "actuator_f_static", "actuator_b_viscous"}
    for d in c.dists:
        assert d.dist == "uniform" and d.low == pytest.approx(0.9 * d.nominal) and d.high == pytest.approx(1.1 * d.nominal)


def test_master_profile_is_every_cases_and_part_of_the_identity(tmp_path):
    """`master = "..."` (the syntax of track --master): every case runs with it; the campaign's
    identity carries it, and a constant-speed campaign's identity is what it was without the key."""
    plain = load_campaign(write(tmp_path, HEAD.format(samples=3, seed=2) + VARY, "a.toml"))
    rip = load_campaign(write(tmp_path, HEAD.format(samples=3, seed=2) + 'master = "ripple:600:0.02:2"\n' + VARY, "b.toml"))
    (tmp_path / "m.csv").write_text("time_s,rpm\n0,500\n2,600\n")
    csv = load_campaign(write(tmp_path, HEAD.format(samples=3, seed=2) + 'master = "csv:m.csv"\n' + VARY, "c.toml"))
    assert plain.master is None and rip.master == "ripple:600:0.02:2" and rip.rpm == 600.0
    assert csv.master == f"csv:{tmp_path / 'm.csv'}"                      # relative to the campaign file
    assert all_cases(rip) == all_cases(plain)                # same rigs, noise and case numbers
    ids = {c.identity("h", "r", "c") for c in (plain, rip, csv)}
    assert len(ids) == 3
    # the identity of a constant-speed campaign: the same key set as before the master key existed
    import hashlib
    import json
    from sim.campaign.spec import SCHEMA, VERDICTS
    doc = {"schema": SCHEMA, "suite": "h", "rig": "r", "cam": "c", "controllers": plain.controllers,
           "scales": plain.scales, "plugins": plain.plugins, "seed": plain.seed, "rpm": plain.rpm,
           "settle_cycles": plain.settle_cycles, "supervision": plain.supervision,
           "dists": [d.to_json() for d in plain.dists], "verdicts": VERDICTS}
    assert plain.identity("h", "r", "c") == hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]

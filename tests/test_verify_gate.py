"""`hydracam generate` ships only a verified suite (sim.campaign.verify): a missing, foreign or
failed verification is refused with one line (exit 2) unless --unverified, and an unverified tree
says so at the top of its README."""
import json

import fw_fixtures as fx
import pytest

from generator import cli
from generator.core.suitefile import write_suite
from sim.campaign import verify


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory):
    doc = fx.make_suite()
    doc.pop("content_hash")
    path = tmp_path_factory.mktemp("suite") / "suite.json"
    return path, write_suite(doc, path)


def _verification(path, suite_hash, holds=(True, True, True)):
    crit = [{"what": "F x1 stable on 100% of 100 rigs", "figure": 1.0 if holds[0] else 0.93, "holds": holds[0]},
            {"what": "F x1 meets the paper's full-scale figures on >= 95% of rigs",
             "figure": 0.97 if holds[1] else 0.61, "holds": holds[1]},
            {"what": "F stable on the 6 corner rigs inside the spec at every scale", "figure": 1.0 if holds[2] else 10 / 12,
             "holds": holds[2], "failing": [] if holds[2] else ["mass -10 % x1", "mass -10 % x0.1"]}]
    doc = {"schema": verify.SCHEMA, "suite_hash": suite_hash, "criteria": crit, "passed": all(holds)}
    verify.verification_path(path).write_text(json.dumps(doc))


def _generate(path, out, *extra):
    return cli.main(["generate", "--suite", str(path), "--target", "host", "--controllers", "F",
                     "--out", str(out), *extra])


def test_missing_verification_is_refused_in_one_line(suite_file, tmp_path, capsys):
    path, _ = suite_file
    verify.verification_path(path).unlink(missing_ok=True)
    assert _generate(path, tmp_path / "fw") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no verification of this suite" in err and "--unverified" in err
    assert not (tmp_path / "fw").exists()


def test_failed_verification_is_refused_with_the_failing_figures(suite_file, tmp_path, capsys):
    path, doc = suite_file
    _verification(path, doc["content_hash"], holds=(True, False, False))
    assert _generate(path, tmp_path / "fw") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "meets the paper's full-scale figures on >= 95% of rigs: 61%" in err
    assert "corner rigs inside the spec at every scale: 83% (mass -10 % x1, mass -10 % x0.1)" in err


def test_verification_of_another_suite_is_refused(suite_file, tmp_path, capsys):
    path, _ = suite_file
    _verification(path, "0" * 64)
    assert _generate(path, tmp_path / "fw") == 2
    assert "not of this suite" in capsys.readouterr().err


def test_passed_verification_generates_a_tree_without_the_mark(suite_file, tmp_path):
    path, doc = suite_file
    _verification(path, doc["content_hash"])
    assert _generate(path, tmp_path / "fw") == 0
    assert "UNVERIFIED" not in (tmp_path / "fw" / "README.md").read_text()


def test_unverified_tree_says_so_at_the_top_of_its_readme(suite_file, tmp_path, capsys):
    path, doc = suite_file
    _verification(path, doc["content_hash"], holds=(False, True, True))
    assert _generate(path, tmp_path / "fw", "--unverified") == 0
    assert "UNVERIFIED firmware" in capsys.readouterr().out
    lines = (tmp_path / "fw" / "README.md").read_text().splitlines()
    first = next(i for i, ln in enumerate(lines) if not ln.startswith(("<!--", " * ")))
    assert lines[first].startswith("**UNVERIFIED**") and "stable on 100% of 100 rigs: 93%" in lines[first]
    assert lines[first + 2].startswith("# Generated cam controller")


def test_corner_rigs_required_are_those_inside_the_spec():
    from sim.campaign.spec import load_campaign
    from sim.rigparams import load_rig
    from pathlib import Path

    rig = load_rig()
    ex = Path(__file__).resolve().parents[1] / "examples"

    def inside(name):
        c = load_campaign(ex / name)
        return [verify.in_spec({k: rig.values[k] * f for k, f in ch.items()}, c.dists, rig) for _, _, ch in verify.CORNERS]
    assert inside("campaign-drift.toml") == [True] * 6                 # issue 25's rows lie inside its spec
    assert inside("campaign-band.toml") == [True] + [False] * 5        # the 40 C band: the nominal rig only
    assert inside("campaign-band-cold-light.toml") == [False] * 6      # 20-30 C, light tool: none
    summary = {"groups": []}
    rows = [{"row": "x", "scale": 1.0, "status": "unstable", "in_spec": False}]
    crit = verify.judge(summary, rows, auto={})
    assert crit[-1]["holds"] and crit[-1]["figure"] == 1.0 and "0 corner rigs" in crit[-1]["what"]

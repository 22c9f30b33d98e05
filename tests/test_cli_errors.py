"""Every failure the user can meet is one line: numerical (design) failures exit 1, bad input
files and arguments exit 2; a subcommand whose module is missing is listed, not dropped."""
import numpy as np
import pytest

from testsupport import fw_fixtures as fx
from generator import cli
from generator.core.frf import FrfSet, write_csv
from generator.core.suitefile import write_suite
from generator.design import hinf, plugins
from generator.design import suite as suite_mod
from generator.design.ranges import RANGES


def _one_line(err: str, prefix: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(prefix), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def frf_file(tmp_path):
    amps = sorted({a for r in RANGES.values() for a in r})
    f = np.geomspace(1.0, 500.0, 20)
    s = 2j * np.pi * f
    h = np.array([1.0 / (1 + s / (2 * np.pi * 60) * (1 + 0.01 * a)) for a in amps])
    path = tmp_path / "frf.csv"
    write_csv(FrfSet(np.array(amps), f, h), path)
    return path


@pytest.fixture
def suite_file(tmp_path):
    doc = fx.make_suite(("A", "F"))
    doc.pop("content_hash")
    path = tmp_path / "suite.json"
    write_suite(doc, path)
    return path


def test_plugin_design_failure_is_one_line_exit_1(monkeypatch, frf_file, tmp_path, capsys):
    pn, pd = fx.plant_z()

    def build(frf, **kw):          # a K_fb that does not stabilise the plant: the real error
        return plugins.design_plugins(pn, pd, [50.0, 0.0], [1.0, -1.0], fx.WR_NUM, fx.WR_DEN, fx.DT, 200)
    monkeypatch.setattr("generator.cli.design.build_suite", build)
    assert cli.main(["design", "--frf", str(frf_file), "--out", str(tmp_path / "s.json")]) == 1
    line = _one_line(capsys.readouterr().err, "hydracam design: failed:")
    assert "does not stabilise" in line


def test_sections_mismatch_is_one_line_exit_1(monkeypatch, frf_file, tmp_path, capsys):
    kz = hinf.Ss.of(__import__("control").tf([0.5, -0.3], [1.0, -0.9], fx.DT))
    real = suite_mod.zpk2sos
    monkeypatch.setattr(suite_mod, "zpk2sos", lambda z, p, k, **kw: real(z, p, 2 * k, **kw))

    def build(frf, **kw):
        return suite_mod.controller_record(kz)
    monkeypatch.setattr("generator.cli.design.build_suite", build)
    assert cli.main(["design", "--frf", str(frf_file), "--out", str(tmp_path / "s.json")]) == 1
    line = _one_line(capsys.readouterr().err, "hydracam design: failed:")
    assert "second-order sections do not reproduce K(z)" in line


def test_missing_subcommand_module_is_listed_and_refused(monkeypatch, capsys):
    monkeypatch.setattr(cli, "STAGES", cli.STAGES + ("generator.cli.no_such_stage:register",))
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    assert "no_such_stage" in out and "UNAVAILABLE" in out
    assert cli.main(["no_such_stage"]) == 1
    _one_line(capsys.readouterr().err, "hydracam no_such_stage: failed:")


BINARY = bytes(range(128, 256)) * 4


@pytest.mark.parametrize("what", ["suite", "frf", "cam"])
def test_non_utf8_input_is_one_line_exit_2(what, suite_file, tmp_path, capsys):
    bad = tmp_path / ("bad.json" if what == "suite" else "bad.csv")
    bad.write_bytes(BINARY)
    out = str(tmp_path / "fw")
    argv = {"suite": ["generate", "--suite", str(bad), "--target", "host", "--out", out],
            "frf": ["design", "--frf", str(bad), "--out", str(tmp_path / "s.json")],
            "cam": ["generate", "--suite", str(suite_file), "--target", "host", "--cam", str(bad), "--out", out]}[what]
    assert cli.main(argv) == 2
    line = _one_line(capsys.readouterr().err, f"hydracam {argv[0]}: error:")
    assert str(bad) in line and "UTF-8" in line


def test_serve_on_a_port_in_a_missing_directory_is_one_line_exit_2(suite_file, tmp_path, capsys):
    port = tmp_path / "no" / "such" / "dir" / "x"
    assert cli.main(["emulate", "--suite", str(suite_file), "--serve", "--port", str(port)]) == 2
    line = _one_line(capsys.readouterr().err, "hydracam emulate: error:")
    assert str(port) in line and "does not exist" in line


@pytest.mark.parametrize("argv, needle", [
    (["emulate", "--serve", "--master", "ramp:300:1200:10"], "--master"),      # leaves the speed range
    (["emulate", "--serve", "--master", "wobble:600"], "--master: expected"),
    (["pil", "--free", "--master", "ripple:600:0.02:2"], "pil --free"),       # constant --rpm only
])
def test_master_profile_refusals_of_serve_and_free_are_one_line_exit_2(argv, needle, suite_file, capsys):
    assert cli.main([argv[0], "--suite", str(suite_file), *argv[1:]]) == 2
    line = _one_line(capsys.readouterr().err, f"hydracam {argv[0]}: error:")
    assert needle in line

"""Generated trees: deterministic, bannered, warning-free under strict flags on every target,
clean under cppcheck, and `hydracam generate` refuses bad input with one line and exit 2."""
import json
import re
import shutil
import subprocess

import pytest

from testsupport import fw_fixtures as fx
from generator import cli
from generator.codegen import render as fw
from generator.core.errors import InputError
from generator.core.suitefile import write_suite

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Werror"]


@pytest.fixture(scope="module")
def model():
    return fx.make_model()


@pytest.fixture(scope="module")
def trees(model, tmp_path_factory):
    out = {}
    for t in fw.TARGETS:
        d = tmp_path_factory.mktemp(t)
        fw.render(model, t, d)
        out[t] = d
    return out


def test_render_is_deterministic_and_bannered(model, trees, tmp_path):
    again = fw.render(model, "host", tmp_path)
    assert fw.tree_digest(again) == fw.tree_digest(sorted(trees["host"].iterdir()))
    for t, d in trees.items():
        for f in d.iterdir():
            head = f.read_text().splitlines()[:3]
            assert "DO NOT EDIT" in head[0], f"{t}/{f.name} lacks the banner"
            assert model["suite_hash"] in "\n".join(head) and model["generator_version"] in head[0]
            assert not re.search(r"20\d\d-\d\d-\d\d|\d\d:\d\d:\d\d", f.read_text()), f"{f.name} has a timestamp"


def test_missing_model_value_fails_the_render(model, tmp_path):
    broken = json.loads(json.dumps(model))
    del broken["controllers"][0]["ff"]["preview"]
    # the schema check (generator.core.records) names the place before any template runs;
    # StrictUndefined stays as the templates' own guard
    with pytest.raises(InputError, match=r"missing required field `preview` - at `\$\.controllers\[0\]\.ff`"):
        fw.render(broken, "host", tmp_path)
    assert not list(tmp_path.iterdir())


def test_float_targets_have_no_double_anywhere(trees):
    for t in ("generic-f32", "cortex-m4f"):
        code = "\n".join(p.read_text() for p in trees[t].glob("*.[ch]"))
        code = re.sub(r"/\*.*?\*/", "", code, flags=re.S)
        code = re.sub(r"\"[^\"\n]*\"", "\"\"", code)          # string literals
        assert "double" not in code
        literals = re.findall(r"(?<![\w.])(\d+\.\d*(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)([fFuU]?)", code)
        assert literals and all(suffix == "F" for _, suffix in literals), "float literal without F suffix"
    assert "typedef double hc_real_t" in (trees["host"] / "hc_types.h").read_text()


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.parametrize("target", ["host", "generic-f32"])
def test_compiles_without_warnings(trees, target):
    d = trees[target]
    srcs = [str(d / f) for f in fw.CORE_C + ["hc_hal_sim.c"]]
    for opt in ("-O0", "-O2"):
        proc = subprocess.run(["gcc", *STRICT, opt, "-c", *srcs], cwd=d, capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    proc = subprocess.run(["make", "-C", str(d)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)")
def test_cortex_m4f_links_a_minimal_image(model, tmp_path):
    size = fw.arm_size(model, tmp_path)
    print(f"\ncortex-m4f: flash {size['flash']} B, RAM {size['ram']} B (text {size['text']}, bss {size['bss']})")
    assert size["flash"] < 32 * 1024 and size["ram"] < 24 * 1024       # (tests/test_firmware_perf.py: the speed memories)
    log = subprocess.run(["make", "-C", str(tmp_path), "-B", "hc.elf"], capture_output=True, text=True)
    assert "warning" not in log.stderr.replace("-mcpu", "")


@pytest.mark.skipif(shutil.which("cppcheck") is None, reason="cppcheck not installed (apt-get install cppcheck)")
@pytest.mark.parametrize("target", list(fw.TARGETS))
def test_cppcheck_clean(trees, target):
    proc = subprocess.run(["cppcheck", "--enable=warning,style,performance,portability", "--std=c99",
                           "--error-exitcode=1", "--quiet", "-D__GNUC__", str(trees[target])],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# --- command line -------------------------------------------------------------------------------
@pytest.fixture
def main(monkeypatch):
    stage = "generator.cli.generate:register"
    if stage not in cli.STAGES:
        monkeypatch.setattr(cli, "STAGES", cli.STAGES + (stage,))
    return cli.main


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory):
    doc = fx.make_suite()
    doc.pop("content_hash")
    path = tmp_path_factory.mktemp("suite") / "suite.json"
    write_suite(doc, path)
    return path


def test_cli_generates_a_tree(main, suite_file, tmp_path, capsys):
    assert main(["generate", "--suite", str(suite_file), "--controllers", "A,F", "--target", "generic-f32",
                 "--out", str(tmp_path / "fw"), "--unverified"]) == 0
    assert (tmp_path / "fw" / "hc_ctrl.c").exists()
    data = (tmp_path / "fw" / "hc_data.c").read_text()
    assert "controller A" in data and "controller F" in data and "controller C" not in data
    assert "written to" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--controllers", "A,Q"], "not in the suite"),
    (["--controllers", "A,A"], "twice"),
    (["--rpm", "7"], "whole number"),
])
def test_cli_bad_arguments_exit_2(main, suite_file, tmp_path, capsys, args, message):
    assert main(["generate", "--suite", str(suite_file), "--target", "host", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_cli_refuses_tampered_suite(main, suite_file, tmp_path, capsys):
    doc = json.loads(suite_file.read_text())
    doc["controllers"]["A"]["kfb_sos"][0][0] *= 1.001
    bad = tmp_path / "tampered.json"
    bad.write_text(json.dumps(doc))
    assert main(["generate", "--suite", str(bad), "--target", "host", "--out", str(tmp_path / "x")]) == 2
    assert "content_hash" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["generate", "--suite", str(suite_file), "--target", "z80"])
    assert exc.value.code == 2

"""The report of a small run: every image exists, the HTML parses, every axis carries its unit,
Table III shows what its rows say (unstable with the reason, long-run means, saturation), and
the firmware table gives flash/RAM or why a target was not built.

The small run is real: the default rig's FRF and suite (session fixtures), controllers A and F
validated at three sensitivity and three step amplitudes on a 12-point sweep, and the Table III
cases of A and F at full scale, the baseline and the Fig. 10 ablations with two settling cycles
(Python loop).  It takes about a minute on 2 cores, most of it in the shared suite fixture.
"""
import json
import os
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

UNITS = {"Hz", "dB", "deg", "mm", "µm", "ms", "s", "m/s", "m/s²", "rad/s", "-", "r/min", "rev"}
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class StrictTags(HTMLParser):
    """Collects <img src>, and fails on a closing tag that does not match the open one."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.images, self.errors, self.text = [], [], [], []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs).get("src"))
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs).get("src"))

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else 'nothing'}>")
        else:
            self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, default_frf_csv, default_suite_file):
    from generator.core.suitefile import load_suite
    from sim.rigparams import load_rig
    from sim.experiments.table3 import run_table3_cases, table3_cases, write_traces
    from sim.experiments.validate_suite import validate_controller

    out = tmp_path_factory.mktemp("run")
    shutil.copy(default_frf_csv, out / "frf.csv")
    shutil.copy(default_suite_file, out / "suite.json")
    suite = load_suite(out / "suite.json")
    val = {n: validate_controller(suite["controllers"][n], load_rig(), 0, (0.15, 1.0, 2.5), (0.1, 1.0, 4.0),
                                  np.geomspace(1.0, 500.0, 12)) for n in ("A", "F")}
    (out / "validation.json").write_text(json.dumps({"controllers": val}, default=float))
    cases = table3_cases(["A", "F"], (1.0,), 0, settle=2)
    traces = {}
    rows = run_table3_cases(out / "suite.json", cases, engine="python", jobs=2, show_progress=False,
                            traces=traces)
    (out / "table3.json").write_text(json.dumps({"engine": "python", "wall_time_s": 0.0, "rows": rows},
                                                default=float))
    write_traces(out / "table3_traces.npz", rows, traces)
    (out / "firmware.json").write_text(json.dumps([
        {"target": "host", "path": str(out / "fw-host"), "compiled": True, "flash_bytes": 1234,
         "ram_bytes": 567, "size_of": "libhc.a"},
        {"target": "cortex-m4f", "path": str(out / "fw-cortex-m4f"), "compiled": False,
         "note": "not built: arm-none-eabi-gcc missing (make toolchain)"}]))
    # the camming stage's file on a two-speed grid (the demo's is DEMO_RPM): F through the float32
    # build at 550 r/min (no whole number of ticks) and 600 r/min, and the 300 -> 600 r/min ramp
    from sim.experiments.camming import camming_doc
    cm = camming_doc(out / "suite.json", (550, 600), (1.0,), jobs=1, show_progress=False)
    (out / "camming.json").write_text(json.dumps(cm))
    return out


@pytest.fixture(scope="module")
def report(small_run):
    from generator.reporting import write_report
    return write_report(small_run, seed=0)


def test_every_image_the_report_references_exists_and_is_a_png(report, small_run):
    md = report["md"].read_text()
    md_imgs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    p = StrictTags()
    p.feed(report["html"].read_text())
    assert sorted(md_imgs) == sorted(p.images) and len(p.images) == len(report["figures"]) == 13
    for src in p.images:
        f = small_run / src
        assert f.is_file() and f.stat().st_size > 1000, src
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", src


def test_html_parses_with_balanced_tags_and_no_markdown_left(report):
    html = report["html"].read_text()
    p = StrictTags()
    p.feed(html)
    p.close()
    assert p.errors == [] and p.stack == []
    text = "".join(p.text)
    assert "*paper*" not in text and "**" not in text and "|---" not in text
    assert html.count("<table>") == 8           # Tables I, II, IIIa-c, ablations, camming, firmware
    assert " um" not in text and "µm" in text


def test_every_figure_axis_has_a_label_with_a_unit_and_the_caption_its_paper_figure(report):
    for rec in report["figures"]:
        assert rec.axes, rec.name
        for ax in rec.axes:
            for label in ax.values():
                m = re.search(r"\(([^()]+)\)\s*$", label)
                assert m and m.group(1) in UNITS, f"{rec.name}: axis label {label!r} has no unit"
        no = re.match(r"fig(\d+)_", rec.name)
        if no:
            assert rec.caption.startswith(f"Fig. {no.group(1)} analogue"), rec.caption
        else:
            assert "no figure in the paper" in rec.caption, rec.caption


def test_figures_carry_their_own_checks(report, small_run):
    val = json.loads((small_run / "validation.json").read_text())["controllers"]
    by = {r.name: r for r in report["figures"]}
    for name, fig in (("A", "fig5_sensitivity_A.png"), ("F", "fig6_sensitivity_F.png")):
        checks = by[fig].checks
        sens = val[name]["sensitivity"]
        assert len(checks) == len(sens)        # one verdict per measured curve, in amplitude order
        for c, (a, d) in zip(checks, sorted(sens.items(), key=lambda kv: float(kv[0]))):
            assert f"{float(a):g} mm" in c
            assert ("✓" in c) == (not d["unstable"] and d["peak_wp_s"] < 1)
    assert len(by["fig4_uncertainty.png"].checks) == 6
    assert len(by["sensitivity.png"].checks) == 6


def test_camming_figures_state_the_sweep_and_ramp_criteria_of_this_run(report, small_run):
    """Error against master speed and through the ramp, drawn from camming.json: each carries its
    criterion, worked out from the file's own rows (sim.experiments.camming)."""
    from sim.experiments.camming import criterion_rows, ramp_settling, rises_as_it_slows
    cm = json.loads((small_run / "camming.json").read_text())
    by = {r.name: r for r in report["figures"]}
    (line,) = by["fig_camming_speed.png"].checks
    pairs = criterion_rows(cm["sweep"], 1.0)
    assert [p[0] for p in pairs] == [550.0, 600.0]
    assert line.startswith("✗" if rises_as_it_slows(pairs) else "✓") and "2 speeds" in line
    s = ramp_settling(cm["ramp"], cm["steady_600"]["long"]["rms_um_mean"])
    assert f"{s['ratio_to_steady']:.2f}x" in by["fig_camming_ramp.png"].checks[1]
    md = report["md"].read_text()
    assert "| 550* |" in md and f"{cm['steady_600']['long']['rms_um_mean']:.2f} ±" in md


def test_table3_cells_say_unstable_long_run_and_saturation(small_run):
    from generator.reporting import mdtables as tables

    t3 = json.loads((small_run / "table3.json").read_text())
    rows = t3["rows"]
    a = next(r for r in rows if r["case"]["controller"] == "A" and r["case"]["plugins"] == ["fb", "rc", "ff"])
    f = next(r for r in rows if r["case"]["controller"] == "F" and r["case"]["plugins"] == ["fb", "rc", "ff"])
    a.update(unstable=True, reason="limit cycle at 144 Hz", metrics={})
    f["long"] = {"cycles": 50, "rms_um_mean": 3.214, "rms_um_se": 0.042, "max_um_mean": 13.5, "max_um_se": 0.4}
    f["saturation"] = {"current": 0.012, "spool_stroke": 0.0, "samples": 9000}
    rms = tables.table3_metric_md(t3, "rms_um")
    assert "unstable (limit cycle at 144 Hz)" in rms
    assert "50 cycles: 3.21 ± 0.04" in rms
    assert f"**{f['metrics']['rms_um']:.1f}**" in rms          # F is the only stable one: best
    assert rms.splitlines()[-3].rstrip().endswith("| F / F |")   # best ours / paper at full scale
    notes = tables.table3_notes(t3)
    assert "current 1.2 %" in notes and "spool stroke" not in notes
    c2c = tables.table3_metric_md(t3, "c2c_um")
    assert "cycles:" not in c2c                                   # no long c2c mean given


def test_firmware_table_gives_sizes_or_why_not(report):
    md = report["md"].read_text()
    assert "| host | yes | 1,234 | 567 | libhc.a |" in md
    assert "| cortex-m4f | not built: arm-none-eabi-gcc missing (make toolchain) | - | - |" in md


def _firmware_stage(tmp_path, default_suite_file, path_dirs):
    import argparse
    import io

    from generator.cli import demo
    from generator.core.suitefile import load_suite
    args = argparse.Namespace(cam=None)
    old = os.environ["PATH"]
    os.environ["PATH"] = os.pathsep.join(path_dirs)
    try:
        return demo._firmware(args, load_suite(default_suite_file), tmp_path, demo.StageProgress(io.StringIO()))
    finally:
        os.environ["PATH"] = old


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc for the host targets")
def test_firmware_stage_without_the_cross_compiler(tmp_path, default_suite_file):
    """arm-none-eabi-gcc hidden from PATH: the board target says why it was not built."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("gcc", "cc", "make", "ar", "size", "as", "ld", "sh"):
        if shutil.which(tool):
            (bin_dir / tool).symlink_to(shutil.which(tool))
    fw = _firmware_stage(tmp_path, default_suite_file, [str(bin_dir)])
    by = {r["target"]: r for r in fw}
    assert by["cortex-m4f"]["compiled"] is False
    assert by["cortex-m4f"]["note"] == "not built: arm-none-eabi-gcc missing (make toolchain)"
    assert "flash_bytes" not in by["cortex-m4f"]
    assert by["host"]["compiled"] and by["host"]["flash_bytes"] > 0 and by["host"]["size_of"] == "libhc.a"
    assert json.loads((tmp_path / "firmware.json").read_text()) == fw


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="arm-none-eabi-gcc not installed (make toolchain)")
def test_firmware_stage_with_the_cross_compiler(tmp_path, default_suite_file):
    fw = _firmware_stage(tmp_path, default_suite_file, os.environ["PATH"].split(os.pathsep))
    m4 = next(r for r in fw if r["target"] == "cortex-m4f")
    assert m4["compiled"] and m4["size_of"] == "hc.elf"
    # the board has 1 MiB flash and 128 KiB RAM (generator.codegen.render.TARGETS)
    assert 0 < m4["flash_bytes"] < 1024 * 1024 and 0 < m4["ram_bytes"] < 128 * 1024


@pytest.mark.skipif(not any(shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome")),
                    reason="no Chromium installed (apt-get install chromium)")
def test_screenshot_script_shoots_the_whole_page_in_parts(report, tmp_path):
    """tools/screenshot_report.py: every part a window high, none blank, the last one ending the page."""
    import subprocess
    import sys

    from PIL import Image
    script = Path(__file__).resolve().parents[1] / "tools" / "screenshot_report.py"
    proc = subprocess.run([sys.executable, str(script), str(report["html"]), "--out", str(tmp_path),
                           "--height", "2400"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    total = int(re.search(r"\((\d+) px high\)", proc.stdout).group(1))
    parts = sorted(tmp_path.glob("report_part*.png"))
    assert len(parts) == -(-total // 2400) >= 2
    for p in parts:
        px = np.asarray(Image.open(p).convert("L"))
        assert px.shape == (2400, 1280) and px.min() < 100      # text or a figure on every part
    assert not list(report["html"].parent.glob(".screenshot_part*.html"))   # its page copies are gone

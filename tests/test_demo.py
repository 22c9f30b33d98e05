"""The main job end to end (its time on this machine: docs/benchmarks.md, from build/demo/report.json): every stage, the report and its figures; a second run from the store."""
import json
import re

import numpy as np

from generator.cli import main

FIGURES = {"fig2_frf.png", "fig3_models.png", "fig4_uncertainty.png", "fig5_sensitivity_A.png",
           "fig6_sensitivity_F.png", "fig7_steps.png", "fig8_cam.png", "fig9_pure_rc.png",
           "fig10_errors.png", "fig_snom.png", "fig_camming_speed.png", "fig_camming_ramp.png"}


def test_demo_runs_every_stage_and_writes_the_report(tmp_path, capsys, monkeypatch):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Table III" in text and "hydracam supervise --emulator --suite" in text
    assert FIGURES <= {p.name for p in (out / "figures").iterdir()}
    md = (out / "report.md").read_text()
    assert all(f"figures/{f}" in md for f in FIGURES)
    assert "<table>" in (out / "report.html").read_text()
    t3 = json.loads((out / "table3.json").read_text())
    assert t3["engine"] == "c-f32" and len(t3["rows"]) == 37      # Table III on the build that ships
    # the report quotes this run's numbers: F at full scale, as in table3.json
    f1 = next(r for r in t3["rows"] if r["case"]["controller"] == "F" and r["case"]["scale"] == 1.0
              and r["case"]["plugins"] == ["fb", "rc", "ff"])
    assert re.search(rf"\| (\*\*)?{f1['metrics']['max_um']:.0f}(\*\*)? <small>\({f1['metrics']['max_std_um']:.0f}\)"
                     r"</small>[^|]* \| 26 <small>\(4\)</small> \|", md)   # ours (long-run mean after) | paper, F at 1.0
    # the report reads result files: Figs. 9-10 come from the recorded cycles of the Table III runs
    assert {"F_x1_fb+rc+ff", "RC0_x1_rc"} <= set(np.load(out / "table3_traces.npz").files)
    # error against master speed: the report's table quotes camming.json, whose cells are the store
    # artefacts tests/test_camming.py asserts on (the demo's coarse grid is a subset of its own)
    cm = json.loads((out / "camming.json").read_text())
    assert cm["engine"] == "c-f32" and len(cm["sweep"]) == 2 * len(cm["rpms"]) and not cm["ramp"]["reason"]
    long600 = cm["steady_600"]["long"]
    assert f"| 600 | {long600['rms_um_mean']:.2f} ± {long600['rms_um_se']:.2f} / {long600['max_um_mean']:.1f} |" in md
    assert [r["target"] for r in json.loads((out / "firmware.json").read_text())] == ["host", "generic-f32", "cortex-m4f"]
    for target in ("host", "generic-f32"):
        assert (out / f"fw-{target}" / "hc_ctrl.c").exists()
    # a second demo reuses every stage from the artefact store and says so, one line each, with
    # the same results
    assert main(["demo", "--out", str(tmp_path / "again")]) == 0
    err = capsys.readouterr().err
    for i, stage in enumerate(("measure", "design", "validate", "firmware", "table3", "camming"), 1):
        assert re.search(rf"^\[{i}/7\] {stage}: reused from the store in ", err, re.M), (stage, err)
    assert not re.search(r"^\[7/7\] report: reused", err, re.M)          # the report is written again
    again = json.loads((tmp_path / "again" / "table3.json").read_text())
    assert again["rows"] == t3["rows"]
    assert (tmp_path / "again" / "camming.json").read_text() == (out / "camming.json").read_text()
    assert (tmp_path / "again" / "suite.json").read_text() == (out / "suite.json").read_text()
    # each stage is its own subcommand: designing from the demo's FRF file gives the demo's suite
    # (designed again, not taken from the store)
    monkeypatch.setenv("HYDRACAM_REUSE", "0")
    assert main(["design", "--frf", str(out / "frf.csv"), "--out", str(tmp_path / "suite.json")]) == 0
    assert (json.loads((tmp_path / "suite.json").read_text())["content_hash"]
            == json.loads((out / "suite.json").read_text())["content_hash"])

"""`hydracam bench --quick` writes a report of the promised schema (values are not judged here)."""
import json

from generator.cli import main

EXPECTED_ROWS = {
    "rig model", "closed loop: Python reference", "closed loop: generated C emulator",
    "closed loop: C / Python ratio", "hc_step instructions (fb)", "hc_step instructions (all)",
    "cortex-m4f flash", "cortex-m4f RAM", "cortex-m4f budget share",
    "supervisor (bulk decoder): frames decoded per s", "supervisor (bulk decoder): decode CPU share at 2 kHz",
    "protocol.FrameDecoder: frames decoded per s",
    "command ack latency (emulator)", "pipeline: measure (6 amplitudes)", "pipeline: design A-F",
    "pipeline: table3", "campaign: cases/s per worker (1 worker)", "campaign: cases/s per worker (2 workers)",
    "rig model: scheme 2 (RK4, 3 continuous sub-steps)", "rig model: scheme 2 speed-up over scheme 1",
    "calibrate: six-amplitude file, --free auto", "rig model: scheme 2 speed-up over a23f594's build",
}


def test_bench_quick_schema(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["schema"] == "hydracam-bench/1" and doc["quick"] is True
    assert {"date", "machine", "rows"} <= set(doc)
    assert {"platform", "cpus", "python"} <= set(doc["machine"])
    names = {r["name"] for r in doc["rows"]}
    assert EXPECTED_ROWS <= names
    for r in doc["rows"]:
        assert "unit" in r
        if "skipped" in r:
            assert isinstance(r["skipped"], str) and r["skipped"]
        else:
            assert {"median", "min", "max", "runs"} <= set(r)
            assert r["min"] <= r["median"] <= r["max"]
    assert "figure" in capsys.readouterr().out

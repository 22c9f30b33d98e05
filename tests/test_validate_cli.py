"""Closed-loop validation on the default rig (Table I column 2, Table II)."""
from generator.cli import main


def test_validate_prints_tables_and_amplitudes_grow_from_a_to_f(default_suite_file, tmp_path, capsys):
    out = tmp_path / "v.json"
    assert main(["validate", "--suite", str(default_suite_file), "--out", str(out),
                 "--plots", str(tmp_path / "plots")]) == 0
    text = capsys.readouterr().out
    assert "Table I, column 2" in text and "Table II" in text
    import json
    res = json.loads(out.read_text())["controllers"]
    amps = [res[n]["max_allowable_amplitude_mm"] or 0.0 for n in "ABCDEF"]
    assert amps[-1] > amps[0] and all(b >= a for a, b in zip(amps, amps[1:]))
    # the narrow-range controllers degrade more with step amplitude than F
    assert res["A"]["table2"]["4.0"] is None or res["A"]["table2"]["4.0"] > res["F"]["table2"]["4.0"]
    assert {p.name for p in (tmp_path / "plots").iterdir()} >= {"fig5_sensitivity_A.png", "fig7_steps.png"}


def test_validate_refuses_a_bad_rig(default_suite_file, tmp_path, capsys):
    bad = tmp_path / "rig.toml"
    bad.write_text("this is not toml = [")
    assert main(["validate", "--suite", str(default_suite_file), "--rig", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err

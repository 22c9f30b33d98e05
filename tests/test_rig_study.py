"""tools/rig_study.py (issue 28 item 4): the Sobol draw does not depend on the study's size, a
rerun resumes from the Parquet parts (pyarrow only: pandas is not a dependency), and the report
reads what is stored. Three real rigs, one Dask worker."""
import importlib.util
from pathlib import Path

import numpy as np

spec = importlib.util.spec_from_file_location("rig_study", Path(__file__).parents[1] / "tools" / "rig_study.py")
rig_study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rig_study)


def test_rig_i_is_the_same_whatever_the_study_size():
    assert np.array_equal(rig_study.draw(3, 0), rig_study.draw(320, 0)[:3])
    assert not np.array_equal(rig_study.draw(3, 0), rig_study.draw(3, 1))


def test_a_rerun_resumes_and_the_report_reads_the_parts(tmp_path, capsys):
    rig_study.run_stage1(2, 0, tmp_path, None, 1)
    first = {r["index"]: r for r in rig_study.stored(tmp_path)}
    assert sorted(first) == [0, 1] and all(r["failed"] == "" for r in first.values())
    rig_study.run_stage1(3, 0, tmp_path, None, 1)          # only rig 2 is new
    out = capsys.readouterr().out
    assert "2 already in" in out and "1 to run" in out
    rows = {r["index"]: r for r in rig_study.stored(tmp_path)}
    assert sorted(rows) == [0, 1, 2]
    assert rows[0] == first[0] and rows[1] == first[1]
    text = rig_study.report(tmp_path, 1)
    assert "## Stage 1: 3 rigs (0 failed to simulate)" in text
    assert text.count("| peaks_grow &") == 3 and "wrote 1 rig files" in text
    best = list((tmp_path / "best").glob("study-*.toml"))
    from sim.rigparams import load_rig
    rig = load_rig(best[0])
    i = int(best[0].stem.split("-")[1])
    assert rig.values["valve_w_area"] == rows[i]["valve_w_area"]

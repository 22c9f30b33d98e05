"""Every input file is validated: one clear line naming the file, exit status 2, no traceback.

(A suite whose hash does not match is refused by generate: test_firmware_build.py.)"""
import pytest

from generator.cli import main


@pytest.fixture()
def bad(tmp_path):
    files = {
        "suite_schema.json": '{"schema": 1}',
        "suite_broken.json": '{"schema": "hydracam-suite/1", ',
        "rig.toml": "this is = not [ toml",
        "rig_units.toml": "",
        "cam_nan.csv": "angle_deg,lift_mm\n0,0\n10,nan\n",
        "cam_header.csv": "deg,mm\n0,0\n",
        "frf_one_amp.csv": "amplitude_mm,frequency_hz,real,imag\n0.5,1,1,0\n0.5,2,1,0\n",
        "rec.bin": "garbage\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return tmp_path


CASES = [
    (["generate", "--suite", "{d}/suite_schema.json", "--target", "host"], "suite_schema.json"),
    (["generate", "--suite", "{d}/suite_broken.json", "--target", "host"], "suite_broken.json"),
    (["track", "--suite", "{suite}", "--controller", "F", "--cam", "{d}/cam_nan.csv"], "cam_nan.csv"),
    (["track", "--suite", "{suite}", "--controller", "F", "--cam", "{d}/cam_header.csv"], "cam_header.csv"),
    (["track", "--suite", "{suite}", "--controller", "F", "--rig", "{d}/rig.toml"], "rig.toml"),
    (["measure", "--rig", "{d}/rig_units.toml", "--out", "{d}/x.csv"], "rig_units.toml"),
    (["design", "--frf", "{d}/frf_one_amp.csv", "--out", "{d}/s.json"], "frf_one_amp.csv"),
    (["emulate", "--suite", "{suite}", "--batch", "--controller", "F", "--rig", "{d}/rig.toml"], "rig.toml"),
    (["replay", "{d}/rec.bin"], "rec.bin"),
    (["demo", "--rig", "{d}/rig.toml", "--out", "{d}/demo"], "rig.toml"),
]


@pytest.mark.parametrize("argv, name", CASES, ids=[c[0][0] + ":" + c[1] for c in CASES])
def test_bad_file_is_one_line_and_exit_2(bad, default_suite_file, capsys, argv, name):
    argv = [a.format(d=bad, suite=default_suite_file) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name in err and "Traceback" not in err


"""`hydracam calibrate` without a full fit: its inputs, its identifiability analysis, what it writes."""
import math
import os

import numpy as np
import pytest

from generator.cli import main
from generator.core.frf import FrfSet
from sim.experiments.calibrate import (FREE_AUTO, Calibration, CalibrationInputError, analyse, bounds, parse_free,
                           residuals, rig_toml, sigma_rel, starts, write_atomic)
from sim.rigparams import load_rig


@pytest.mark.parametrize("argv, expect", [
    (["--frf", "nowhere.csv"], "no such FRF file"),
    (["--frf", "{bad}", "--free", "actuator.mass,nonsense"], "unknown rig parameter 'nonsense'"),
    (["--frf", "{bad}", "--free", "integrator.substeps"], "a setting, not a physical parameter"),
    (["--frf", "{bad}", "--free", "actuator.f_coulomb,actuator.f_coulomb"], "distinct"),
    (["--frf", "{garbage}"], "garbage.csv"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, expect):
    good = tmp_path / "frf.csv"
    amps, f = np.array([1.0, 2.0]), np.geomspace(1, 100, 10)
    from generator.core.frf import write_csv
    write_csv(FrfSet(amps, f, np.ones((2, 10), complex) * (1 - 0.1j)), good)
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("amplitude_mm,frequency_hz\nx,y\n")
    argv = [a.replace("{bad}", str(good)).replace("{garbage}", str(garbage)) for a in argv]
    out = tmp_path / "rig.toml"
    assert main(["calibrate", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err
    assert not out.exists()


def test_free_auto_and_bounds_stay_within_the_plausible_ranges():
    start = load_rig()
    assert parse_free("auto", start) == FREE_AUTO
    assert parse_free("actuator.mass, hydraulics_beta", start) == ("actuator_mass", "hydraulics_beta")
    with pytest.raises(CalibrationInputError):
        parse_free("", start)
    lo, hi = bounds(start, FREE_AUTO)
    assert np.all(lo < 0) and np.all(hi > 0)
    # null_gain_deficit's range ends at 0.95: its upper bound is the range's, not 4x the start
    k = FREE_AUTO.index("valve_null_gain_deficit")
    assert math.isclose(start.values["valve_null_gain_deficit"] * math.exp(hi[k]), 0.95)
    a = starts(FREE_AUTO, 3, 7, lo, hi)
    b = starts(FREE_AUTO, 5, 7, lo, hi)
    assert np.array_equal(a[0], np.zeros(len(FREE_AUTO)))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))      # start j does not depend on the count


def test_residuals_weight_by_the_relative_standard_error():
    f = np.array([1.0, 10.0])
    h = np.array([[1.0 + 0j, 0.5j]])
    frf = FrfSet(np.array([1.0]), f, h, std_err=np.array([[0.01, 0.05]]))
    sig = sigma_rel(frf)
    assert np.allclose(sig, np.sqrt(np.array([[0.01, 0.1]]) ** 2 + 2.5e-3 ** 2))
    r = residuals(h * np.exp(0.01) * np.exp(0.02j), frf, sig)
    assert np.allclose(r, [0.01 / sig[0, 0], 0.01 / sig[0, 1], 0.02 / sig[0, 0], 0.02 / sig[0, 1]])


def _analysed(jac, names):
    start = load_rig()
    m = jac.shape[0]
    frf = FrfSet(np.array([1.0]), np.geomspace(1, 100, m // 2), np.ones((1, m // 2), complex),
                 std_err=np.full((1, m // 2), 0.01))
    best = {"z": [0.0] * len(names), "jac": jac.tolist(), "fun": [0.5] * m, "cost": 1.0, "z0": [0.0] * len(names),
            "nfev": 1}
    return analyse(frf, start, names, best, [best])


def test_jacobian_svd_names_the_group_the_data_cannot_separate():
    """Columns of beta and v_dead proportional (the data see only their ratio): one group, with
    the combination; mass independent and identified."""
    rng = np.random.default_rng(0)
    base = rng.normal(size=(40, 2))
    jac = np.column_stack([base[:, 0], -0.66 * base[:, 0], base[:, 1]])
    names = ("hydraulics_beta", "hydraulics_v_dead", "actuator_mass")
    cal = _analysed(jac, names)
    assert len(cal.groups) == 1 and set(cal.groups[0]["members"]) == {"hydraulics_beta", "hydraulics_v_dead"}
    assert "combination" in cal.groups[0]
    jac2 = np.column_stack([base[:, 0], -0.66 * base[:, 0] + 0.5 * rng.normal(size=40), base[:, 1]])
    assert _analysed(jac2, names).groups == []


def test_written_rig_loads_with_calibrated_sources(tmp_path):
    start = load_rig()
    names = ("actuator_mass", "hydraulics_beta")
    fitted = start.with_values(actuator_mass=11.0, hydraulics_beta=0.7e9)
    cal = Calibration(names, start, fitted, {k: fitted.values[k] for k in names},
                      {"actuator_mass": 0.05, "hydraulics_beta": 3e7})
    path = tmp_path / "out" / "rig.toml"
    write_atomic(path, rig_toml(cal, "frf.csv", "sha256 0123456789ab", "2026-12-18"))
    rig = load_rig(path)
    assert rig.values["actuator_mass"] == 11.0 and rig.values["hydraulics_beta"] == 0.7e9
    assert {k: v for k, v in rig.values.items() if k not in names} == \
           {k: v for k, v in start.values.items() if k not in names}
    text = path.read_text()
    assert "calibrated from frf.csv (sha256 0123456789ab, 2026-12-18): 11 +- 0.05 kg" in text
    assert "paper Sec. II: 18.6 MPa" in text                 # the other entries keep their sources
    import tomllib
    assert tomllib.loads(text).get("conditions") == tomllib.loads(start.path.read_text()).get("conditions")


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    path = tmp_path / "rig.toml"

    def interrupted(*_):
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(path, "x = 1\n")
    assert list(tmp_path.iterdir()) == []


def test_cli_end_to_end_writes_a_rig_every_command_accepts(tmp_path, capsys):
    """A small file (2 amplitudes x 10 frequencies, mass 10 % above the default's) and one free
    parameter: the command prints its table and writes a rig that loads, mass moved toward 10.45."""
    from generator.core.frf import write_csv
    from sim.analyzer import SweepSettings
    from sim.measure import measure_rig
    truth = load_rig().with_values(actuator_mass=10.45)
    frf = measure_rig(truth, (1.0, 3.0), SweepSettings(n_freq=10), seed=1, jobs=1, show_progress=False)
    path = tmp_path / "frf.csv"
    write_csv(frf, path)
    out = tmp_path / "rig.toml"
    assert main(["calibrate", "--frf", str(path), "--free", "actuator.mass", "--starts", "1",
                 "--workers", "1", "--max-nfev", "6", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "actuator_mass" in text and "residual rms" in text and f"wrote {out}" in text
    rig = load_rig(out)
    assert abs(rig.values["actuator_mass"] / 10.45 - 1) < abs(9.5 / 10.45 - 1)
    assert "calibrated from frf.csv (sha256 " in out.read_text()

"""Operating conditions (sim.conditions) and the design's family of responses (generator.core.frf)."""
import numpy as np
import pytest

from generator import cli
from generator.core.errors import InputError
from generator.core.frf import FrfSet, family, write_csv
from sim import conditions
from sim.rigparams import load_rig


def test_oil_temperature_moves_bulk_modulus_and_viscous_friction_about_the_reference():
    rig = load_rig()
    c = conditions.coefficients(rig)
    assert c == {"t_ref": 40.0, "beta_temp_coeff": -0.0125, "viscous_temp_coeff": -0.015}
    cold = conditions.apply(rig, conditions.parse("oil_temp_c=20, mass_kg=8.075"))
    warm = conditions.apply(rig, {"oil_temp_c": 60.0, "p_supply_pa": 16.74e6})
    assert cold.values["hydraulics_beta"] == pytest.approx(1.0e9, rel=1e-12)      # the spec's 0.6-1.0 GPa
    assert warm.values["hydraulics_beta"] == pytest.approx(0.6e9, rel=1e-12)
    assert cold.values["actuator_b_viscous"] == pytest.approx(650.0) and warm.values["actuator_b_viscous"] == pytest.approx(350.0)
    assert cold.values["actuator_mass"] == 8.075 and warm.values["hydraulics_p_supply"] == 16.74e6
    assert conditions.apply(rig, {}) is rig and cold.name == "default@oil_temp_c=20,mass_kg=8.075"
    others = {k: v for k, v in cold.values.items() if k not in ("hydraulics_beta", "actuator_b_viscous", "actuator_mass")}
    assert others == {k: rig.values[k] for k in others}


@pytest.mark.parametrize("text, message", [
    ("oil_temp_c=200", "outside [-20, 120]"), ("foo=1", "KEY one of oil_temp_c"), ("mass_kg=x", "not a number"),
    ("mass_kg=8,mass_kg=9", "given twice"), ("oil_temp_c", "KEY=VALUE")])
def test_bad_conditions_are_one_line(text, message):
    with pytest.raises(InputError, match=message.replace("[", r"\[")):
        conditions.parse(text)


def _frf(peak_hz, amps=(0.5, 1.0)):
    f = np.geomspace(1, 500, 20)
    h = np.array([1 / (1 - (f / peak_hz) ** 2 + 0.2j * a * f / peak_hz) for a in amps])
    return FrfSet(np.array(amps), f, h)


def test_a_family_selects_every_condition_at_each_amplitude():
    fam = family([_frf(180.0), _frf(200.0)], ["warm", "cold"])
    assert fam.conditions == ("warm", "warm", "cold", "cold")
    sub = fam.select([1.0])
    assert sub.conditions == ("warm", "cold") and np.array_equal(sub.response, fam.response[[1, 3]])
    assert [lab for lab, _ in fam.condition_sets()] == ["warm", "cold"]
    assert family([_frf(180.0)], ["only"]).conditions is None
    with pytest.raises(InputError, match="same condition label"):
        family([_frf(180.0), _frf(200.0)], ["a", "a"])


def test_design_refuses_two_files_of_one_name(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    for d in (a, b):
        write_csv(_frf(190.0, (0.5, 1, 2, 3, 4, 5)), d / "frf.csv")
    assert cli.main(["design", "--frf", str(a / "frf.csv"), "--frf", str(b / "frf.csv"), "--out", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "same name" in err

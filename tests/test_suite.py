import argparse
import json

import numpy as np
import pytest
from scipy.signal import sosfreqz

from generator.core.errors import InputError

from generator.core import suitefile
from generator.design import suite
from generator.cli.design import register

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")


@pytest.fixture(scope="module")
def doc(default_suite):
    return default_suite


def test_full_design_meets_its_conditions(doc):
    c = doc["controllers"]
    assert list(c) == list("ABCDEF")
    for name, r in c.items():
        assert 0 < r["rp_peak"] < 1, name
        assert r["stable"] and r["closed_loop_spectral_radius"] < 1
        assert r["order_kept"] <= r["order_full"]
        assert all(x["met"] for x in r["condition_11"] if x["in_range"]), name
        assert len(r["range_amplitudes_mm"]) == "ABCDEF".index(name) + 1
        # W_r bounds the recomputed uncertainty the measurement resolves at every measured
        # frequency (generator.measured_error: deviations beyond two standard errors)
        f = np.array(r["uncertainty"]["freqs_hz"])
        s = 2j * np.pi * f
        wr = np.polyval(r["wr"]["num"], s) / np.polyval(r["wr"]["den"], s)
        m_res, m_fit = np.array(r["uncertainty"]["m_resolved"]), np.array(r["uncertainty"]["m_fit"])
        assert np.all(np.abs(wr) >= m_res * (1 - 1e-9))
        assert np.all(m_res <= m_fit * (1 + 1e-12))
    # the trade-off of Table I: the widest range allows a lower break frequency than the narrowest
    assert c["F"]["break_frequency_rad_s"] < c["A"]["break_frequency_rad_s"]


def test_small_signal_plant_is_the_extrapolation_to_zero_amplitude():
    from generator.core.frf import FrfSet
    f = np.array([1.0, 10.0, 100.0])
    frf = FrfSet(np.array([0.5, 1.0, 2.0]), f, np.array([np.full(3, 1.0 + 0.2j), np.full(3, 0.8 + 0.1j),
                                                          np.full(3, 0.1 + 0j)]))
    # linear in amplitude through (0.5, 1 + 0.2j) and (1, 0.8 + 0.1j), evaluated at 0 mm
    assert np.allclose(suite.small_signal_response(frf), 1.2 + 0.3j)
    sub = frf.select([0.5, 1.0])
    dev = suite.plant_deviations(frf, sub, np.full(3, 1.0 + 0j))
    assert dev.shape == (3, 3) and np.allclose(dev[-1], 0.2 + 0.3j)


def test_repetitive_q_is_robust_on_every_measured_plant(doc, default_frf):
    """The chosen Q and k_r keep |Q (1 - M T_i)| < 1 for every measured response of the range and
    the small-signal plant (checked here from the stored design, not from the designer's state)."""
    from generator.design import plugins
    from generator.design import repetitive as rp
    from generator.design.ranges import RANGES
    f = default_frf.freqs_hz
    for name, r in doc["controllers"].items():
        rc = r["plugins"]["rc"]
        des = rp.design(np.array(rc["b_cl"]), np.array(rc["a_cl"]), rc["d"], rc["n"],
                        q_taps=rc["q_taps"], k_r=rc["k_r"], split=True)
        lv = r["nominal_plant"]["lvdt_output"]
        p_fit = np.polyval(lv["num"], 2j * np.pi * f) / np.polyval(lv["den"], 2j * np.pi * f)
        dev = suite.plant_deviations(default_frf, default_frf.select(RANGES[name]), p_fit)
        level = rp.robust_rc_level_measured(2 * np.pi * f * r["kfb_z"]["dt"], des, dev)
        assert level < 1, (name, rc["q_name"], level)
        assert rc["k_r"] in plugins.K_R_CANDIDATES


def test_learning_gain_is_the_least_predicted_error(doc, default_frf):
    """Each controller's k_r is, among the robustly stable candidates of its Q, the one of least
    predicted steady-state error (plugins.predicted_error_rms), and the stored figures are what
    the stored design gives.  On the default rig the sweeps' non-repeating error outweighs the
    cam's unlearned residual at every candidate, so every range takes the smallest gain."""
    from generator.design import measured_error, plugins, zpetc
    from generator.design import repetitive as rp
    noise = measured_error.output_noise(default_frf)
    for name, r in doc["controllers"].items():
        rc = r["plugins"]["rc"]
        cands = rc["k_r_rule"]["candidates"]
        assert all(c["level"] < 1 for c in cands) and len(cands) >= 1, name
        chosen = min(cands, key=lambda c: c["predicted_rms_m"])
        assert rc["k_r"] == chosen["k_r"], name
        des = rp.design(np.array(rc["b_cl"]), np.array(rc["a_cl"]), rc["d"], rc["n"],
                        q_taps=rc["q_taps"], k_r=rc["k_r"], split=True)
        pz = r["nominal_plant"]["discrete"]
        ff = zpetc.from_discrete_tf(pz["num"], pz["den"], slow_real_max=plugins.ZPETC_SLOW_REAL_MAX)
        tot, rep, nr = plugins.predicted_error_rms(des, ff, noise, max(r["range_amplitudes_mm"]) * 1e-3,
                                                   r["kfb_z"]["dt"])
        assert (tot, rep, nr) == pytest.approx((chosen["predicted_rms_m"], chosen["repeatable_rms_m"],
                                                chosen["non_repeating_rms_m"]), rel=1e-9)
        assert rep < nr, name
        assert rc["k_r"] == min(plugins.K_R_CANDIDATES), (name, cands)


def test_sos_and_polynomial_forms_agree(doc):
    for r in doc["controllers"].values():
        kz = r["kfb_z"]
        assert kz["dt"] == 0.0005
        wgrid = np.linspace(0.01, 3.1, 200)
        _, h_sos = sosfreqz(np.array(r["kfb_sos"]), worN=wgrid)
        z = np.exp(1j * wgrid)
        h_tf = np.polyval(kz["num"], z) / np.polyval(kz["den"], z)
        assert np.allclose(h_sos, h_tf, rtol=1e-5)


def test_write_load_round_trip_and_tamper_detection(doc, tmp_path):
    path = tmp_path / "suite.json"
    written = suitefile.write_suite(doc, path)
    loaded = suitefile.load_suite(path)
    assert loaded["content_hash"] == written["content_hash"] == suitefile.content_hash(loaded)
    text = path.read_text()
    assert json.loads(text) == loaded and text == json.dumps(loaded, sort_keys=True, indent=1) + "\n"
    bad = json.loads(text)
    bad["controllers"]["A"]["rp_peak"] = 0.5
    path.write_text(json.dumps(bad))
    with pytest.raises(InputError, match="content_hash"):
        suitefile.load_suite(path)
    bad["schema"] = "hydracam-suite/0"
    path.write_text(json.dumps(bad))
    with pytest.raises(InputError, match="schema"):
        suitefile.load_suite(path)
    nan = json.loads(text)
    nan["controllers"]["A"]["kfb_z"]["num"][0] = float("nan")
    nan.pop("content_hash")
    path.write_text(json.dumps({**nan, "content_hash": "x"}))
    with pytest.raises(InputError):
        suitefile.load_suite(path)
    with pytest.raises(InputError):
        suitefile.load_suite(tmp_path / "missing.json")


def _parser():
    p = argparse.ArgumentParser(prog="hydracam")
    register(p.add_subparsers(dest="command"))
    return p


def test_cli_writes_suite_table_and_plots(doc, default_frf_csv, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(suite, "build_suite", lambda frf, **kw: doc)   # reuse the one design
    out, plots = tmp_path / "s.json", tmp_path / "plots"
    args = _parser().parse_args(["design", "--frf", str(default_frf_csv), "--out", str(out), "--plots", str(plots)])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "rp_peak" in text and all(f"\n{n} " in text for n in "ABCDEF")
    suitefile.load_suite(out)
    assert {p.name for p in plots.glob("*.png")} == {"fig2_frf.png", "fig3_models.png",
                                                    "fig4_uncertainty.png", "sensitivity.png"}


def test_cli_bad_input_is_input_error(tmp_path):
    p = _parser()
    with pytest.raises(InputError):
        a = p.parse_args(["design", "--frf", str(tmp_path / "none.csv")])
        a.func(a)
    bad = tmp_path / "bad.csv"
    bad.write_text("amplitude_mm,frequency_hz,real,imag\n0.5,1,1,0\n0.5,2,1,0\n1,1,1,0\n1,2,1,0\n")
    with pytest.raises(InputError):
        a = p.parse_args(["design", "--frf", str(bad)])
        a.func(a)


def test_design_holds_on_another_measurement_seed():
    """The measured FRF of seed 2 has a top frequency (453 Hz) where the sweeps' phases spread
    over more than 180 deg, so no finite minimax nominal exists there; the design must still
    produce six certified controllers (it failed for E/F with an infinite nominal before)."""
    from generator.design import nominal
    from generator.design.ranges import RANGES
    from sim.measure import measure_rig
    from sim.rigparams import load_rig

    frf = measure_rig(load_rig(), (0.5, 1, 2, 3, 4, 5), seed=2, show_progress=False)
    _, m = nominal.nominal_response(frf.select(RANGES["F"]).response)
    assert nominal.degenerate_frequencies(m).size >= 1           # the case this test is about
    # designed with the measurement's seed, as the seed-2 scale ramp's suite is (testsupport.ramp.board_for):
    # one design of this FRF in the store for both
    doc = suite.build_suite(frf, seed=2, log=lambda m: None)
    for name, r in doc["controllers"].items():
        assert 0 < r["rp_peak"] < 1 and r["stable"], name
        assert np.all(np.isfinite(r["nominal_plant"]["continuous"]["den"])), name
    b = [doc["controllers"][n]["break_frequency_rad_s"] for n in "ABCDEF"]
    assert b[-1] < b[0]

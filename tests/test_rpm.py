"""One rule for the plug-ins at another number of samples per revolution: `generate --rpm 300`
makes the firmware the emulator runs, and that firmware tracks the cam on the rig."""
from generator import cli
from generator.codegen import render
from generator.core.suitefile import load_suite
from generator.design.plugins import plugins_for_n
from generator.reference.controllers import plugin_designs
from sim.boards import emulator as em
from sim.experiments.tracking import TrackingCase, run_case


def test_plugins_for_n_keeps_the_stored_design_and_designs_for_another_n(default_suite_file):
    entry = load_suite(default_suite_file)["controllers"]["F"]
    assert plugins_for_n(entry, 200) is entry["plugins"]
    at_400 = plugins_for_n(entry, 400)
    assert at_400["rc"]["n"] == 400
    rc, ff = plugin_designs(entry, 400)                   # the reference controller's view: the same design
    assert rc.n == 400 and list(rc.m_taps) == at_400["rc"]["m_taps"] and list(ff.num) == at_400["ff"]["num"]


def test_generate_at_300_rpm_is_the_emulated_firmware_and_tracks(default_suite_file, tmp_path):
    out = tmp_path / "fw"
    assert cli.main(["generate", "--suite", str(default_suite_file), "--target", "host", "--rpm", "300",
                     "--controllers", "F", "--out", str(out), "--unverified"]) == 0
    suite = load_suite(default_suite_file)
    model = em.firmware_model(suite, em._cam_table(None, 300.0), ["F"])
    assert model["cam"]["n"] == 400 and model["controllers"][0]["rc"]["n"] == 400
    render.render(model, "host", tmp_path / "emu")
    for name in ("hc_data.c", "hc_ctrl.c", "hc_config.h"):
        assert (out / name).read_bytes() == (tmp_path / "emu" / name).read_bytes(), name
    res = em.run_case_c(suite, TrackingCase("F", 1.0, rpm=300.0))
    assert res["engine"] == "c"
    assert not res["unstable"], res["reason"]
    assert res["steady"]
    ref = run_case(suite, TrackingCase("F", 1.0, rpm=300.0))        # the Python reference, same N = 400
    assert (res["settle_cycles"], res["steady"]) == (ref["settle_cycles"], ref["steady"])
    for k in ("max_um", "rms_um", "c2c_um"):
        assert abs(res["metrics"][k] - ref["metrics"][k]) <= 0.01 * ref["metrics"][k], k
    print({k: round(v, 2) for k, v in res["metrics"].items()})
    assert res["metrics"]["max_um"] < 0.01 * 9.4e3          # within 1 % of the 9.4 mm lift

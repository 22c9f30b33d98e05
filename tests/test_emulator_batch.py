"""Batch emulator: the generated firmware in C against the rig agrees with the Python reference
loop on Table III metrics, reuses its cached build, and keeps instances independent."""
import json
import shutil

import numpy as np
import pytest

from generator.cli import main
from sim.boards import emulator as em
from generator.reference.controllers import BASELINE
from sim.experiments.tracking import TrackingCase, run_case

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

CASES = [TrackingCase("F", 1.0), TrackingCase("A", 1.0), TrackingCase("F", 0.1), TrackingCase("A", 0.1),
         TrackingCase("F", 1.0, ("fb",)), TrackingCase("F", 1.0, ("fb", "rc"))]
METRICS = ("max_um", "rms_um", "c2c_um", "max_std_um", "rms_std_um", "c2c_std_um")


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.label().replace(" ", "_"))
def test_c_engine_agrees_with_python_reference(default_suite, case):
    ref = run_case(default_suite, case)
    out = run_case_checked(default_suite, case)
    assert out["engine"] == "c"
    assert out["unstable"] == ref["unstable"]
    if ref["unstable"]:
        return
    for k in METRICS:
        rel = abs(out["metrics"][k] - ref["metrics"][k]) / max(abs(ref["metrics"][k]), 1e-12)
        assert rel < 0.01, f"{case.label()} {k}: C {out['metrics'][k]:.4f} vs Python {ref['metrics'][k]:.4f} um"
    assert out["error_m"].shape == ref["error_m"].shape
    assert (out["settle_cycles"], out["steady"]) == (ref["settle_cycles"], ref["steady"])
    speed = out["sim_s"] / out["wall_s"]
    print(f"{case.label()}: {speed:.0f}x real time")
    assert speed > 10          # the aim is >= 200x on an idle core; this only catches a Python loop


def run_case_checked(suite, case):
    out = em.run_case_c(suite, case)
    assert set(out) >= {"metrics", "unstable", "reason", "error_m", "engine"}
    return out


def test_baseline_runs_in_python_and_says_so(default_suite):
    case = TrackingCase(BASELINE, 1.0, ("rc",), settle_cycles=5)
    out = em.run_case_c(default_suite, case)
    assert out["engine"] == "python"
    assert out["metrics"] == run_case(default_suite, case)["metrics"]


def test_build_is_cached_and_instances_are_independent(default_suite):
    from sim.rigparams import load_rig
    params = load_rig()
    lib1, model = em.case_library(default_suite, None, 600.0, params, 1.0)
    mtime = lib1.stat().st_mtime_ns
    lib2, _ = em.case_library(default_suite, None, 600.0, params, 1.0)
    assert lib1 == lib2 and lib2.stat().st_mtime_ns == mtime            # not rebuilt
    assert lib1.parent.parent.name == "emu"
    a, b = em.Emulator(lib1, params, seed=0), em.Emulator(lib1, params, seed=0)
    rn = np.resize(em._cam_table(None, 600.0), 400)
    ra = a.track(rn)
    assert a.signals()["sample_index"] == 400 and b.signals()["sample_index"] == 0   # private state
    rb = b.track(rn)
    np.testing.assert_array_equal(ra["v_m"], rb["v_m"])                    # same seed, same run
    a.reset(seed=0)
    np.testing.assert_array_equal(a.track(rn)["v_m"], ra["v_m"])          # reset restores everything


def test_divergence_is_reported_like_the_reference(default_suite):
    """A rig with a tenth of the supply pressure cannot follow the full-scale cam: both engines
    say unstable (or both not), and the C one gives a reason."""
    from sim.rigparams import load_rig
    params = load_rig()
    weak = params.with_values(hydraulics_p_supply=params.values["hydraulics_p_supply"] * 0.05)
    case = TrackingCase("F", 1.0, ("fb",), settle_cycles=3)
    ref, out = run_case(default_suite, case, weak), em.run_case_c(default_suite, case, weak)
    assert out["unstable"] == ref["unstable"]
    assert out["reason"] == ref["reason"]


def test_emulate_batch_cli_prints_track_metrics(default_suite_file, capsys):
    argv = ["--suite", str(default_suite_file), "--controller", "F", "--scale", "0.3", "--json",
            "--settle-cycles", "10"]
    assert main(["emulate", "--batch", *argv]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert "real time" in cap.err
    assert main(["track", *argv]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert set(out) == set(METRICS) | {"saturation"} == set(ref)
    assert out["saturation"] == pytest.approx(ref["saturation"], abs=2e-3)   # one rig model counts in both engines
    for k in METRICS:
        assert out[k] == pytest.approx(ref[k], rel=0.01)


@pytest.mark.parametrize("argv, needle", [
    (["--batch", "--controller", "G"], "not in the suite"),
    (["--batch"], "needs --controller"),
    (["--batch", "--controller", "F", "--scale", "1.5"], "(0, 1]"),
    (["--batch", "--controller", "F", "--plugins", "rc"], "including fb"),
    (["--serve", "--port", "socket://10.1.2.3:4000"], "loopback"),
    (["--serve", "--baud", "100"], "too slow"),
])
def test_emulate_refuses_bad_arguments(default_suite_file, capsys, argv, needle):
    assert main(["emulate", "--suite", str(default_suite_file), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_cam_tracking_in_c_chunks_is_the_host_loop_bit_for_bit(default_suite):
    """Emulator.track_cam (one C call for many chunks, the ramp tests' engine) makes exactly the
    calls a Python loop of track() + read_tx() makes: the same error, scale and controller, to
    the bit, through a scale ramp the board makes itself (controller F, board defaults)."""
    from generator.core import wire as pr
    from generator.core.cam import CamReference
    from sim.rigparams import load_rig
    rig, cam = load_rig(), CamReference()
    lib, _ = em.case_library(default_suite, None, 600.0, rig, 0.2, realtime=True)
    table = np.asarray(cam.samples, float)
    chunk, n_chunks = 20, 400

    def board():
        emu = em.Emulator(lib, rig, seed=3, n_per_rev=cam.n)
        emu.command(pr.encode_set_controller(1, emu.controller_names().index("F"))
                    + pr.encode_set_scale_rate(2, 0.5) + pr.encode_set_cam_scale(3, 0.9))
        return emu
    py, e_py, sc_py, ctl_py = board(), [], [], []
    for j in range(n_chunks):
        s_now = py.sig.cam_scale
        rec = py.track(s_now * table[(j * chunk + 1 + np.arange(chunk)) % cam.n])
        e_py.append(rec["r_m"] - rec["y_m"])
        sig = py.sig
        sc_py.append(sig.cam_scale)
        ctl_py.append(sig.controller)
        py.read_tx()
    c = board()
    first = c.track_cam(150, chunk, table, 0)
    rest = c.track_cam(n_chunks - 150, chunk, table, 150 * chunk)
    assert first["chunks"] == 150 and rest["chunks"] == n_chunks - 150 and rest["reason"] == 0
    e_c = np.concatenate([first["e_m"], rest["e_m"]])
    assert np.array_equal(e_c, np.concatenate(e_py))
    assert np.array_equal(np.r_[first["scale"], rest["scale"]], sc_py)
    assert list(np.r_[first["controller"], rest["controller"]]) == ctl_py
    assert sc_py[0] < 0.25 and sc_py[-1] > 0.85            # the ramp happened inside the compared run
    assert py.ticks == c.ticks == n_chunks * chunk

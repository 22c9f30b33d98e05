"""Electronic camming at any master speed (issue 29, docs/camming.md): the stored plug-ins serve
every N, master profiles, the fractional-period memory and its master-lag block, the speed range,
and the speed sweep, ripple and fault of the generated firmware on the rig (C engine)."""
import json

import numpy as np
import pytest

from generator.core.errors import InputError
from generator.core.master import (SPEED_RANGE_RPM, check_speed, constant, load_master_csv, parse_master,
                                   ticks_per_rev)
from generator.reference.blocks import MasterLag, RepetitiveController, lag_weights


def test_plugins_at_another_n_are_the_suites_own_design(default_suite):
    from generator.design.plugins import plugins_for_n
    entry = default_suite["controllers"]["F"]
    stored = entry["plugins"]["rc"]
    for n in (240, 2000 / 9):                       # 500 r/min and 540 r/min (not a whole number)
        rc = plugins_for_n(entry, n)["rc"]
        assert rc["n"] == n
        assert {k: v for k, v in rc.items() if k != "n"} == {k: v for k, v in stored.items() if k != "n"}


def test_master_profiles_and_their_counts(tmp_path):
    c = constant(600.0).counts(0, 400, 12800)
    assert np.array_equal(c, (64 * np.arange(400)) % 12800)          # the paper's master, exactly
    ramp = parse_master("ramp:300:600:10:2")
    t = np.array([0.0, 1.9, 7.0, 12.5, 20.0])
    assert np.allclose(ramp.rpm(t), [300, 300, 450, 600, 600], atol=1e-3)
    assert np.all(np.diff(ramp.rev(np.linspace(0, 20, 2001))) > 0)
    rip = parse_master("ripple:600:0.02:5")
    assert rip.speed_bounds(1.0) == pytest.approx((588.0, 612.0))
    assert rip.rpm(np.array([0.05]))[0] == pytest.approx(612.0, rel=1e-6)   # sin peak at 1/(4 f)
    step = parse_master("step:300:600:1")
    assert step.rpm(np.array([0.5, 1.5])) == pytest.approx([300.0, 600.0])
    p = tmp_path / "m.csv"
    p.write_text("time_s,rpm\n0,600\n1,600\n2,300\n")
    prof = load_master_csv(p)
    assert prof.rev(np.array([1.0]))[0] == pytest.approx(10.0)
    assert prof.speed_bounds(2.0)[0] == pytest.approx(300.0, rel=2e-3)
    for bad in ("ramp:300:600", "ripple:600:0.7:2", "fast", "-5", "step:300:0:1"):
        with pytest.raises(InputError):
            parse_master(bad)
    bad_csv = tmp_path / "b.csv"
    bad_csv.write_text("time_s,angle_deg\n0,0\n1,10\n1,20\n")
    with pytest.raises(InputError, match="time must ascend"):
        load_master_csv(bad_csv)
    with pytest.raises(InputError, match="speed range"):
        check_speed(200.0, 600.0)
    check_speed(*SPEED_RANGE_RPM)


def test_lag_interpolator_is_passive_and_exact_for_cubics():
    w = np.linspace(0, np.pi, 1001)
    for f in (0.0, 0.1, 0.25, 0.5, 0.75, 0.99):
        for pts in (2, 4):
            h = sum(c * np.exp(1j * w * o) for o, c in lag_weights(f, pts))
            assert np.max(np.abs(h)) <= 1 + 1e-12          # condition (18)'s level is not raised
        poly = lambda t: 0.3 - 1.2 * t + 0.7 * t ** 2 - 0.05 * t ** 3
        assert sum(c * poly(o) for o, c in lag_weights(f, 4)) == pytest.approx(poly(-f), abs=1e-12)
    assert lag_weights(0.0, 4) == [(0, 1.0)]


def test_master_lag_holds_the_period_of_a_speed_that_is_no_whole_number_of_ticks():
    """Held against the count jitter (1/590 tick at 540 r/min), then one step onto the estimate's
    mean after ceil(lag_max) = 481 ticks inside the dead band (at tick 702: 2.3e-6 tick off 2000/9
    measured, from 1.9e-4 before it), then held for good; a whole-tick speed never moves."""
    cpr = 64 * 2048
    ml = MasterLag(cpr, ticks_per_rev(900), ticks_per_rev(250), 222)
    lags = np.array([ml.step(x) for x in constant(540.0).counts(0, 6000, cpr)])
    assert np.all(np.abs(lags[300:] - 2000 / 9) < 2e-3)
    assert np.count_nonzero(np.diff(lags[300:])) == 1  # one re-centring step, no flapping
    after = lags[1200:]
    assert np.unique(after).size == 1                  # held: the count jitter does not reach the memory
    assert abs(after[0] - 2000 / 9) < 1e-4
    ml = MasterLag(12800, ticks_per_rev(900), ticks_per_rev(250), 200)
    assert {ml.step(x) for x in constant(600.0).counts(0, 1000, 12800)} == {200.0}


@pytest.mark.parametrize("settle, off", [(None, 1e-3), (10 ** 9, 5e-3)])
def test_master_lag_recentres_on_the_mean_period_after_a_ramp(settle, off):
    """300 -> 600 r/min in 2 s: without the re-centring (settle never reached) the held period stays
    where the estimate last left the dead band, 200.0061 ticks measured; with it 200.00005."""
    cpr = 64 * 2048
    prof = parse_master("ramp:300:600:2:0")
    ml = MasterLag(cpr, ticks_per_rev(900), ticks_per_rev(250), 400, settle=settle)
    lags = np.array([ml.step(x) for x in prof.counts(0, 7000, cpr)])
    assert np.unique(lags[-1000:]).size == 1
    assert (abs(lags[-1] - 200.0) < off) == (settle is None)


def _memory_loop(rc_design, lag, interp, revs=40):
    """The memory against the nominal closed loop: e = d - T_o u_rc, d periodic with period lag."""
    c = RepetitiveController(rc_design, n_max=480, interp=interp)
    c.set_lag(lag)
    b = np.r_[np.zeros(rc_design.d), rc_design.b_cl]
    a = rc_design.a_cl
    n = int(revs * lag)
    k = np.arange(n)
    d = sum(np.sin(2 * np.pi * h * k / lag + h) / h for h in range(1, 27)) * 1e-4
    uh, yh, e = np.zeros(b.size), np.zeros(a.size - 1), np.zeros(n)
    for i in range(n):
        y = (b[1:] @ uh[:-1] - a[1:] @ yh) / a[0]
        e[i] = d[i] - y
        uh = np.r_[c.step(e[i]), uh[:-1]]
        yh = np.r_[y, yh[:-1]]
    return np.sqrt(np.mean(e[-int(lag) * 3:] ** 2)), np.sqrt(np.mean(d ** 2))


def test_fractional_memory_learns_a_period_of_no_whole_number_of_ticks(default_suite):
    """Cubic Lagrange learns a 222.22-tick period nearly as well as the whole-tick memory learns
    222 (the choice of docs/camming.md); linear interpolation leaves several times more."""
    from generator.reference.controllers import plugin_designs
    rc, _ = plugin_designs(default_suite["controllers"]["F"], 222)
    whole, d = _memory_loop(rc, 222.0, 4)
    cubic, _ = _memory_loop(rc, 2000 / 9, 4)
    linear, _ = _memory_loop(rc, 2000 / 9, 2)
    print(f"residual RMS / disturbance RMS: whole {whole / d:.2e}, cubic {cubic / d:.2e}, linear {linear / d:.2e}")
    assert cubic < 0.01 * d and cubic < 1.5 * whole
    assert linear > 2 * cubic


def test_memory_follows_a_rippling_master(default_suite):
    """The period from the master-lag block (2 % ripple at 2 Hz, counts of a 131072-count master):
    the memory against the nominal F loop learns a disturbance periodic in the master's angle to
    under 3 % of it (1.65 % measured; 0.21 % at constant speed).  With 1/B^+ run after the read
    (the realisation before this change) the same loop diverged on the rig within 0.12 s."""
    from generator.reference.controllers import plugin_designs
    rc, _ = plugin_designs(default_suite["controllers"]["F"], 200)
    prof = parse_master("ripple:600:0.02:2")
    cpr = 64 * 2048
    c = RepetitiveController(rc, n_max=481)
    ml = MasterLag(cpr, ticks_per_rev(900), ticks_per_rev(250), 200)
    b = np.r_[np.zeros(rc.d), rc.b_cl]
    a = rc.a_cl
    n = 6000
    th = prof.rev(np.arange(n) * 0.5e-3)
    counts = prof.counts(0, n, cpr)
    d = sum(np.sin(2 * np.pi * h * th + h) / h for h in range(1, 27)) * 1e-4
    uh, yh, e = np.zeros(b.size), np.zeros(a.size - 1), np.zeros(n)
    for i in range(n):
        c.set_lag(ml.step(counts[i]))
        y = (b[1:] @ uh[:-1] - a[1:] @ yh) / a[0]
        e[i] = d[i] - y
        uh = np.r_[c.step(e[i]), uh[:-1]]
        yh = np.r_[y, yh[:-1]]
    tail = np.sqrt(np.mean(e[-2000:] ** 2)) / np.sqrt(np.mean(d ** 2))
    print(f"ripple residual / disturbance RMS: {tail:.3g}")
    assert tail < 0.03


@pytest.mark.parametrize("spec", ("540", "ripple:600:0.02:2", "step:500:600:0.5"))
def test_python_twin_and_generated_c_agree_off_whole_ticks(default_suite, spec):
    """The Python reference (sim.experiments.tracking.PyMasterRun) and the generated C (sim.boards.emulator.MasterRun)
    at a speed of no whole number of ticks, under ripple and through a speed step (whose 20 % move
    of the period starts the relearn window, generator.reference.relearn, in both): the same
    metrics (measured equal to the printed digits, seed 0), asserted within 1 %."""
    from sim.boards.emulator import run_master_case_c
    from sim.experiments.tracking import TrackingCase, run_master_case
    case = TrackingCase("F", 1.0, settle_cycles=10)
    c = run_master_case_c(default_suite, case, parse_master(spec))
    p = run_master_case(default_suite, case, parse_master(spec))
    assert not c["unstable"] and not p["unstable"], (c["reason"], p["reason"])
    print(spec, {k: round(v, 3) for k, v in c["metrics"].items()})
    for k in ("max_um", "rms_um", "c2c_um"):
        assert abs(c["metrics"][k] - p["metrics"][k]) <= 0.01 * c["metrics"][k], k


def test_relearn_window_opens_on_a_speed_change_not_at_constant_speed_nor_under_ripple(default_suite, monkeypatch):
    """The learning-gain schedule (hc_ctrl.c relearn_on_speed): at a constant speed of no whole
    number of ticks and under the +-2 % ripple at 5 Hz the error is bit for bit that of a build
    without the schedule (relearn_revs 0: no window, the ripple's move of the period stays below
    the 5 % threshold; the speed-derivative memory m1 learns the ripple in both); a 500 -> 600 r/min
    step opens the window, so the error differs (32.4 um RMS over its 20 revolutions against 32.7
    without, where m1 learns through the step: 37.0 before m1)."""
    from sim.boards import emulator as em
    from sim.experiments.tracking import TrackingCase
    plain = em.batch_config_supervised

    def run(spec, off):
        cfg = (lambda *a, **k: {**plain(*a, **k), "relearn_revs": 0, "relearn_switch_revs": 0}) if off else plain
        monkeypatch.setattr(em, "batch_config_supervised", cfg)
        r = em.MasterRun(default_suite, TrackingCase("F", 1.0), parse_master(spec))
        e, why = r.run_revs(20)
        assert not why, why
        return e
    for spec in ("540", "ripple:600:0.02:5"):
        assert np.array_equal(run(spec, False), run(spec, True)), spec
    on, off = run("step:500:600:0.5", False), run("step:500:600:0.5", True)
    print(f"step 500 -> 600 r/min, RMS over 20 revolutions: {np.sqrt(np.mean(on ** 2)) * 1e6:.2f} um with the "
          f"window, {np.sqrt(np.mean(off ** 2)) * 1e6:.2f} without")
    assert not np.array_equal(on, off)


def test_speed_term_is_exactly_zero_at_a_constant_period_and_capped_under_ripple():
    """The speed-derivative memory's regressor (generator.reference.relearn.SpeedTerm, the twin of
    hc_ctrl.c speed_term): a held period gives delta == 0.0 exactly (so m1 learns and adds nothing);
    under a +-2 % ripple of the period delta follows it, within the cap delta^2 <= rho mean(delta^2);
    a relearn window holds the reference to the period (delta 0) and stops m1's learning."""
    from generator.reference.relearn import SpeedTerm
    st = SpeedTerm(0.5e-3 / 2.0, 2.0, 2.0, 0.005)
    assert st.gain == 0.5                                  # (k_relearn / k_r - 1) / rho
    assert all(st.step(2000 / 9, True, False) == 0.0 for _ in range(5000))
    st.reset()
    k = np.arange(40000)
    lag = 200.0 / (1 + 0.02 * np.sin(2 * np.pi * 2.0 * k * 0.5e-3))
    d = np.array([st.step(x, True, False) for x in lag])
    assert np.all(d[1:] ** 2 <= st.rho * 0.5e-3 + 1e-12) and st.p > 0.005 ** 2
    tail = slice(20000, None)
    assert np.corrcoef(d[tail], 200.0 / lag[tail] - 1)[0, 1] > 0.99
    assert st.step(210.0, True, True) == 0.0 and st.ref == 210.0 and not st.learning


def test_speed_memory_adds_nothing_at_a_constant_speed_and_learns_under_ripple(default_suite, monkeypatch):
    """The speed memories m1 and m2 (render.DEFAULT_CONFIG rc_speed, rc_speed_quad, on): at 540
    r/min (no whole number of ticks) the error is bit for bit that of the build without them; under
    a +-2 % ripple at 5 Hz it is not, and over revolutions 30-40 it is far smaller (measured 8.49
    against 23.51 um)."""
    from sim.boards import emulator as em
    from sim.experiments.tracking import TrackingCase
    plain = em.batch_config_supervised

    def run(spec, on, revs):
        monkeypatch.setattr(em, "batch_config_supervised",
                            lambda *a, **k: {**plain(*a, **k), "rc_speed": on, "rc_speed_quad": on})
        r = em.MasterRun(default_suite, TrackingCase("F", 1.0), parse_master(spec))
        e, why = r.run_revs(revs)
        assert not why, why
        return e
    assert np.array_equal(run("540", 1, 20), run("540", 0, 20))
    on, off = run("ripple:600:0.02:5", 1, 40), run("ripple:600:0.02:5", 0, 40)
    rms = [float(np.sqrt(np.mean(x[-len(x) // 4:] ** 2)) * 1e6) for x in (on, off)]
    print(f"ripple 5 Hz, RMS over revolutions 30-40: {rms[0]:.2f} um with m1, {rms[1]:.2f} without")
    assert rms[0] < 0.75 * rms[1]


def test_track_refuses_a_speed_outside_the_range(default_suite_file, capsys):
    from generator import cli
    assert cli.main(["track", "--suite", str(default_suite_file), "--controller", "F", "--rpm", "1000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "speed range 250-900 r/min" in err[0]
    assert cli.main(["track", "--suite", str(default_suite_file), "--controller", "F", "--rpm", "540"]) == 2
    assert "--engine c" in capsys.readouterr().err


def test_board_faults_when_the_master_leaves_the_speed_range(default_suite):
    """A step to 1000 r/min (beyond the build's 900): the board latches MASTER_SPEED."""
    from sim.boards.emulator import MasterRun
    from sim.experiments.tracking import TrackingCase
    run = MasterRun(default_suite, TrackingCase("F", 0.1), parse_master("step:600:1000:0.3"))
    why = ""
    while not why and run.k < 2000:
        _, why = run.run_ticks(10)
    assert why == "fault: MASTER_SPEED"
    assert 0.3 < run.k * run.emu.dt < 0.45                  # within a revolution of the step


LONG = 50                                   # the criteria's 50-cycle means and standard errors
F32 = "generic-f32"                         # the build that ships (engine c-f32)


def _sweep_rows(suite_path, scale, rig=None):
    """(rpm, 50-revolution mean RMS, its standard error) at each speed of
    sim.experiments.camming.SWEEP_RPM the rig can deliver the cam at (sim.camcheck.capacity_rpm);
    above it, the run must still complete (a 'failed' verdict, error far beyond eq. 21, is the
    rig's force limit, not the loop's).  The cells are store artefacts (speed_sweep): the demo's
    report draws the same ones (its coarse grid is a subset)."""
    from sim.experiments.camming import SWEEP_RPM, criterion_rows, speed_sweep
    rows = speed_sweep(suite_path, SWEEP_RPM, (scale,), rig=rig, engine="c-f32", show_progress=False)
    for r in rows:
        assert r["metrics"], (r["rpm"], r["reason"])                     # it ran (700 r/min included)
        assert not r["unstable"] or (r["failed"] and not r["within_capacity"]), (r["rpm"], r["capacity_rpm"], r["reason"])
    pairs = criterion_rows(rows, scale)
    print(json.dumps(pairs))
    return pairs


@pytest.mark.acceptance
# full scale missed by 0.6 % with k_r 0.5 (400 r/min 3.24 um vs 450 r/min 2.74, limit 3.19: the pump
# ripple's sidebands at 225 - h f0 are master harmonics only at 450 r/min, docs/camming.md); with the
# learning gain the design now chooses (k_r 0.25, least predicted error, issue 25) it holds: asserted
@pytest.mark.parametrize("scale", (1.0, 0.1))
def test_speed_sweep_error_does_not_rise_as_the_master_slows(pipeline_suite, scale):
    """F at 250-900 r/min in 50 r/min steps (8 of the 14 are no whole number of ticks a
    revolution), float32 build, the demo's suite: every speed runs, and within the rig's capacity
    each speed's 50-revolution mean RMS is at most 1.1x the next faster one's, within two
    standard errors."""
    from sim.experiments.camming import rises_as_it_slows
    assert not rises_as_it_slows(_sweep_rows(pipeline_suite[1], scale))


@pytest.mark.acceptance
def test_speed_sweep_holds_without_the_pumps_ripple(pipeline_suite):
    """The same sweep at full scale on the default rig with its 225 Hz pump ripple removed (a
    supply whose pulsation does not reach the actuator): the ripple, not synchronous with the
    master, is what raised 350/400/550/600 r/min; without it every pair within the capacity holds
    (2.73-3.06 um measured, 3.62 at 650 r/min)."""
    from sim.experiments.camming import rises_as_it_slows
    from sim.rigparams import load_rig
    rows = _sweep_rows(pipeline_suite[1], 1.0, rig=load_rig().with_values(hydraulics_ripple_rel=0.0))
    assert len(rows) >= 8 and not rises_as_it_slows(rows)


def test_sweep_criterion_flags_a_rise_and_passes_a_flat_sweep():
    """The rule the sweep tests and the report's figure share (sim.experiments.camming)."""
    from sim.experiments.camming import rises_as_it_slows
    flat = [(300, 3.0, 0.05), (350, 3.1, 0.05), (400, 3.0, 0.05)]
    assert rises_as_it_slows(flat) == []
    (miss,) = rises_as_it_slows([(400, 3.24, 0.043), (450, 2.74, 0.076)])
    assert miss[:2] == (400, 3.24) and miss[4] == pytest.approx(1.1 * 2.74 + 2 * np.hypot(0.043, 0.076), abs=1e-3)


def test_rig_capacity_at_the_declared_top_speed():
    """The existing force/flow check at speed: the default rig carries the full-scale lobe to
    646 r/min (the sweep's error rises from 650 r/min on), half scale past the 900 r/min top."""
    from sim.camcheck import capacity_rpm, top_speed_warnings
    from sim.rigparams import load_rig
    rig = load_rig()
    assert 600 < capacity_rpm(None, 1.0, rig) < 700
    assert capacity_rpm(None, 0.5, rig) > SPEED_RANGE_RPM[1]
    (line,) = top_speed_warnings(None, 1.0, rig, SPEED_RANGE_RPM[1])
    assert line.startswith("warning:") and "900 r/min" in line
    assert top_speed_warnings(None, 0.5, rig, SPEED_RANGE_RPM[1]) == []


@pytest.fixture(scope="module")
def steady_600(pipeline_suite):
    """The sweep's own full-scale 600 r/min cell (the same store artefact)."""
    from sim.experiments.camming import speed_sweep
    (row,) = speed_sweep(pipeline_suite[1], (600,), (1.0,), engine="c-f32", show_progress=False)
    return row["long"]["rms_um_mean"]


RIPPLE_SEEDS = (0, 1, 2)                    # rig noise seeds of the ripple criterion
RIPPLE_SETTLE = 200                         # revolutions before the 50 recorded: the speed memories' first-sideband
                                            # residual reaches its floor by about 160 (tools/ripple_spectrum.py);
                                            # the steady-state rule stopped anywhere from 25 to 300 on that tail


@pytest.fixture(scope="module")
def steady_600_seeds(pipeline_suite, steady_600):
    """Each ripple seed's own steady 600 r/min figure (the sweep's cell for that rig noise seed)."""
    from sim.experiments.camming import speed_sweep
    out = {0: steady_600}
    for s in RIPPLE_SEEDS[1:]:
        (row,) = speed_sweep(pipeline_suite[1], (600,), (1.0,), engine="c-f32", seed=s, show_progress=False)
        out[s] = row["long"]["rms_um_mean"]
    return out


@pytest.fixture(scope="module")
def ripple_rms(pipeline_suite):
    """{(seed, hz): 50-revolution mean RMS um} after RIPPLE_SETTLE revolutions of the ripple."""
    from sim.boards.emulator import run_master_case_c
    from sim.experiments.tracking import TrackingCase
    out = {}
    for seed in RIPPLE_SEEDS:
        for hz in (1, 2, 5):
            res = run_master_case_c(pipeline_suite[0], TrackingCase("F", 1.0, long_cycles=LONG, seed=seed,
                                                                    settle_cycles=RIPPLE_SETTLE),
                                    parse_master(f"ripple:600:0.02:{hz}"), target=F32)
            assert not res["unstable"], (seed, hz, res["reason"])
            out[seed, hz] = res["long"]["rms_um_mean"]
    print({k: round(v, 3) for k, v in out.items()})
    return out


@pytest.mark.acceptance
def test_ripple_runs_bounded(ripple_rms, steady_600_seeds):
    """+-2 % master ripple at 1, 2 and 5 Hz, float32 build: the loop stays bounded (it diverged
    within 0.12 s when 1/B^+ ran after the read); 0.9-1.4x the steady RMS measured with the
    speed-aware correction (3.6x / 4.1x / 6.5x without), under the 10x asserted here."""
    for (seed, hz), rms in ripple_rms.items():
        assert rms <= 10 * steady_600_seeds[seed], (seed, hz, rms, steady_600_seeds[seed])


@pytest.mark.acceptance
def test_ripple_rms_within_one_and_a_half_of_steady(ripple_rms, steady_600_seeds):
    """Issue 29: +-2 % master ripple at 1, 2 and 5 Hz, RMS at most 1.5x the steady 600 r/min
    figure, on rig noise seeds 0, 1 and 2, after the speed memories have learned (RIPPLE_SETTLE).
    Met by the speed-aware correction u_rc = m0 + delta m1 + q m2 (render.DEFAULT_CONFIG rc_speed,
    rc_speed_quad; docs/camming.md "A speed-aware correction"): worst 1.38x (seed 1, 2 Hz)
    measured; 3.6x / 4.1x / 6.5x without it (the memory periodic in angle learns the mean
    correction, not the part that follows the speed)."""
    ratios = {k: v / steady_600_seeds[k[0]] for k, v in ripple_rms.items()}
    print({k: round(v, 3) for k, v in ratios.items()})
    assert max(ratios.values()) <= 1.5, ratios


@pytest.fixture(scope="module")
def ramp_run(pipeline_suite):
    """The 300 -> 600 r/min ramp (10 s at 300 r/min first) the demo's report draws: the same
    store artefact (sim.experiments.camming.ramp_run)."""
    from sim.experiments.camming import ramp_run
    ramp = ramp_run(pipeline_suite[1], engine="c-f32")
    assert not ramp["reason"], ramp["reason"]
    assert ramp["ramp_start_rev"] == 50 and ramp["ramp_end_rev"] == 125 and len(ramp["rms_um"]) == 150
    return ramp


@pytest.mark.acceptance
def test_ramp_300_to_600_is_bounded_and_settles(ramp_run, steady_600):
    """Through the ramp the memory learns with k_relearn (0.5) in place of k_r (0.25): the relearn
    window that each 5 % move of the master's period opens (render.DEFAULT_CONFIG relearn_revs,
    relearn_speed_rel; docs/camming.md "The relearn schedule").  16.1 um measured at the top of the
    ramp (25.2 without the window)."""
    from sim.experiments.camming import ramp_settling
    s = ramp_settling(ramp_run, steady_600)
    print(s)
    assert s["through_max_rms_um"] < 25.0
    assert s["ratio_to_steady"] <= 1.25                      # 1.06x measured


@pytest.mark.acceptance
def test_ramp_back_within_ten_percent(pipeline_suite, ramp_run, steady_600_seeds):
    """Issue 29: back within 10 % of steady state (each rig noise seed's own 50-revolution mean)
    within 20 revolutions after the ramp, on the float32 build, rig noise seeds 0-2.  The master-lag
    block re-centres its held period on the estimate's mean once the speed is steady (hc_ctrl.c
    master_lag): before, the period stayed up to the dead band (0.01 tick) off 200 after the ramp
    and seeds 1-2 gave 1.116x and 1.143x (docs/camming.md "The ramp (step 4)").  The seed 1-2 ramps
    are two more store artefacts (about 3 s of CPU each)."""
    from sim.experiments.camming import ramp_run as run_ramp, ramp_settling
    ratios = {0: ramp_settling(ramp_run, steady_600_seeds[0], after=(15, 20))["ratio_to_steady"]}
    for s in RIPPLE_SEEDS[1:]:
        ramp = run_ramp(pipeline_suite[1], engine="c-f32", seed=s)
        assert not ramp["reason"], (s, ramp["reason"])
        ratios[s] = ramp_settling(ramp, steady_600_seeds[s], after=(15, 20))["ratio_to_steady"]
    print({s: round(r, 3) for s, r in ratios.items()})
    assert all(r <= 1.1 for r in ratios.values()), ratios


@pytest.mark.acceptance
def test_pil_ripple_case_agrees_with_the_emulator(default_suite):
    """One ripple case (+-2 % at 2 Hz) through lock-step PIL (the Cortex-M4F image on QEMU) and
    through the emulator's generic-f32 build, the target's arithmetic: RMS within 2 % (measured
    equal, docs/camming.md)."""
    from sim.boards import pil
    from sim.boards.emulator import MasterRun
    from sim.steady import settle_and_record
    from sim.experiments.tracking import TrackingCase
    from generator.core.metrics import tracking_metrics
    if pil.missing_tools():
        pytest.skip(pil.missing_tools())
    case = TrackingCase("F", 1.0, settle_cycles=10)
    prof = parse_master("ripple:600:0.02:2")
    res = pil.run_master_case_pil(default_suite, case, prof, timeout_s=10.0)
    assert not res["unstable"], res["reason"]
    run = MasterRun(default_suite, case, prof, target="generic-f32")
    st = settle_and_record(run.run_revs, run.m, 10, 5)
    host = tracking_metrics(st.error_m[-5 * run.m:], run.m, 5)
    print(f"ripple 2 Hz, RMS: PIL {res['metrics']['rms_um']:.4f} um, generic-f32 emulator {host['rms_um']:.4f} um")
    assert abs(res["metrics"]["rms_um"] - host["rms_um"]) <= 0.02 * host["rms_um"]


def _poly5_rows(angles_deg, amp_mm=4.7):
    """lift = A (1 - cos th), with its slope and curvature per degree: a C-infinity periodic cam."""
    th = np.radians(angles_deg)
    k = np.pi / 180
    return [(a, amp_mm * (1 - np.cos(t)), amp_mm * np.sin(t) * k, amp_mm * np.cos(t) * k * k)
            for a, t in zip(angles_deg, th)]


def test_poly5_cam_points_give_the_c2_profile(tmp_path):
    from generator.core.cam import load_cam_file
    rows = _poly5_rows([0, 40, 75, 150, 180, 250, 300, 360])          # non-equidistant, closed at 360
    p = tmp_path / "xyva.csv"
    p.write_text("angle_deg,lift_mm,vel_mm_per_deg,acc_mm_per_deg2\n"
                 + "".join(f"{a:g},{x:.12g},{v:.12g},{c:.12g}\n" for a, x, v, c in rows))
    x = load_cam_file(p, 720)
    th = 2 * np.pi * np.arange(720) / 720
    exact = 4.7e-3 * (1 - np.cos(th))
    assert np.max(np.abs(x - exact)) < 2e-6                 # quintic segments of 25-75 deg: < 2 um
    d2 = np.diff(np.r_[x, x[:2]], 2)                        # curvature continuous: no jump at the knots
    assert np.max(np.abs(np.diff(d2))) < 1e-8
    bad = tmp_path / "open.csv"
    rows[-1] = (360, rows[0][1], rows[0][2], rows[0][3] + 1e-3)
    bad.write_text("angle_deg,lift_mm,vel_mm_per_deg,acc_mm_per_deg2\n"
                   + "".join(f"{a:g},{x:.12g},{v:.12g},{c:.12g}\n" for a, x, v, c in rows))
    with pytest.raises(InputError, match="not C2-periodic: curvature"):
        load_cam_file(bad, 200)
    uneven = tmp_path / "points.csv"                        # non-equidistant master/slave points
    ang = np.sort(np.r_[0.0, np.random.default_rng(0).uniform(1, 359, 140)])
    uneven.write_text("angle_deg,lift_mm\n" + "".join(f"{a:.6f},{4.7 * (1 - np.cos(np.radians(a))):.9f}\n" for a in ang))
    assert np.max(np.abs(load_cam_file(uneven, 200) - 4.7e-3 * (1 - np.cos(2 * np.pi * np.arange(200) / 200)))) < 2e-6


@pytest.mark.acceptance
def test_engage_from_rest_at_three_master_angles(default_suite):
    """Stop to the hold, then resume at master angles 0, 0.3 and 0.62 revolution (the board's
    existing resume: the cam scale slews up from 0 at the build's rate): the reference starts at
    the hold position, its speed and acceleration stay within the cam's own at this speed, and
    no command change per tick exceeds the steady tracking's."""
    from generator.core import wire as pr
    from generator.core.cam import cam_kinematics, synth_cam
    from sim.boards.emulator import MasterRun
    from sim.experiments.tracking import TrackingCase
    kin = cam_kinematics(synth_cam(200), 10.0)
    for ang in (0.0, 0.3, 0.62):
        run = MasterRun(default_suite, TrackingCase("F", 1.0), constant(600.0))
        run.run_revs(20)
        steady = run.emu.track(np.zeros(2000), master=run.master.counts(run.k, 2000, run.cpr))
        run.k += 2000
        run.emu.command(pr.encode_stop(10))
        while run.emu.sig.state != pr.STATE["HOLDING"]:
            run.run_ticks(200)
        while (run.master.rev(np.array([run.k * run.emu.dt]))[0] - ang) % 1.0 > 0.005:
            run.run_ticks(1)
        run.emu.command(pr.encode_resume(11))
        rec = run.emu.track(np.zeros(4000), master=run.master.counts(run.k, 4000, run.cpr))
        r, v = rec["r_m"], rec["v_m"]
        assert abs(r[0]) < 1e-6, ang                               # from the hold (safe position 0)
        assert np.abs(np.diff(r)).max() / run.emu.dt <= 1.05 * kin.max_speed_m_s, ang
        assert np.abs(np.diff(r, 2)).max() / run.emu.dt ** 2 <= 1.05 * kin.max_accel_m_s2, ang
        assert np.abs(np.diff(v)).max() <= np.abs(np.diff(steady["v_m"])).max(), ang


def test_table3_at_a_speed_of_no_whole_number_of_ticks(default_suite_file, tmp_path, capsys):
    """`table3 --rpm 540` (222.2 ticks a revolution) runs every controller on the float32 build
    through the master-lag memory (F x1 2.87 um RMS measured, 50-cycle mean), without the Python
    baseline; --engine python refuses it with one line."""
    from generator import cli
    out = tmp_path / "t3.json"
    assert cli.main(["table3", "--suite", str(default_suite_file), "--engine", "c-f32", "--rpm", "540",
                     "--scales", "1", "--jobs", "1", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    full = [r for r in rows if tuple(r["case"]["plugins"]) == ("fb", "rc", "ff")]
    assert {r["case"]["controller"] for r in full} == {"A", "B", "C", "D", "E", "F"}
    assert all(r["case"]["rpm"] == 540 and not r["unstable"] and r["metrics"]["rms_um"] < 10 for r in full)
    assert "without the baseline" in capsys.readouterr().err
    assert cli.main(["table3", "--suite", str(default_suite_file), "--rpm", "540", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--engine c" in err[0]


def test_cam_out_to_rest_with_the_master_turning(default_suite):
    """Cam-out by the board's existing scale command (set_cam_scale 0, slewed at the build's
    0.5/s) at master angles 0, 0.3 and 0.62 revolution, 600 and 540 r/min, float32 build: the
    reference reaches the rest position exactly while the master turns on, its speed and
    acceleration stay within the cam's, no command change per tick exceeds the steady tracking's,
    and the slave is at rest within 20 um (8.4 um measured).  The error through the ramp-down
    peaks at 104 um (14 um steady; proportional to the slew rate, the memory relearning the
    ramp's s'·cam term): asserted bounded, not good (docs/camming.md)."""
    from generator.core import wire as pr
    from generator.core.cam import cam_kinematics, synth_cam
    from sim.boards.emulator import MasterRun
    from sim.experiments.tracking import TrackingCase
    kin = cam_kinematics(synth_cam(200), 10.0)
    for rpm, ang in ((600.0, 0.0), (540.0, 0.3), (600.0, 0.62)):
        run = MasterRun(default_suite, TrackingCase("F", 1.0), constant(rpm), target="generic-f32")
        run.run_revs(30)
        steady = run.emu.track(np.zeros(2000), master=run.master.counts(run.k, 2000, run.cpr))
        run.k += 2000
        while (run.master.rev(np.array([run.k * run.emu.dt]))[0] - ang) % 1.0 > 0.005:
            run.run_ticks(1)
        run.emu.command(pr.encode_set_cam_scale(20, 0.0))
        rec = run.emu.track(np.zeros(6000), master=run.master.counts(run.k, 6000, run.cpr))
        r, v, y = rec["r_m"], rec["v_m"], rec["y_m"]
        assert run.emu.sig.first_fault == 0 and np.all(r[-1000:] == 0.0), (rpm, ang)
        assert np.abs(np.diff(r)).max() / run.emu.dt <= kin.max_speed_m_s, (rpm, ang)
        assert np.abs(np.diff(r, 2)).max() / run.emu.dt ** 2 <= kin.max_accel_m_s2, (rpm, ang)
        assert np.abs(np.diff(v)).max() <= np.abs(np.diff(steady["v_m"])).max(), (rpm, ang)
        assert np.abs(y[-1000:]).max() < 20e-6 and np.abs(r - y).max() < 200e-6, (rpm, ang)


# --- table change at a stated master angle (select_cam; docs/camming.md "Table change") --------
def _second_lobe():
    """The incoming table: the suite's lobe family with a 1.3x nose radius (a blunter, fuller
    nose, as a different cam of the same camshaft)."""
    from generator.core.cam import FLANK_RADIUS_M, NOSE_RADIUS_M, _lobe
    return _lobe(200, 1.3 * NOSE_RADIUS_M, FLANK_RADIUS_M)


def _track(run, n):
    """n ticks on the emulated board (r, y and v of each), the master following run.master."""
    rec = run.emu.track(np.zeros(n), master=run.master.counts(run.k, n, run.cpr))
    run.k += rec["ticks"]
    assert rec["ticks"] == n and run.emu.sig.first_fault == 0, (rec["reason"], run.emu.sig.first_fault)
    return rec


def _settled(suite, cam_profile_m=None, revs=40):
    """F x1 at 600 r/min (200 ticks a revolution, angle 0 at tick 0) on the float32 build with two
    cam tables, `revs` revolutions tracked."""
    from sim.boards.emulator import MasterRun
    from sim.experiments.tracking import TrackingCase
    run = MasterRun(suite, TrackingCase("F", 1.0), constant(600.0), target="generic-f32",
                    alt_profiles_m=[_second_lobe()], cam_profile_m=cam_profile_m)
    run.run_revs(1)
    _track(run, revs * 200 - run.k)
    return run


@pytest.fixture(scope="module")
def table_change(default_suite):
    """40 revolutions on table 0, two recorded, select_cam(1, 0.3 rev), 30 revolutions recorded;
    and table 1's own steady state (40 revolutions settled, 20 recorded)."""
    from generator.core import wire as pr
    run = _settled(default_suite)
    before = _track(run, 400)
    run.emu.read_tx()
    run.emu.command(pr.encode_select_cam(30, 1, 0.3))
    after = _track(run, 30 * 200)
    acks = [f.values for f in pr.FrameDecoder().feed(run.emu.read_tx()) if f.name == "ack"]
    run.emu.command(pr.encode_select_cam(31, 7, 0.0))          # no table 7: rejected, out of range
    _track(run, 2)
    acks += [f.values for f in pr.FrameDecoder().feed(run.emu.read_tx()) if f.name == "ack"]
    own = _settled(default_suite, _second_lobe())
    steady_b = _track(own, 20 * 200)
    return {"run": run, "before": before, "after": after, "steady_b": steady_b, "acks": acks}


def test_select_cam_changes_table_at_the_angle_bumpless(table_change):
    """The ACK is DEFERRED (AT_MASTER_ANGLE), a table the build lacks is REJECTED; until the
    angle the reference is table 0's; the board is on table 1 after the quarter-revolution
    blend; through the change the reference's speed and acceleration stay within the two cams'
    own and the command's largest change a tick within steady tracking's (no step)."""
    from generator.core import wire as pr
    from generator.core.cam import cam_kinematics, synth_cam
    tc = table_change
    ack = {a["cmd_seq"]: a for a in tc["acks"] if a["cmd_id"] == pr.BY_NAME["select_cam"].id}
    assert (ack[30]["result"], ack[30]["reason"]) == (pr.RESULT["DEFERRED"], pr.REASON["AT_MASTER_ANGLE"])
    assert (ack[31]["result"], ack[31]["reason"]) == (pr.RESULT["REJECTED"], pr.REASON["OUT_OF_RANGE"])
    assert tc["run"].emu.sig.cam_table == 1
    r0, r = tc["before"]["r_m"], tc["after"]["r_m"]
    assert np.array_equal(r[:58], r0[:58])         # angle 0 .. 0.29 rev: table 0's reference, unchanged
    assert not np.array_equal(r[60:120], r0[60:120])
    assert np.array_equal(r[-200:], tc["steady_b"]["r_m"][-200:])   # then table 1's (same angle, scale 1)
    kin = [cam_kinematics(c, 10.0) for c in (synth_cam(200), _second_lobe())]
    dt = tc["run"].emu.dt
    assert np.abs(np.diff(r)).max() / dt <= 1.05 * max(k.max_speed_m_s for k in kin)
    assert np.abs(np.diff(r, 2)).max() / dt ** 2 <= 1.05 * max(k.max_accel_m_s2 for k in kin)
    dv = max(np.abs(np.diff(tc["before"]["v_m"])).max(), np.abs(np.diff(tc["steady_b"]["v_m"])).max())
    assert np.abs(np.diff(tc["after"]["v_m"])).max() <= dv


def _per_rev(rec):
    e = (rec["r_m"] - rec["y_m"]).reshape(-1, 200)
    return np.sqrt(np.mean(e ** 2, axis=1)), np.abs(e).max(axis=1)


@pytest.mark.acceptance
def test_table_change_transient_is_bounded(table_change):
    """After select_cam every revolution's largest error stays below twice table 1's steady
    per-revolution maximum (24.8 um measured against 13.7 +- 2.9 um), and from the 10th
    revolution on the RMS is back within table 1's steady mean plus 2 standard deviations."""
    rms, mx = _per_rev(table_change["after"])
    rms_b, mx_b = _per_rev(table_change["steady_b"])
    assert mx.max() <= 2 * mx_b.mean(), (np.round(mx * 1e6, 1), mx_b.mean() * 1e6)
    assert rms[10:].mean() <= rms_b.mean() + 2 * rms_b.std() / np.sqrt(20)


@pytest.mark.acceptance
@pytest.mark.xfail(strict=True, reason="issue 29's table-change criterion is not met: the carried-over memory "
                   "relearns the tables' difference over about 8 revolutions, per-revolution RMS up to 5.86 um "
                   "against table 1's steady 3.83 + 2 x 0.61 um (measured 2026-12-18, k_r 0.25; a relearn window "
                   "from the blend: 5.91, docs/camming.md)")
def test_table_change_transient_within_the_incoming_tables_steady_error(table_change):
    """Issue 29: no transient above the incoming table's steady error plus its spread: every
    revolution after select_cam has an RMS error at most table 1's steady per-revolution mean
    plus 2 standard deviations."""
    rms, _ = _per_rev(table_change["after"])
    rms_b, _ = _per_rev(table_change["steady_b"])
    assert rms.max() <= rms_b.mean() + 2 * rms_b.std(), (np.round(rms * 1e6, 2), rms_b.mean() * 1e6)

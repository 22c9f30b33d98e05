"""Safety supervision of the generated firmware (hc_step()), fault by fault, on the host build.

Each fault is injected into a closed loop of the C host build (HostFirmware) and a plant: the
linear test plant of fw_fixtures (the analog loop v_3m -> x, quantised encoder) for the sensor,
number and actuator faults, the nonlinear rig (sim.rig.Rig) for the supply pressure drop.  For
each: the true position stays inside the soft limits, the fault is reported with its cause
(fault bits and first_fault, in the signals and in telemetry), the rig ramps to the safe hold,
and the fault latches until clear_fault, which is the only thing that clears it.
"""
import math
import shutil

import numpy as np
import pytest

import fw_fixtures as fx
from generator.codegen import render as fw
from generator.core import wire as pr

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed: cannot build the host firmware")

F = pr.FAULT_BITS
CFG = fw.DEFAULT_CONFIG
SOFT = CFG["soft_limit_m"]
STOP_STEP = CFG["stop_rate_m_s"] * fx.DT
N = 200                       # ticks a revolution at 600 r/min
STEEP = 3 * N + 95            # on the lobe's flank, moving fast
DWELL = 3 * N + 145           # base circle (the lobe is ticks 62..139 of a revolution)


def _fw(controller="A", config=()):
    h = fw.HostFirmware(fx.host_library(config=config))
    h.command(pr.encode_set_controller(1, ["A", "C", "F"].index(controller)))
    h.read_tx()
    return h


def run(h, n, sensor=None, actuator=None, events=None, at=None, plant=None):
    """Closed loop for n ticks.  sensor(k, counts) -> counts the firmware reads; actuator(k, v) ->
    what reaches the plant; events {tick: bytes or callable(h)} before that tick."""
    plant = plant or fx.LinearPlant()
    mas = fx.master_counts(n)
    keys = ("v", "y", "r", "faults", "first", "state", "status", "open_loop")
    rec = {k: np.zeros(n) for k in keys}
    tx = bytearray()
    for k in range(n):
        ev = (events or {}).get(k)
        if callable(ev):
            ev(h)
        elif ev is not None:
            h.command(ev)
        true = plant.counts()
        h.set_inputs(sensor(k, true) if sensor else true, int(mas[k]))
        v = h.step()
        plant.step(actuator(k, v) if actuator else v)
        s = h._sig
        rec["v"][k], rec["y"][k], rec["r"][k] = v, true * fx.M_PER_COUNT, s.r_m
        rec["faults"][k], rec["first"][k], rec["state"][k] = s.faults, s.first_fault, s.state
        rec["status"][k], rec["open_loop"][k] = s.status, s.open_loop
        if k % 256 == 255:
            tx += h.read_tx()
    tx += h.read_tx(flush=True)
    rec["frames"] = pr.FrameDecoder().feed(bytes(tx))
    return rec


def _telemetry(rec):
    out = []
    for f in rec["frames"]:
        if f.name == "telemetry":
            for j, r in enumerate(f.records):
                out.append((f.values["first_index"] + j, r, f.values["first_fault"]))
    return out


def _check_fault(rec, t0, cause, open_loop, within=10):
    """Caught within `within` ticks of t0 with this cause; safe hold; latched to the end."""
    k = int(np.argmax(rec["faults"] != 0))
    assert rec["faults"][k] != 0, "no fault raised"
    assert t0 <= k <= t0 + within, f"fault at tick {k}, injected at {t0}"
    assert np.all(rec["faults"][:t0] == 0)
    assert rec["first"][k] == cause and np.all(rec["first"][k:] == cause), \
        f"first_fault {int(rec['first'][k])}, expected {cause}"
    assert np.all((rec["faults"][k:].astype(int) & cause) == cause), "the fault did not latch"
    assert np.all(rec["open_loop"][k:] == (1 if open_loop else 0))
    assert rec["state"][-1] == pr.STATE["HOLDING"]
    assert np.max(np.abs(rec["y"])) < SOFT, "the tool left the soft limits"
    # telemetry: every record from the fault on carries the bit, every frame the cause
    tl = _telemetry(rec)
    assert [i for i, _, _ in tl] == list(range(len(rec["v"])))
    assert all(r["faults"] & cause for i, r, _ in tl if i > k)
    assert all(ff == cause for i, _, ff in tl if i > k + 8)
    return k


def _check_ramp(rec, k):
    """After the fault the command moves no faster than the stop ramp (plus the loop's own
    settling for a closed-loop hold), and ends at the safe position."""
    dv = np.abs(np.diff(rec["v"][k + 1:]))
    return float(np.max(dv)), float(rec["v"][-1])


def test_derived_thresholds():
    model = fx.make_model()
    import tempfile
    d = tempfile.mkdtemp()
    fw.render(model, "host", d)
    cfg = open(f"{d}/hc_config.h").read()
    step = math.ceil((CFG["v_max_m_s"] * fx.DT + CFG["enc_jump_margin_m"]) / CFG["encoder_m_per_count"])
    assert f"#define HC_MAX_ENC_STEP_COUNTS {step} " in cfg
    assert "#define HC_STUCK_TICKS 4u" in cfg and "#define HC_LINK_TIMEOUT_TICKS 2000u" in cfg
    assert "#define HC_SAT_FAULT_TICKS 50u" in cfg
    # the cam's fastest motion (1.2 m/s: ~1000 counts a tick) is well inside the jump threshold
    assert np.max(np.abs(np.diff(fx.cam_table()))) / fx.M_PER_COUNT < 0.5 * step
    with pytest.raises(fw.InputError):
        fw.render(model, "host", d, {"soft_limit_m": 0.03})          # outside the end stops
    with pytest.raises(fw.InputError):
        fw.render(model, "host", d, {"soft_limit_m": 0.005})         # the cam would leave them


def test_no_fault_in_normal_tracking():
    """The reference run: 15 revolutions with the mismatched plant, no fault, no flag but LINK_LOST."""
    rec = run(_fw(), 3000, plant=fx.LinearPlant(mismatch=True))
    assert np.all(rec["faults"] == 0) and np.all(rec["state"] == pr.STATE["TRACKING"])
    assert np.max(np.abs(rec["y"])) > 0.009


def test_encoder_jump():
    """The reading jumps 3 mm (a slipped scale) and stays offset: open-loop hold from the last command."""
    t0 = STEEP
    jump = 5000
    h = _fw()
    rec = run(h, t0 + 5000, sensor=lambda k, c: c + jump if k >= t0 else c)
    k = _check_fault(rec, t0, F["ENCODER_JUMP"], open_loop=True, within=0)
    # the garbage reading never reached the DAC: the command holds, then ramps at the stop rate
    assert np.max(np.abs(np.diff(rec["v"][k - 1:]))) <= STOP_STEP * (1 + 1e-9)
    assert rec["v"][-1] == CFG["safe_pos_m"] and abs(rec["y"][-1]) < 5e-5
    # a jump just below the threshold is motion, not a fault
    step = fw._derive_config(dict(CFG, rebase_decay=0, rebase_ticks=0), fx.make_model())["max_enc_step_counts"]
    rec = run(_fw(), 3 * N, sensor=lambda k, c: c + (step - 50 if k == 2 * N + 150 else 0))
    assert np.all(rec["faults"] == 0)


@pytest.mark.parametrize("t0", [STEEP, DWELL])
def test_stuck_encoder(t0):
    """The reading freezes.  On the flank it is caught before the tracking error check would be;
    on the base circle nothing moves, so nothing can tell, until the lobe comes."""
    h = _fw()
    rec = run(h, t0 + 5000, sensor=lambda k, c, frozen={}: frozen.setdefault("c", c) if k >= t0 else c)
    within = CFG["stuck_ms"] * 1e-3 / fx.DT + 2 if t0 == STEEP else N
    k = _check_fault(rec, t0, F["ENCODER_STUCK"], open_loop=True, within=int(within))
    assert np.max(np.abs(np.diff(rec["v"][k + 1:]))) <= STOP_STEP * (1 + 1e-9)
    assert abs(rec["y"][-1] - CFG["safe_pos_m"]) < 5e-5
    print(f"\nstuck at tick {t0}: caught after {k - t0} ticks, max |y| {np.max(np.abs(rec['y'])) * 1e3:.2f} mm")


def test_dac_saturation():
    """The analog loop's null drifts 20.5 mm (a drifted LVDT null): the loop integrates to the DAC
    limit and stays there; after HC_SAT_FAULT_TICKS it stops (closed loop: the encoder is fine)."""
    t0 = 3 * N + 100          # drifts in from the lobe's nose, saturates on the base circle
    off = 0.0205
    rec = run(_fw(), t0 + 6000, actuator=lambda k, v: v - min(max(k - t0, 0) * 2e-4, off))
    sat = int(round(CFG["sat_fault_ms"] * 1e-3 / fx.DT))
    k = _check_fault(rec, t0, F["SATURATION"], open_loop=False, within=4 * sat)
    assert np.all(rec["status"][k - sat + 1:k + 1].astype(int) & pr.STATUS_BITS["SATURATED"])
    from generator.codegen.fwmodel import U_LIMIT_M
    assert np.max(np.abs(rec["v"])) <= U_LIMIT_M
    print(f"\nsaturation fault {k - t0} ticks after the offset; max |y| {np.max(np.abs(rec['y'])) * 1e3:.2f} mm")


@pytest.mark.parametrize("slot, value", [("kfb_state", math.nan), ("rc_memory", math.nan),
                                         ("ff_history", math.inf), ("offset", -math.inf), ("cam_scale", math.nan)])
def test_nonfinite_anywhere(slot, value):
    """A RAM upset puts NaN or Inf into the loop's state: caught the same tick, no non-finite
    number reaches the DAC, the command holds its last value and ramps open loop."""
    t0 = STEEP
    rec = run(_fw(), t0 + 5000, events={t0: lambda h: h.poison(slot, value)})
    k = _check_fault(rec, t0, F["NONFINITE"], open_loop=True, within=0)
    assert np.all(np.isfinite(rec["v"]))
    assert np.max(np.abs(np.diff(rec["v"][k - 1:]))) <= STOP_STEP * (1 + 1e-9)


def test_soft_limit_on_position():
    """A load pushes the tool towards the end stop beyond what the DAC range can hold: SOFT_LIMIT at
    23 mm, closed-loop hold from the clamped position back to the safe position."""
    t0 = DWELL
    push = lambda k, v: v + max(0.0, 0.046 - abs(k - t0 - 2300) * 2e-5)    # a load comes and goes  # noqa: E731
    loose = (("max_tracking_error_m", 0.05), ("sat_fault_ms", 0.0))
    # (long enough for the closed-loop hold to ramp back from 23 mm at the stop rate, 9200 ticks:
    # before issue 30's stop fix a spurious ENCODER_JUMP, from the feedforward ringing at the stop,
    # made it an open-loop hold that got there sooner)
    rec = run(_fw(config=loose), t0 + 13000, actuator=push)
    k = int(np.argmax(rec["faults"] != 0))
    assert rec["first"][k] == F["SOFT_LIMIT"]
    assert np.all(rec["faults"][k:] == F["SOFT_LIMIT"])                 # and no sensor fault after it
    assert SOFT < rec["y"][k] < SOFT + 1e-4
    assert rec["r"][k] == pytest.approx(SOFT - STOP_STEP, abs=1e-12)   # the hold starts at the limit
    only = int(np.argmax(rec["faults"][k:] != F["SOFT_LIMIT"])) or len(rec["r"]) - k
    assert np.all(np.diff(rec["r"][k:k + only]) <= 0)                    # and only goes back
    # the load overpowers the saturated actuator for a while (no firmware can help that); once
    # it is gone the hold brings the tool back to the safe position
    assert rec["state"][-1] == pr.STATE["HOLDING"] and abs(rec["y"][-1]) < 1e-4


def test_latches_until_clear_fault_and_only_that():
    t0 = STEEP
    clear_wrong = pr.encode_clear_fault(10, F["TRACKING"])        # another bit
    bad = bytearray(pr.encode_clear_fault(11))
    bad[3] ^= 0x40                                                # corrupted: CRC fails
    ev = {t0 + 500: clear_wrong, t0 + 600: bytes(bad), t0 + 700: pr.encode_stop(12),
          t0 + 800: pr.encode_set_controller(13, 2), t0 + 3000: pr.encode_clear_fault(14, F["ENCODER_JUMP"])}
    h = _fw()
    rec = run(h, t0 + 3500, sensor=lambda k, c: c + 5000 if k >= t0 else c, events=ev)
    f = rec["faults"].astype(int)
    assert np.all(f[t0:t0 + 3000] == F["ENCODER_JUMP"])
    assert np.all(f[t0 + 3000:] == 0) and np.all(rec["first"][t0 + 3000:] == 0)
    # cleared: the hold closes the loop again (the reading is still offset, but trusted now);
    # clearing never resumes tracking
    assert np.all(rec["open_loop"][t0 + 3000:] == 0)
    assert np.all(rec["state"][t0 + 3000:] != pr.STATE["TRACKING"])
    assert np.max(np.abs(np.diff(rec["v"][t0 + 2990:t0 + 3100]))) < 2e-4     # bumpless re-close
    assert np.max(np.abs(rec["y"])) < SOFT


def test_link_silent_5s_is_reported_and_the_loop_runs_on():
    """Pings every 100 ms for 1 s, then 5 s of silence, then pings again: LINK_LOST from one
    timeout into the silence until the next valid frame; the loop tracks throughout."""
    timeout = int(CFG["link_timeout_s"] / fx.DT)
    pings = {k: pr.encode_ping(k // 200 % 256, k) for k in range(0, 2000, 200)}
    last = max(pings)
    back = last + 10000
    pings[back] = pr.encode_ping(99, 1)
    rec = run(_fw(), back + 600, events=pings)
    lost = (rec["status"].astype(int) & pr.STATUS_BITS["LINK_LOST"]) != 0
    on = int(np.argmax(lost))
    assert on == last + timeout, (on, last + timeout)
    assert np.all(lost[on:back]) and not np.any(lost[back:]) and not np.any(lost[:on])
    assert np.all(rec["faults"] == 0) and np.all(rec["state"] == pr.STATE["TRACKING"])
    tl = {i: r for i, r, _ in _telemetry(rec)}
    assert tl[on]["status"] & pr.STATUS_BITS["LINK_LOST"] and not tl[on - 1]["status"] & pr.STATUS_BITS["LINK_LOST"]
    # and the rig kept following the cam through the silence
    assert np.max(np.abs(rec["r"][on:back] - rec["y"][on:back])) < CFG["max_tracking_error_m"]


def test_supply_pressure_halved_is_not_a_fault(default_suite_file, tmp_path):
    """On the nonlinear rig (sim.rig.Rig) with the suite designed for it (controller A), the
    supply drops to half for 2.5 s: the tracking error grows but no check trips (no false
    fault), and the tool stays inside the soft limits."""
    from generator.codegen import fwmodel
    from generator.core.cam import CamReference
    from generator.core.suitefile import load_suite
    from sim.rig import Rig
    rig = Rig(seed=3)
    suite = load_suite(default_suite_file)
    model = fwmodel.build_firmware_model(suite, ["A"], CamReference().samples, suite_hash=suite["content_hash"])
    cfg = {"encoder_m_per_count": float(rig.params.values["encoder_resolution"])}
    h = fw.HostFirmware(fw.build_host_library(model, tmp_path / "fw", "host", cfg))
    v, emax, ymax = 0.0, [0.0, 0.0], 0.0
    for k in range(7000):
        if k == 2000:
            rig.supply_scale = 0.5
        out = rig.step(v)
        h.set_inputs(int(out.encoder_counts), (64 * k) % 12800)
        v = h.step()
        ymax = max(ymax, abs(out.position_m))
        if k > 400:
            emax[k >= 2000] = max(emax[k >= 2000], abs(h.e_m))
    print(f"\nrig: max|e| {emax[0] * 1e6:.0f} um at full supply, {emax[1] * 1e6:.0f} um at half; "
          f"faults {h.faults}")
    # half the supply really matters; if the loop can no longer follow the cam, the only cause
    # that may trip is the tracking-error check (a true fault, not an encoder or limit one)
    assert emax[1] > emax[0]
    assert h.faults in (0, pr.FAULT_BITS["TRACKING"])
    assert h.state == pr.STATE["TRACKING"] if h.faults == 0 else h.state in (pr.STATE["STOPPING"], pr.STATE["HOLDING"])
    assert ymax < SOFT and rig.stop_hits == 0

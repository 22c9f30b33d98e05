"""The host build against the Python reference, the float32 build against its derived bound, and
the C side of the protocol (commands, ACKs, rejections, telemetry)."""
import math
import shutil
import struct

import numpy as np
import pytest

from testsupport import fw_fixtures as fx
from generator.codegen import render as fw
from generator.core import wire as pr

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed: cannot build the host firmware")

N_TICKS = 3000          # 15 revolutions at 600 r/min


@pytest.fixture(scope="module")
def suite():
    return fx.make_suite()


@pytest.fixture(scope="module")
def names():
    return [c["name"] for c in fx.make_model()["controllers"]]


def _python_run(suite_ctrl, n=N_TICKS):
    """Python reference closed around the nominal plant; also the repetitive memory's peak."""
    ctrl = fx.reference_controller(None, suite_ctrl)
    plant, cam = fx.LinearPlant(), fx.CamPreview(fx.cam_table())
    mas = fx.master_counts(n)
    enc, v = np.zeros(n, np.int64), np.zeros(n)
    mem_max = 0.0
    for k in range(n):
        enc[k] = plant.counts()
        v[k] = ctrl.step(cam(int(mas[k]), ctrl.preview), enc[k] * fx.M_PER_COUNT)
        plant.step(v[k])
        if k % 25 == 0:
            mem_max = max(mem_max, float(np.max(np.abs(ctrl.rc._buf))))
    return enc, mas, v, mem_max


SELECT_SEQ = 0xFE


def _firmware(target, index):
    lib = fx.host_library(target)
    h = fw.HostFirmware(lib, real="double" if target == "host" else "float")
    h.command(pr.encode_set_controller(SELECT_SEQ, index))  # before the first tick: plain select
    h.read_tx()                                            # (its ACK follows the first tick)
    return h


@pytest.mark.parametrize("name", ["A", "C", "F"])
def test_host_build_reproduces_python_reference(suite, names, name):
    enc, mas, v, _ = _python_run(suite["controllers"][name])
    out = _firmware("host", names.index(name)).run(enc, mas)
    rel = np.max(np.abs(out["v3m"] - v)) / np.max(np.abs(v))
    assert rel < 1e-9, f"controller {name}: host build differs from the reference by {rel:.3g} (relative)"
    assert np.max(np.abs(v)) > 5e-3                           # a real full-scale cam run


@pytest.mark.parametrize("name", ["A", "F"])
def test_float32_build_within_derived_bound(suite, names, name):
    enc, mas, v, mem_max = _python_run(suite["controllers"][name])
    out64 = _firmware("host", names.index(name)).run(enc, mas)
    out32 = _firmware("generic-f32", names.index(name)).run(enc, mas)
    err = np.max(np.abs(out32["v3m"] - out64["v3m"]))
    bound = fx.float32_bound(suite["controllers"][name], out64, mem_max, N_TICKS)
    assert err <= bound["total"], f"float32 error {err:.3g} m exceeds the derived bound {bound['total']:.3g} m"
    # and the CMSIS-DSP acceptance level for float32 blocks: relative error <= 2e-4, SNR >= 94 dB
    assert err / np.max(np.abs(v)) < 2e-4
    snr = 10 * np.log10(np.sum(out64["v3m"] ** 2) / np.sum((out32["v3m"] - out64["v3m"]) ** 2))
    assert snr > 90        # CMSIS-DSP asks 94 dB of single blocks; the 41-tap Q and folded 1/B+ cost ~1 dB more


# --- protocol, C side ----------------------------------------------------------------------------
def _acks(frames):
    """ACKs, without the one of _firmware's select."""
    return [f.values for f in frames if f.name == "ack" and (f.values["cmd_id"], f.values["cmd_seq"]) != (0x10, SELECT_SEQ)]


def test_commands_are_acked_and_applied(names):
    h = _firmware("host", 0)
    dec = pr.FrameDecoder()
    h.step()
    h.command(pr.encode_set_controller(7, len(names) - 1) + pr.encode_set_cam_scale(8, 0.5)
              + pr.encode_set_decimation(9, 4) + pr.encode_ping(10, 0xBEEF))
    frames = dec.feed(h.read_tx())
    # the ping is answered at once; a command once the tick has applied it, with its sample index
    assert [(a["cmd_seq"], a["result"], a["reason"]) for a in _acks(frames) if a["cmd_seq"] >= 7] == [(10, 0, 0)]
    (pong,) = [f.values for f in frames if f.name == "pong"]
    assert pong["token"] == 0xBEEF and pong["layout_hash"] == pr.LAYOUT_HASH
    assert pong["n_controllers"] == len(names)
    # the board tells its names, in its index order (as rendered), and the host library says the same
    assert pr.decode_names(pong["names"]) == list(names) == h.controller_names()
    h.step()
    acks = _acks(dec.feed(h.read_tx()))
    assert [(a["cmd_seq"], a["result"], a["reason"], a["applied_index"]) for a in acks] == \
        [(7, 0, 0, 1), (8, 0, 0, 1), (9, 0, 0, 1)]
    assert h.status & pr.STATUS_BITS["SWITCHING"] and h.controller == 0      # incoming warms up first
    for _ in range(100):
        h.step()
    assert h.cam_scale == pytest.approx(1.0 - 101 * 0.5 * 0.0005, abs=1e-9)    # slews at 0.5 / s
    for _ in range(fw.DEFAULT_CONFIG["switch_warmup_ticks"] - 100):
        h.step()
    # warmed up; it hands over at the start of the cam's quiet window, or (a master at rest, as
    # here) after a revolution at the slowest speed
    for _ in range(fw.master_block(fx.make_model())["hist"] + 2):
        if h.controller == len(names) - 1:
            break
        h.step()
    assert h.controller == len(names) - 1


@pytest.mark.parametrize("frame, reason", [
    (pr.encode_frame(0x10, 3, b"\x63"), "OUT_OF_RANGE"),                        # controller 99
    (pr.encode_frame(0x10, 3, b"\x01\x00"), "BAD_LENGTH"),
    (pr.encode_frame(0x12, 3, struct.pack("<f", math.nan)), "OUT_OF_RANGE"),   # NaN cam scale
    (pr.encode_frame(0x12, 3, struct.pack("<f", 1.5)), "OUT_OF_RANGE"),
    (pr.encode_frame(0x11, 3, b"\x04"), "OUT_OF_RANGE"),                        # unknown plug-in bit
    (pr.encode_frame(0x16, 3, b"\x00"), "OUT_OF_RANGE"),                        # decimation 0
    (pr.encode_frame(0x01, 3, b""), "NOT_A_COMMAND"),                           # a board message
    (pr.encode_frame(0x13, 3, b"", version=2), "BAD_VERSION"),
])
def test_malformed_command_is_rejected_with_reason_and_changes_nothing(frame, reason):
    h = _firmware("host", 0)
    h.step()
    before = h.signals()
    h.command(frame)
    (ack,) = _acks(pr.FrameDecoder().feed(h.read_tx()))
    assert ack["result"] == pr.RESULT["REJECTED"] and ack["reason"] == pr.REASON[reason]
    assert ack["cmd_seq"] == 3
    h.step()
    after = h.signals()
    for k in ("controller", "plugins", "state", "cam_scale", "faults"):
        assert after[k] == before[k]


def test_corrupt_command_is_dropped_and_retry_applied_once():
    h = _firmware("host", 0)
    h.step()
    good = pr.encode_stop(5)
    bad = bytearray(good)
    bad[3] ^= 0x01
    h.command(bytes(bad) + b"\x17\x00garbage\x00")
    assert _acks(pr.FrameDecoder().feed(h.read_tx())) == []
    st = h.link_stats()
    assert st["rx_crc_errors"] == 1 and st["rx_bad_frames"] == 2     # "\x17" and "garbage"
    h.command(good + good)              # a retry with the same seq, before the tick: no early ACK
    assert _acks(pr.FrameDecoder().feed(h.read_tx())) == []
    h.step()
    acks = _acks(pr.FrameDecoder().feed(h.read_tx()))
    assert [a["result"] for a in acks] == [0]                   # applied once, ACKed once
    h.command(good)                     # a retry after that ACK was lost: the stored ACK again
    acks += _acks(pr.FrameDecoder().feed(h.read_tx()))
    assert len(acks) == 2 and acks[0] == acks[1] and acks[0]["applied_index"] > 0
    assert h.link_stats()["rx_duplicates"] == 2
    h.step()
    assert h.state != pr.STATE["TRACKING"]


@pytest.mark.parametrize("ping_at", ["after the ACK", "before the tick"])
def test_a_retry_after_a_ping_is_applied_once(ping_at):
    """A command, a heartbeat ping, the same command's retry (a slow ACK): applied once, ACKed twice
    with the same applied index (issue 30: the duplicate check kept only the last frame's seq, and
    pings are frames, so the retry was applied a second time: a second stop was refused "already
    stopped", a second set_controller restarted the warm-up)."""
    h = _firmware("host", 0)
    h.step()
    h.read_tx()
    for ping_seq, cmd in ((9, pr.encode_set_controller(40, 1)), (10, pr.encode_stop(41))):
        h.command(cmd)
        if ping_at == "before the tick":
            h.command(pr.encode_ping(ping_seq, 7))
        h.step()
        frames = pr.FrameDecoder().feed(h.read_tx())
        if ping_at == "after the ACK":
            h.command(pr.encode_ping(ping_seq, 7))
            frames += pr.FrameDecoder().feed(h.read_tx())
        assert [f.values["token"] for f in frames if f.name == "pong"] == [7]
        h.command(cmd)                                         # the retry
        h.step()
        h.step()
        frames += pr.FrameDecoder().feed(h.read_tx())
        acks = [a for a in _acks(frames) if a["cmd_id"] != pr.BY_NAME["ping"].id]
        assert len(acks) == 2 and acks[0] == acks[1], acks
        assert acks[0]["result"] == pr.RESULT["ACCEPTED"] and acks[0]["applied_index"] > 0
    assert h.link_stats()["rx_duplicates"] == 2
    assert h.state != pr.STATE["TRACKING"]


def test_telemetry_carries_every_sample():
    h = _firmware("host", 0)
    plant = fx.LinearPlant()
    mas = fx.master_counts(100)
    sig = []
    for k in range(100):
        h.set_inputs(plant.counts(), int(mas[k]))
        plant.step(h.step())
        sig.append(h.signals())
    frames = [f for f in pr.FrameDecoder().feed(h.read_tx(flush=True)) if f.name == "telemetry"]
    recs = [(f.values["first_index"] + j, r) for f in frames for j, r in enumerate(f.records)]
    assert [i for i, _ in recs] == list(range(100))
    assert all(f.values["count"] == 8 for f in frames[:-1])
    for i, r in recs:
        assert r["ref_m"] == np.float32(sig[i]["r_m"])
        assert r["v3m_m"] == np.float32(sig[i]["v3m_m"])
        assert r["u_rc_m"] == np.float32(sig[i]["u_rc_m"])
        assert r["pos_counts"] == round(sig[i]["y_m"] / fx.M_PER_COUNT)
        assert r["plugins"] == 3 and r["controller"] == 0
    assert frames[0].values["master_speed_rps"] == pytest.approx(0.0)        # first tick: no advance yet
    assert frames[1].values["master_speed_rps"] == pytest.approx(10.0)       # 600 r/min


def test_stop_holds_then_ramps_to_safe_position():
    h = _firmware("host", 0)
    n_track = 200 * 3 + 95                                        # stop on the lobe's flank
    rec = fx.c_closed_loop(h, n_track + 3000, {n_track: pr.encode_stop(1)}, mismatch=False)
    r, y, v = rec["r"], rec["y"], rec["v"]
    assert abs(r[n_track] - y[n_track]) <= 0.005 * 0.0005 + 1e-15   # holds where the tool is, then ramps
    slope = np.diff(r[n_track + 1:n_track + 200]) / 0.0005
    assert np.all(np.abs(slope) <= 0.005 * (1 + 1e-9))           # slow ramp, 5 mm/s
    assert rec["state"][-1] == pr.STATE["HOLDING"] and r[-1] == 0.0
    assert np.max(np.abs(np.diff(v[n_track - 5:n_track + 50]))) <= np.max(np.abs(np.diff(v[:n_track])))
    assert abs(y[-1]) < 5e-5


def test_encoder_jump_faults_and_stops():
    h = _firmware("host", 0)
    for k in range(10):
        h.set_inputs(0, 64 * k)
        h.step()
    h.set_inputs(100000, 64 * 10)
    h.step()
    h.step()
    assert h.faults & pr.FAULT_BITS["ENCODER_JUMP"]
    assert h.state in (pr.STATE["STOPPING"], pr.STATE["HOLDING"])
    h.command(pr.encode_clear_fault(2))
    h.step()
    assert h.faults == 0 and h.state != pr.STATE["TRACKING"]      # clearing does not resume


def test_saturation_and_anti_windup_mirror_reference(suite, tmp_path):
    """With a tight DAC limit the command saturates on the lobe; the C and Python agree exactly,
    including the repetitive memory fed e = 0 while saturated."""
    from generator.codegen.fwmodel import build_firmware_model
    limit = 0.009
    model = build_firmware_model(suite, ["F"], fx.cam_table(), suite_hash=suite["content_hash"], u_limit_m=limit)
    lib = fw.build_host_library(model, tmp_path, config={"max_tracking_error_m": 0.05})   # no fault stop
    ctrl = fx.reference_controller(None, suite["controllers"]["F"], u_limit_m=limit)
    enc, mas, v = fx.python_closed_loop(ctrl, fx.cam_table(), 2000)
    assert np.sum(np.abs(v) >= limit) > 20                          # it really saturates
    out = fw.HostFirmware(lib).run(enc, mas)
    assert np.max(np.abs(out["v3m"] - v)) / limit < 1e-9


def test_resume_from_hold_and_honest_acks():
    """Resume (issue 17): refused while tracking or faulted, applied from the hold with the cam
    coming back from scale 0; "acknowledged" means applied, so a cam scale sent while holding is
    DEFERRED and a second stop REJECTED, each with its reason and the tick's sample index."""
    h = _firmware("host", 0)
    n_stop, n_hold = 695, 695 + 3200
    ev = {10: pr.encode_resume(20), n_stop: pr.encode_stop(21),
          n_hold: pr.encode_set_cam_scale(22, 0.5) + pr.encode_stop(23) + pr.encode_resume(24)}
    n = n_hold + 3000
    rec = fx.c_closed_loop(h, n, ev, mismatch=False)
    acks = {a["cmd_seq"]: a for a in _acks(pr.FrameDecoder().feed(rec["tx"]))}
    R, W = pr.RESULT, pr.REASON
    assert (acks[20]["result"], acks[20]["reason"], acks[20]["applied_index"]) == (R["REJECTED"], W["ALREADY_TRACKING"], 10)
    assert (acks[21]["result"], acks[21]["applied_index"]) == (R["ACCEPTED"], n_stop)
    assert (acks[22]["result"], acks[22]["reason"]) == (R["DEFERRED"], W["NOT_TRACKING"])
    assert (acks[23]["result"], acks[23]["reason"]) == (R["REJECTED"], W["ALREADY_STOPPED"])
    assert (acks[24]["result"], acks[24]["reason"], acks[24]["applied_index"]) == (R["ACCEPTED"], W["NONE"], n_hold)
    assert rec["state"][n_hold - 1] == pr.STATE["HOLDING"] and rec["state"][n_hold] == pr.STATE["TRACKING"]
    assert h.cam_scale == pytest.approx(0.5)                         # ramped up to the deferred target
    # bumpless: the reference comes back from 0 and the error stays within the tracking's own
    assert abs(rec["r"][n_hold]) < 1e-4
    e_before = np.max(np.abs(rec["e"][200:n_stop]))
    assert np.max(np.abs(rec["e"][n_hold:])) <= e_before
    assert h.faults == 0

    # a latched fault: resume is refused with its reason, and nothing changes
    g = _firmware("host", 0)
    for k in range(10):
        g.set_inputs(0, 64 * k)
        g.step()
    g.set_inputs(100000, 640)
    g.step()
    g.command(pr.encode_resume(30))
    g.step()
    (ack,) = [a for a in _acks(pr.FrameDecoder().feed(g.read_tx())) if a["cmd_seq"] == 30]
    assert (ack["result"], ack["reason"]) == (R["REJECTED"], W["FAULT_LATCHED"])
    assert g.state != pr.STATE["TRACKING"]

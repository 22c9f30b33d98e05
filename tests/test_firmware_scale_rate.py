"""set_scale_rate: the board ramps the cam scale at a commanded rate (issue 17's scale ramp).

The cam scale slews towards its set_cam_scale target at the build's maximum rate
(`scale_rate_per_s`) unless set_scale_rate asked for a slower one.  A ramp made by the board
is known to its feedforward's preview (hc_scale_after), a staircase of host commands is not
(tests/test_firmware_auto_ramp.py says what that costs).  Checked here on the host build:
the slew moves exactly rate x dt a tick and stops at the target, the rate stays in force for
later slews and survives a stop / resume, a rate above the build's maximum is rejected with
nothing changed, one outside the protocol's range is rejected by the parser, and a rate sent
while holding is deferred (stored, used by the resume ramp).
"""
import shutil

import numpy as np
import pytest

import fw_fixtures as fx
from generator.core import wire as pr
from generator.codegen import render as fw

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

MAX_RATE = 0.5              # the build's scale_rate_per_s (render.DEFAULT_CONFIG)


def _board():
    lib = fx.host_library("host", (("scale_rate_per_s", MAX_RATE),))
    return fw.HostFirmware(lib, real="double")


def _f32(x: float) -> float:
    """The rate as the board receives it (an f32 on the wire)."""
    return float(np.float32(x))


def _acks(tx: bytes) -> list[dict]:
    return [f.values for f in pr.FrameDecoder().feed(tx) if f.name == "ack"]


def test_the_scale_ramps_at_the_commanded_rate_and_stops_at_the_target():
    assert fw.DEFAULT_CONFIG["scale_rate_per_s"] == MAX_RATE
    h = _board()
    dt = fx.make_model()["dt"]
    rate = 0.03
    rec = fx.c_closed_loop(h, 9000, events={100: pr.encode_set_scale_rate(1, rate) + pr.encode_set_cam_scale(2, 0.85)})
    s = rec["scale"]
    acks = _acks(rec["tx"])
    assert [(a["cmd_seq"], a["result"]) for a in acks] == [(1, pr.RESULT["ACCEPTED"]), (2, pr.RESULT["ACCEPTED"])]
    assert s[99] == pytest.approx(1.0)                  # the fixture board starts at full scale
    steps = np.diff(s[100:])
    moving = steps != 0
    # 0.15 at 0.03 /s: 5 s = 10,000 ticks would be needed; 8,900 ticks run, every one moving by rate x dt
    assert moving.all()
    np.testing.assert_allclose(steps, -_f32(rate) * dt, rtol=1e-9)
    assert h._sig.scale_rate == _f32(rate)
    # a faster rate takes over the slew in progress; the target is then reached and held exactly
    rec2 = fx.c_closed_loop(h, 3000, events={0: pr.encode_set_scale_rate(3, 0.3)})
    s2 = rec2["scale"]
    np.testing.assert_allclose(np.diff(s2[:20]), -_f32(0.3) * dt, rtol=1e-9)
    assert s2[-1] == _f32(0.85) and np.all(np.diff(s2[-1000:]) == 0)


def test_a_rate_above_the_build_maximum_is_rejected_and_changes_nothing():
    h = _board()
    rec = fx.c_closed_loop(h, 400, events={10: pr.encode_set_scale_rate(1, 0.05),
                                           20: pr.encode_set_scale_rate(2, MAX_RATE * 1.5),
                                           30: pr.encode_set_cam_scale(3, 0.9)})
    acks = {a["cmd_seq"]: a for a in _acks(rec["tx"])}
    assert acks[1]["result"] == pr.RESULT["ACCEPTED"]
    assert (acks[2]["result"], acks[2]["reason"]) == (pr.RESULT["REJECTED"], pr.REASON["OUT_OF_RANGE"])
    assert h._sig.scale_rate == _f32(0.05)
    dt = fx.make_model()["dt"]
    np.testing.assert_allclose(np.diff(rec["scale"][31:400]), -_f32(0.05) * dt, rtol=1e-9)


def test_a_rate_outside_the_protocol_range_is_refused_by_the_parser():
    h = _board()
    lo = pr.BY_NAME["set_scale_rate"].fields[0].lo
    bad = pr.encode_frame(pr.BY_NAME["set_scale_rate"].id, 1, np.float32(lo / 10).tobytes())
    rec = fx.c_closed_loop(h, 50, events={5: bad})
    (a,) = _acks(rec["tx"])
    assert (a["result"], a["reason"]) == (pr.RESULT["REJECTED"], pr.REASON["OUT_OF_RANGE"])
    assert h._sig.scale_rate == pytest.approx(MAX_RATE)


def test_a_rate_sent_while_holding_is_deferred_and_used_by_the_resume_ramp():
    h = _board()
    dt = fx.make_model()["dt"]
    rec = fx.c_closed_loop(h, 12000, events={10: pr.encode_stop(1)})
    assert rec["state"][-1] == pr.STATE["HOLDING"]
    rec = fx.c_closed_loop(h, 2000, events={0: pr.encode_set_scale_rate(2, 0.2), 10: pr.encode_resume(3)})
    acks = {a["cmd_seq"]: a for a in _acks(rec["tx"])}
    assert (acks[2]["result"], acks[2]["reason"]) == (pr.RESULT["DEFERRED"], pr.REASON["NOT_TRACKING"])
    assert acks[3]["result"] == pr.RESULT["ACCEPTED"]
    s = rec["scale"]
    up = np.diff(s[11:])
    up = up[up != 0]
    assert up.size > 100
    np.testing.assert_allclose(up[:-1], _f32(0.2) * dt, rtol=1e-9)

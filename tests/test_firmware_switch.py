"""Bumpless transfer, measured on the C host build closed around a mismatched linear plant.

Scheme (hc_ctrl.c): at the switch tick the firmware also computes what the outgoing controller
would have sent and sets an output offset = outgoing - incoming, so v_3m is exactly continuous;
the offset decays with tau = 20 ms while the incoming K_fb (warmed up in shadow) takes over, and
the command recorded over the last warm-up revolution is replayed as a periodic offset.  The
repetitive memory is shared, kept or reset on a switch.
"""
import shutil

import numpy as np
import pytest

from testsupport import fw_fixtures as fx
from generator.codegen import render as fw
from generator.core import wire as pr

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed: cannot build the host firmware")

N = 200
PH = 95                     # steepest point of the lobe: the worst place to switch
T0 = 30 * N + PH            # F -> A
T1 = T0 + 15 * N            # A -> F (after the first transfer has faded)
T_END = T1 + 3 * N
W = fw.DEFAULT_CONFIG["switch_warmup_ticks"]     # the switch completes W ticks after the command
# the transfer itself, handed over where the warm-up ends (the worst place: PH); the firmware's
# default hands over only at the start of the cam's quiet window (test_switch_waits_for_the_window)
AT_ONCE = (("switch_window", 0),)


def _names():
    return [c["name"] for c in fx.make_model()["controllers"]]


def _run(events, keep=True, n=T_END, warmup=W, config=AT_ONCE):
    h = fw.HostFirmware(fx.host_library(config=config))
    h.set_rc_transfer(keep)
    h.set_switch_warmup(warmup)
    h.command(pr.encode_set_controller(1, _names().index("F")))
    return fx.c_closed_loop(h, n, events)


@pytest.fixture(scope="module")
def runs():
    iA, iF = _names().index("A"), _names().index("F")
    ev = {T0 - W: pr.encode_set_controller(2, iA), T1 - W: pr.encode_set_controller(3, iF)}
    cold = {T0: pr.encode_set_controller(2, iA), T1: pr.encode_set_controller(3, iF)}
    return {"keep": _run(ev, True), "reset": _run(ev, False), "stay": _run({}, True),
            "cold": _run(cold, True, warmup=0)}


def test_switch_command_is_continuous(runs):
    r, stay = runs["keep"], runs["stay"]
    sw0 = int(np.flatnonzero(np.diff(r["controller"]))[0]) + 1
    assert sw0 == T0
    # at the switch tick the command is exactly what the outgoing controller would have sent
    assert abs(r["v"][T0] - stay["v"][T0]) < 1e-12
    # a cold switch (incoming K_fb from zero state, no warm-up) installs as offset the jump a
    # switch without any transfer would make: the test switches something real
    naive = abs(runs["cold"]["offset"][T0]) / np.exp(-0.0005 / 0.02)
    steady_dv = np.max(np.abs(np.diff(stay["v"][T0 - 2 * N:T0])))
    assert naive > 0.2 * steady_dv
    for t in (T0, T1):
        own = r["v"][t - 2 * N:t]                                  # the outgoing controller's tracking
        win = r["v"][t - 3:t + 10]
        print(f"\nswitch at {t}: max|dv| {np.max(np.abs(np.diff(win))) * 1e3:.3f} mm/tick "
              f"(tracking {np.max(np.abs(np.diff(own))) * 1e3:.3f}), max|d2v| {np.max(np.abs(np.diff(win, 2))) * 1e3:.3f} "
              f"(tracking {np.max(np.abs(np.diff(own, 2))) * 1e3:.3f}), "
              f"jump without transfer {abs(runs['cold']['offset'][t]) * 1e3 / np.exp(-0.025):.3f} mm")
        assert np.max(np.abs(np.diff(win))) <= 1.05 * np.max(np.abs(np.diff(own)))
        # second difference: the incoming dynamics bend the command, but no more than tracking does
        assert np.max(np.abs(np.diff(win, 2))) <= 1.5 * np.max(np.abs(np.diff(own, 2)))


def test_switch_waits_for_the_window():
    """Default build: the request of the runs above (warm-up ending at the lobe's steepest point)
    hands over at the first index of the cam's window (render.handover_window), the command there
    exactly what the outgoing controller would have sent."""
    iA = _names().index("A")
    ev = {T0 - W: pr.encode_set_controller(2, iA)}
    n = T0 + 2 * N
    r, stay = _run(ev, n=n, config=()), _run({}, n=n, config=())
    ok = fw.handover_flags(fx.make_model())
    first = next(i for i in range(PH, PH + N) if ok[i % N])
    sw0 = int(np.flatnonzero(np.diff(r["controller"]))[0]) + 1
    assert sw0 == T0 - PH + first
    assert np.all(r["controller"][T0:sw0] == r["controller"][T0 - 1])       # still the outgoing, warmed up
    assert abs(r["v"][sw0] - stay["v"][sw0]) < 1e-12


def test_replayed_command_carries_the_learned_correction(runs):
    """Measured: max |e| over the two revolutions after each switch.  The periodic offset replays
    the command taken over, so kept or reset, the repetitive memory loses nothing of what the
    loop had learned; a switch without warm-up or offset starts from scratch."""
    def after(rec, t):
        return float(np.max(np.abs(rec["e"][t:t + 2 * N])))
    keep = [after(runs["keep"], t) for t in (T0, T1)]
    reset = [after(runs["reset"], t) for t in (T0, T1)]
    cold = [after(runs["cold"], t) for t in (T0, T1)]
    before = float(np.max(np.abs(runs["keep"]["e"][T0 - N:T0])))
    print(f"\nmax|e| before {before * 1e6:.1f} um; after F->A, A->F: keep {[round(x * 1e6, 1) for x in keep]} um, "
          f"reset {[round(x * 1e6, 1) for x in reset]} um, cold (no warm-up, no periodic offset) "
          f"{[round(x * 1e6) for x in cold]} um")
    # the transient against the incoming controller's steady error is measured on the nonlinear
    # rig with the real suite in test_firmware_switch_rig.py (here the linear plant is learned to
    # ~1 um; two encoder counts is the resolution of the comparison)
    count = fw.DEFAULT_CONFIG["encoder_m_per_count"]
    assert max(keep) <= before + 2 * count and max(reset) <= before + 2 * count
    assert min(cold) > 100 * max(keep + reset)


def test_plugins_toggle_bumpless():
    t_off, t_on = 10 * N + PH, 14 * N + PH
    ev = {t_off: pr.encode_set_plugins(5, rc=True, ff=False), t_on: pr.encode_set_plugins(6, rc=True, ff=True)}
    loose = (("max_tracking_error_m", 0.02),)        # without ZPETC the error exceeds the 3 mm fault
    r, stay = _run(ev, n=t_on + 3 * N, config=loose), _run({}, n=t_on + 3 * N, config=loose)
    assert np.all(r["state"] == pr.STATE["TRACKING"])
    steady_dv = np.max(np.abs(np.diff(stay["v"][t_off - 2 * N:t_off])))
    fade = fw.DEFAULT_CONFIG["fade_ticks"]
    # scheme (hc_ctrl.c): a feedforward change while the repetitive plug-in runs first fades the
    # repetitive output out, then the feedforward, then restarts the memory and fades it back in
    assert r["u_ff"][t_off + 2 * fade + 2] == 0.0 and r["u_ff"][t_on + 2 * fade + 2] != 0.0
    assert r["u_rc"][t_off + fade + 1] == 0.0 and r["u_rc"][t_on - 1] != 0.0
    steady_d2v = np.max(np.abs(np.diff(stay["v"][t_off - 2 * N:t_off], 2)))
    for t in (t_off, t_on):                       # no step where the fades run
        win = r["v"][t - 3:t + 2 * fade + 10]
        assert np.max(np.abs(np.diff(win))) <= 1.5 * steady_dv
    win = r["v"][t_off - 3:t_off + 10]            # and no kink where the first fade starts
    assert np.max(np.abs(np.diff(win, 2))) <= 1.5 * steady_d2v
    # repetitive off: its gain ramps down over fade_ticks, no step in its contribution
    ev = {t_off: pr.encode_set_plugins(7, rc=False, ff=True)}
    r = _run(ev, n=t_off + 400)
    u_rc = r["u_rc"][t_off - 5:t_off + 300]
    assert np.all(r["u_rc"][t_off + fw.DEFAULT_CONFIG["fade_ticks"] + 1:] == 0.0)
    assert np.max(np.abs(np.diff(u_rc))) <= 1.5 * np.max(np.abs(np.diff(r["u_rc"][t_off - 2 * N:t_off]))) + 1e-9


def test_each_cam_table_has_its_own_handover_window(tmp_path):
    """select_cam's tables (issue 30): each has its own hc_handover_ok row, from its own cam; on
    table 1 (the cam rolled by 50 indices) a switch requested like the one above hands over at the
    first index of table 1's window, not of table 0's."""
    from generator.codegen.fwmodel import build_firmware_model
    from generator.codegen.toolchain import stored_host_library
    cam = fx.cam_table()
    suite = fx.make_suite()
    model = build_firmware_model(suite, _names(), cam, suite_hash=suite["content_hash"],
                                 cam_alt_m=[np.roll(cam, 50)])
    ok0, ok1 = fw.handover_flags(model), fw.handover_flags(model, None, 1)
    assert ok1 == [int(x) for x in np.roll(ok0, 50)] and ok1 != ok0
    h = fw.HostFirmware(stored_host_library(model, "host", {}))
    h.command(pr.encode_set_controller(1, _names().index("F")))
    iA = _names().index("A")
    ev = {10 * N: pr.encode_select_cam(4, 1, 0.0), T0 - W: pr.encode_set_controller(2, iA)}
    r = fx.c_closed_loop(h, T0 + 2 * N, ev)
    sw0 = int(np.flatnonzero(np.diff(r["controller"]))[0]) + 1
    first = next(i for i in range(PH, PH + N) if ok1[i % N])
    assert sw0 == T0 - PH + first and not ok0[sw0 % N]

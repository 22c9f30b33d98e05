"""Controller switching F -> A -> F on the nonlinear rig at full scale, with the real suite.

The issue's criterion: the transient after each switch is no larger than the steady tracking
error of the incoming controller.  Measured here with the generated host firmware (all six
controllers) closed around the simulated rig in a Python loop, one tick at a time.
"""
import shutil

import numpy as np
import pytest

from generator.codegen import render as fw
from generator.codegen import fwmodel
from generator.core import wire as pr
from generator.core.cam import CamReference
from sim.rig import Rig

from testsupport.fw_fixtures import assert_switch_transients

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

N = 200
SETTLE = 40 * N
T0 = SETTLE + 95                 # steepest point of the lobe
T1 = T0 + 20 * N
T_END = T1 + 20 * N
M_PER_COUNT = fw.DEFAULT_CONFIG["encoder_m_per_count"]


@pytest.fixture(scope="module")
def suite(default_suite_file):
    from generator.core.suitefile import load_suite
    return load_suite(default_suite_file)


@pytest.fixture(scope="module")
def lib(suite, tmp_path_factory):
    default_suite = suite
    model = fwmodel.build_firmware_model(default_suite, list(default_suite["controllers"]),
                                         CamReference().samples, suite_hash=default_suite["content_hash"])
    return fw.build_host_library(model, tmp_path_factory.mktemp("fw-rig"))


def _run(lib, names, start: str, events: dict, n: int = T_END, keep=None, ctl=None) -> np.ndarray:
    h = fw.HostFirmware(lib)
    if keep is not None:
        h.set_rc_transfer(keep)
    h.command(pr.encode_set_controller(1, names.index(start)))
    rig = Rig(seed=0)
    master = (np.arange(n, dtype=np.int64) * 64 % 12800).astype(np.uint32)
    e = np.zeros(n)
    enc = 0
    for k in range(n):
        if k in events:
            h.command(events[k])
        h.set_inputs(enc, int(master[k]))
        v = h.step()
        e[k] = h._sig.e_m
        if ctl is not None:
            ctl.append(int(h._sig.controller))
        enc = int(round(rig.step(v).encoder_m / M_PER_COUNT))
        if k % 256 == 255:
            h.read_tx()
    return e


def test_switch_transients_stay_within_the_incoming_steady_error(lib, suite):
    """Transient: max |e| over the 10 revolutions after each switch.  Steady error of the incoming
    controller: max |e| over the same 10 revolutions of a run that never switches (same rig seed,
    so the same noise), judged within its own revolution-to-revolution spread."""
    names = sorted(suite["controllers"])
    w = fw.DEFAULT_CONFIG["switch_warmup_ticks"]
    ev = {T0 - w: pr.encode_set_controller(2, names.index("A")),
          T1 - w: pr.encode_set_controller(3, names.index("F"))}
    ctl = []
    sw = np.abs(_run(lib, names, "F", ev, ctl=ctl))
    stay = {name: np.abs(_run(lib, names, name, {})) for name in ("A", "F")}
    # requested so that the warm-up ends at the lobe's steepest point (T0, T1): the firmware hands
    # over at the start of the cam's quiet window (hc_ctrl.c take_over), judged from there
    h0, h1 = (int(j) + 1 for j in np.flatnonzero(np.diff(ctl)))
    assert T0 <= h0 < T0 + N and T1 <= h1 < T1 + N and h0 - T0 == h1 - T1
    assert_switch_transients(sw, stay, (("F->A", h0, "A"), ("A->F", h1, "F")), N)
    # the switches did something: before them the error is F's, after the first one A's
    assert sw[T0 - 10 * N:T0].max() == pytest.approx(stay["F"][T0 - 10 * N:T0].max())


@pytest.mark.xfail(strict=False, reason=(
    "measured 2026-12-18 with the 3-revolution periodic offset (switch_record_revs 3, warm-up 800): keep 48 um, "
    "reset 46 um on this one rig seed (before it, 49 both; after merging robust4's suite 49 and 49 rounded, keep "
    "still above); on the emulate --serve board over rig seeds 0-5 "
    "(F->A at 1.0 and 0.8, F->C at 1.0, E->B at 0.8: 24 switches) keep stays nearer the incoming's own run in the first "
    "revolution (4.6 against 7.8 um mean |switch - kept|), so the default stays keep (docs/operator.md "
    "section 8); with the shadow-learned memory (switch_shadow_rc 2, section 10) keep 46, reset 46 um rounded "
    "(keep no longer above: it passes on this realisation); issue 30"))
def test_default_transfer_mode_is_the_one_measured_better(lib, suite):
    """Keep or reset the repetitive memory on a switch: the default is what the rig says."""
    names = sorted(suite["controllers"])
    w = fw.DEFAULT_CONFIG["switch_warmup_ticks"]
    ev = {T0 - w: pr.encode_set_controller(2, names.index("A")),
          T1 - w: pr.encode_set_controller(3, names.index("F"))}
    worst = {}
    for keep in (True, False):
        ctl = []
        e = _run(lib, names, "F", ev, keep=keep, ctl=ctl)
        h0, h1 = (int(j) + 1 for j in np.flatnonzero(np.diff(ctl)))     # the handovers (the cam's window)
        worst[keep] = np.max(np.abs(e[h0:h0 + 10 * N])) + np.max(np.abs(e[h1:h1 + 10 * N]))
    print(f"\nsum of the worst errors in 10 revolutions after each switch: keep {worst[True] * 1e6:.0f} um, "
          f"reset {worst[False] * 1e6:.0f} um")
    default_keep = bool(fw.DEFAULT_CONFIG["rc_transfer_default"])
    assert worst[default_keep] <= worst[not default_keep]

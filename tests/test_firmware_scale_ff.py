"""The feedforward while the cam scale changes (issue 17's scale ramp).

A set_cam_scale is slewed by the firmware over many ticks.  The ZPETC plug-in is a filter of the
reference: its window r[k+P], ..., r[k+1], r[k], r[k-1], ... must hold the reference the loop
really gets.  It once held the preview at this tick's scale next to the history at earlier ones,
and the ZPETC's large preview taps turned every scale step into a command error of the cam's
shape, independent of the scale (F with fb + ff on a 0.03/s ramp: 66 um RMS at scale 0.1 against
12.5 um at a steady 0.1).  Here the C feedforward's output is checked against the plug-in's design
applied to the reference the C itself recorded, during a slew.
"""
import shutil

import numpy as np
import pytest

import fw_fixtures as fx
from generator.core import wire as pr
from generator.codegen import render as fw

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

RATE_PER_S = 0.05          # the scale slews 1.0 -> 0.8 over 4 s: 8000 ticks, every one of them moving
N_TICKS = 12000
T_CMD = 1500


def _run(name: str):
    names = list(fx.make_model()["controllers"][i]["name"] for i in range(3))
    lib = fx.host_library("host", (("scale_rate_per_s", RATE_PER_S),))
    h = fw.HostFirmware(lib, real="double")
    h.command(pr.encode_set_controller(1, names.index(name)) + pr.encode_set_plugins(2, False, True))
    rec = fx.c_closed_loop(h, N_TICKS, events={T_CMD: pr.encode_set_cam_scale(3, 0.8)})
    return rec


@pytest.mark.parametrize("name", ["F"])     # (the fixture suite has one plant: one ZPETC)
def test_feedforward_filters_the_reference_the_loop_gets_while_the_scale_slews(name):
    rec = _run(name)
    r, u_ff = rec["r"], rec["u_ff"]
    # the plug-in's own design on the recorded reference, with the exact future as its preview
    ctrl = fx.reference_controller(None, fx.make_suite()["controllers"][name])
    ff = ctrl.ff
    p = ff.p
    ref = np.zeros(N_TICKS - p)
    for k in range(N_TICKS - p):
        ref[k] = ff.step(r[k + 1:k + 1 + p], r_now=float(r[k]))
    # compare once the fade-in and the filters' start are long over: before, during and after the
    # slew, except the few ticks around the command itself (the C's preview before it could not
    # know it; the recursion then forgets that within a few ticks)
    k = np.arange(N_TICKS - p)
    keep = (k >= 1000) & ((k < T_CMD - p) | (k >= T_CMD + 20))
    slewing = keep & (k > T_CMD) & (np.abs(np.r_[0.0, np.diff(rec["scale"])][:N_TICKS - p]) > 0)
    assert slewing.sum() > 5000                     # the comparison covers the slew itself
    err = np.abs(u_ff[:N_TICKS - p] - ref)[keep]
    size = np.abs(ref[keep]).max()
    print(f"\n{name}: max |u_ff(C) - ZPETC(r)| = {err.max():.3e} m ({err.max() / size:.1e} of max |u_ff|) over "
          f"{keep.sum()} ticks, {slewing.sum()} of them with the scale moving")
    # the C preview extrapolates the slew (to rounding); a window that mixes scales differs by about
    # (scale step) x (preview taps) x cam, some 1e-4 of |u_ff| at this rate
    assert err.max() <= 1e-9 * size

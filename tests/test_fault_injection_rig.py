"""Fault injection on the emulated rig: the generated firmware (real suite, controller F, full-scale
cam) closed around the nonlinear rig model, one tick at a time, each fault of the reliability
issue injected on the cam's flank after the loop has settled.  For each: the tool stays inside
the soft limits, the fault is reported with the right cause in the signals and in telemetry
(every record in order, none lost), and it latches.  The supply drop is in test_firmware_safety.
"""
import math
import shutil

import numpy as np
import pytest

import test_firmware_safety as safety
from generator.codegen import render as fw
from generator.codegen import fwmodel
from generator.core import wire as pr
from generator.core.cam import CamReference
from sim.rig import Rig

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

F = pr.FAULT_BITS
N = 200
T0 = 20 * N + 95                 # flank of the lobe, after 20 revolutions of learning


class RigPlant:
    """sim.rig.Rig behind the interface of fw_fixtures.LinearPlant (counts(), step(v))."""

    def __init__(self, seed: int = 0):
        self.rig = Rig(seed=seed)
        self.res = fw.DEFAULT_CONFIG["encoder_m_per_count"]
        self.enc = 0
        self.max_abs_position_m = 0.0

    def counts(self) -> int:
        return self.enc

    def step(self, v: float) -> None:
        out = self.rig.step(v)
        self.enc = int(round(out.encoder_m / self.res))
        self.max_abs_position_m = max(self.max_abs_position_m, abs(out.position_m))


@pytest.fixture(scope="module")
def lib(default_suite_file, tmp_path_factory):
    from generator.core.suitefile import load_suite
    suite = load_suite(default_suite_file)
    names = sorted(suite["controllers"])
    model = fwmodel.build_firmware_model(suite, names, CamReference().samples, suite_hash=suite["content_hash"])
    return fw.build_host_library(model, tmp_path_factory.mktemp("fw-fault")), names.index("F")


def _fw(lib):
    path, i_f = lib
    h = fw.HostFirmware(path)
    h.command(pr.encode_set_controller(1, i_f))
    return h


def _run(lib, n, **kw):
    plant = RigPlant()
    rec = safety.run(_fw(lib), n, plant=plant, **kw)
    rec["max_abs_position_m"] = plant.max_abs_position_m
    return rec


def _check(rec, cause, within):
    k = int(np.argmax(rec["faults"] != 0))
    assert rec["faults"][k] != 0, "no fault raised"
    assert np.all(rec["faults"][:T0] == 0), "a fault before the injection"
    assert T0 <= k <= T0 + within, (k, T0)
    assert rec["first"][k] == cause and np.all((rec["faults"][k:].astype(int) & cause) == cause)
    assert rec["max_abs_position_m"] < safety.SOFT
    tl = safety._telemetry(rec)
    assert [i for i, _, _ in tl] == list(range(len(rec["v"])))          # nothing lost
    assert all(r["faults"] & cause for i, r, _ in tl if i > k)
    return k


def test_encoder_jump(lib):
    rec = _run(lib, T0 + 3000, sensor=lambda k, c: c + 5000 if k >= T0 else c)
    _check(rec, F["ENCODER_JUMP"], 0)
    assert rec["state"][-1] in (pr.STATE["STOPPING"], pr.STATE["HOLDING"])   # ramping to the safe hold


def test_stuck_encoder(lib):
    rec = _run(lib, T0 + 3000, sensor=lambda k, c, frozen={}: frozen.setdefault("c", c) if k >= T0 else c)
    _check(rec, F["ENCODER_STUCK"], int(fw.DEFAULT_CONFIG["stuck_ms"] * 1e-3 / 5e-4) + 2)


def test_dac_saturation(lib):
    rec = _run(lib, T0 + 6000, actuator=lambda k, v: v - min(max(k - T0, 0) * 2e-4, 0.0205))
    _check(rec, F["SATURATION"], 4 * int(round(fw.DEFAULT_CONFIG["sat_fault_ms"] * 1e-3 / 5e-4)) + N)


@pytest.mark.parametrize("slot", ["kfb_state", "rc_memory"])
def test_nan_injected(lib, slot):
    rec = _run(lib, T0 + 2000, events={T0: lambda h: h.poison(slot, math.nan)})
    _check(rec, F["NONFINITE"], 0)
    assert np.all(np.isfinite(rec["v"]))


def test_link_cut_5s_keeps_tracking(lib):
    timeout = int(fw.DEFAULT_CONFIG["link_timeout_s"] / 5e-4)
    pings = {k: pr.encode_ping(k // 200 % 256, k) for k in range(0, T0, 200)}
    last = max(pings)
    back = last + 10000
    pings[back] = pr.encode_ping(7, 1)
    rec = _run(lib, back + 600, events=pings)
    lost = (rec["status"].astype(int) & pr.STATUS_BITS["LINK_LOST"]) != 0
    assert int(np.argmax(lost)) == last + timeout and not np.any(lost[back:])
    assert np.all(rec["faults"] == 0) and np.all(rec["state"] == pr.STATE["TRACKING"])
    assert rec["max_abs_position_m"] < safety.SOFT

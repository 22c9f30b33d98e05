"""The closed loop of the fault tests: the host firmware (HostFirmware) against a plant with sensor,
actuator and command events injected tick by tick (test_firmware_safety on the linear test plant,
test_fault_injection_rig on the nonlinear rig)."""
import numpy as np

from generator.core import wire as pr
from generator.codegen import render as fw
from testsupport import fw_fixtures as fx

SOFT = fw.DEFAULT_CONFIG["soft_limit_m"]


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


def telemetry_rows(rec):
    """(sample index, record, frame's first_fault) of every telemetry record of a run, in order."""
    out = []
    for f in rec["frames"]:
        if f.name == "telemetry":
            for j, r in enumerate(f.records):
                out.append((f.values["first_index"] + j, r, f.values["first_fault"]))
    return out

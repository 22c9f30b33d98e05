"""A stop and a resume at ten points of the cycle, at scales 0.1, 0.5, 0.8 and 1.0, in automatic
selection (issue 30, item 2): no spurious fault.

The board: the generated firmware with the board's own fault thresholds (realtime_config, as
`emulate --serve`) closed around the C rig, all six controllers of the default rig's designed
suite, the stops sent at exact ticks (the real-time path cannot place a stop within a revolution:
tests/test_realtime_operator.py stops where its keys land).

Issue 30's fault: `s` at scale 0.8 on E latched ENCODER_STUCK at the stop's sample.  The cause: at
the stop only the feedforward's preview became the hold, its past window still held the cam, and
the ZPETC rang on that step: the command moved 1.49-1.61 mm over 4 ticks while the tool sat on
the base circle with the encoder unchanged, one tick short of ENCODER_STUCK (unchanged 4 ticks
while the command moves more than stuck_error_m, 1 mm).  Asserted here besides "no fault": that
margin itself, the largest 4-tick command change while the encoder did not change.
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from generator.core import wire as pr
from generator.codegen.render import DEFAULT_CONFIG

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

N = 200
DT = 0.0005
PHASES = tuple(range(0, N, N // 10))           # ten points of the cycle
SCALES = (0.1, 0.5, 0.8, 1.0)


def _board(suite, scale):
    from sim.boards import emulator as em
    from sim.rigparams import load_rig
    rig = load_rig()
    table = em._cam_table(None, 600.0)
    model = em.firmware_model(suite, table, None)
    cfg = em.realtime_config(rig.values["encoder_resolution"], table.size, scale)
    cfg["init_decimation"] = 1
    return em.Emulator(em.build_library(model, cfg), rig, seed=0, n_per_rev=table.size)


class _Run:
    """Commands at exact ticks, every sample and ACK kept."""

    def __init__(self, emu):
        from supervisor.decode import records_array
        self.emu, self.dec, self.recs, self.acks, self.seq = emu, pr.FrameDecoder(), [], [], 0
        self._arr = records_array

    def run(self, n):
        while n > 0:
            k = min(n, 400)
            self.emu.run(k)
            n -= k
            for f in self.dec.feed(self.emu.read_tx(flush=True)):
                if f.name == "telemetry":
                    self.recs.append((f.values["first_index"], self._arr(f)))
                elif f.name == "ack":
                    self.acks.append(f.values)

    def send(self, encode, *args):
        self.seq = (self.seq + 1) & 0xFF
        self.emu.command(encode(self.seq, *args))
        return self.seq

    def last(self):
        return self.recs[-1][1][-1]

    def until(self, cond, limit):
        for _ in range(limit // 20):
            if cond(self.last()):
                return True
            self.run(20)
        return cond(self.last())

    def ack(self, seq):
        return next(a for a in self.acks if a["cmd_seq"] == seq)

    def arrays(self):
        idx = np.concatenate([np.arange(i, i + r.size) for i, r in self.recs])
        return idx, np.concatenate([r for _, r in self.recs])


def _stops_at(suite, scale):
    HOLD, STOP = pr.STATUS_BITS["HOLDING"], pr.STATUS_BITS["STOPPING"]
    r = _Run(_board(suite, scale))
    r.send(pr.encode_auto_select)
    r.run(30 * N)
    out = []
    for ph in PHASES:
        r.run((ph - r.emu.ticks) % N)                # the stop is applied at the tick of phase ph
        seq = r.send(pr.encode_stop)
        r.run(2)
        assert r.until(lambda x: x["status"] & HOLD, 6000), f"scale {scale}: no hold after the stop at {ph}"
        a = r.ack(seq)
        assert a["result"] == pr.RESULT["ACCEPTED"] and a["applied_index"] % N == ph
        r.run(100)
        seq = r.send(pr.encode_resume)
        r.run(2)
        assert r.ack(seq)["result"] == pr.RESULT["ACCEPTED"], f"resume refused after the stop at {ph}"
        # the resume ramp (the cam from scale 0 at the build's rate), then ten revolutions at the scale
        r.run(int(np.ceil(scale / DEFAULT_CONFIG["scale_rate_per_s"] / DT)) + 10 * N)
        assert not r.last()["status"] & (HOLD | STOP)
        out.append(int(a["applied_index"]))
    return r, out


@pytest.fixture(scope="module")
def suite(default_suite_file):
    from generator.core.suitefile import load_suite
    return load_suite(default_suite_file)


@pytest.mark.parametrize("scale", SCALES)
def test_stop_and_resume_at_ten_points_latch_no_fault(suite, scale):
    r, stops = _stops_at(suite, scale)
    idx, R = r.arrays()
    names = r.emu.controller_names()
    faults = np.flatnonzero(R["faults"])
    assert faults.size == 0, (f"scale {scale}: fault bits {R['faults'][faults[0]]} at sample {idx[faults[0]]} "
                              f"(stops at {stops})")
    # ENCODER_STUCK's margin where the stop finds the tool at rest (the base circle: the encoder
    # moved at most 2 counts over the 4 ticks before it): the command's largest change over 4 ticks
    # from the stop's tick on, over 20 ticks (the tracking command before it is not the stop's: on
    # the base circle F's moves up to 0.55 mm over 4 ticks with the sensor noise).  (The encoder itself is unchanged or not by the noise's whim:
    # the old firmware's 1.5 mm jump came one tick short of the fault in one run and not in another.)
    v, pos = R["v3m_m"].astype(float), R["pos_counts"].astype(np.int64)
    rest = []
    for k in stops:
        j = int(np.searchsorted(idx, k))
        if abs(pos[j] - pos[j - 4]) <= 2:
            rest.append((k % N, float(np.max(np.abs(v[j + 4:j + 24] - v[j:j + 20])))))
    used = sorted({names[c] for c in np.unique(R["controller"][np.searchsorted(idx, stops)])})
    print(f"\nscale {scale}: stops on {','.join(used)} at phases {[k % N for k in stops]}; at rest at "
          f"{[(p, round(d * 1e6)) for p, d in rest]}: largest 4-tick command change in the 20 ticks after "
          f"{max((d for _, d in rest), default=0.0) * 1e6:.0f} um (ENCODER_STUCK at "
          f"{DEFAULT_CONFIG['stuck_error_m'] * 1e6:.0f} um)")
    assert rest, "no stop found the tool at rest: the points do not cover the base circle"
    assert max(d for _, d in rest) < DEFAULT_CONFIG["stuck_error_m"] / 2

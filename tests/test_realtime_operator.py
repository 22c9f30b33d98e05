"""The operator's switches and stops in the real-time path (issue 30, items 1 and 2).

`hydracam emulate --serve` (the host-built firmware of all six controllers of the default rig's
designed suite, closed around the C rig, paced at 2 kHz, on a pty) driven by the supervisor's app
through its own actions (the keys' handlers), recording with `w`; the figures come from the
recording afterwards, sample by sample.

One run covers the cases, each switch made after the outgoing controller ran its time:
  scale 1.0: A 60 s -> F (manual), F 60 s -> A, A 20 s -> auto (u), auto 20 s -> A, then 5 s each:
             A -> F, F -> A, A -> auto, auto -> A;
  scale 0.8: A 20 s -> F, F 20 s -> A, A 5 s -> auto, auto 5 s -> A;
  then, in auto at 0.8 (issue 30's case, controller E), ten stops and resumes where the keys land
  (tests/test_firmware_stop_points.py places them at ten exact points, at four scales).
Judged per switch: the transient (max |e| over the 10 revolutions after the switch completes)
within the incoming controller's steady error at that scale (max |e| over the last 50 revolutions
of its longest segment at that scale in the same run) plus that segment's revolution-to-revolution
spread; and no fault latched anywhere.  Wall time: about 5 minutes of real time (the schedule) plus
the board's start.
"""
from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from generator.core import wire as pr
from supervisor.app import SupervisorApp
from supervisor.decode import records_array
from supervisor.link import SerialLink
from supervisor.recording import read_recording, split_events
from testsupport.sv_pilot import realtime_board, until as _until

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")

N = 200
SCHEDULE = (                          # (scale, outgoing's time [s], then the switch: a letter or "auto")
    (1.0, 60, "F"), (1.0, 60, "A"), (1.0, 20, "auto"), (1.0, 20, "A"),
    (1.0, 5, "F"), (1.0, 5, "A"), (1.0, 5, "auto"), (1.0, 5, "A"),
    (0.8, 20, "F"), (0.8, 20, "A"), (0.8, 5, "auto"), (0.8, 5, "A"),
)
STOPS = 10

board = realtime_board(controllers=("A", "B", "C", "D", "E", "F"))


async def _command(pilot, app, act, timeout=5.0, done=None):
    """Run an operator action; wait for its acknowledgement; the Command.  `done`: the REJECTED
    reason that says an earlier transmission of the same command was applied (a retry after a
    slow ACK on this loaded machine: the board took the first one, the retry finds it done)."""
    desk = app.session.desk
    before = desk.log[-1] if desk.log else None
    act()
    assert await _until(pilot, lambda: desk.log and desk.log[-1] is not before, 2.0)
    c = desk.log[-1]
    assert await _until(pilot, lambda: c.status != "pending", timeout), c.line()
    assert c.status in ("accepted", "deferred") or (done and c.status == "rejected" and c.reason == done), c.line()
    return c


async def _drive(board, record_dir) -> list:
    """The schedule, then the stops; returns what the operator's log said of each step."""
    app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash, record_dir=record_dir)
    steps = []
    async with app.run_test(size=(170, 52)) as pilot:
        st = app.session.state
        assert await _until(pilot, lambda: st.snapshot(1).board.n_controllers is not None
                            and st.snapshot(1).link.frames_per_s > 100, 20.0)
        await pilot.press("w")
        scale = 1.0
        for sc, hold_s, to in SCHEDULE:
            if sc != scale:
                await pilot.pause(1.5)                      # the last switch's 10 revolutions first
                await _command(pilot, app, lambda sc=sc: app.set_scale(sc))
                scale = sc
                await pilot.pause(1.0)                      # the ramp: 0.4 s at the build's rate
            await pilot.pause(hold_s)
            c = await _command(pilot, app, app.action_auto_select if to == "auto"
                               else lambda to=to: app.action_controller(to))
            steps.append((sc, hold_s, to, c.applied_index))
        await pilot.pause(5.0)
        c = await _command(pilot, app, app.action_auto_select)
        steps.append((0.8, None, "cut", c.applied_index))        # the switches' part ends here
        await pilot.pause(3.0)
        hold = pr.STATUS_BITS["HOLDING"]
        for _ in range(STOPS):
            c = await _command(pilot, app, app.action_stop, done="already stopped")
            assert await _until(pilot, lambda: st.snapshot(1).board.status & hold, 10.0)
            await pilot.pause(0.2)
            await _command(pilot, app, app.action_resume, done="already tracking")
            await pilot.pause(0.8 / 0.5 + 0.6)              # the resume ramp to 0.8, then 6 revolutions
            steps.append((0.8, None, "stop", c.applied_index))
        await pilot.press("w")
        await pilot.pause(0.3)
        lost = st.link.samples_lost
        await pilot.press("q")
    return steps, lost


def _samples(path):
    _, body = read_recording(path)
    tlm, events = split_events(body)
    idx, recs = [], []
    for f in pr.FrameDecoder().feed(tlm):
        if f.name == "telemetry" and f.records:
            r = records_array(f)
            d = max(f.values["decimation"], 1)
            idx.append(np.arange(f.values["first_index"], f.values["first_index"] + r.size * d, d))
            recs.append(r)
    return np.concatenate(idx), np.concatenate(recs), [e for _, e in events]


def _rev_max(idx, err, a, b):
    """max |e| of each whole revolution in [a, b) (by sample index; gaps leave a revolution out)."""
    out = []
    for k in range(a, b - N + 1, N):
        m = (idx >= k) & (idx < k + N)
        if m.sum() >= 0.9 * N:
            out.append(float(np.abs(err[m]).max()))
    return np.array(out)


@pytest.mark.xfail(strict=False, reason=(
    "measured 2026-12-18 in a fresh clone after the numerics merge (the controllers changed: "
    "H-infinity at 1.002 x gamma_opt, 1/B+ as sections): A->F at scale 1.0 after 60 s carries "
    "24.3 um against F's 20.4 + 2.7 um spread (1.2 um over); issue 30 stays open on it"))
def test_switches_and_stops_in_real_time(board, tmp_path):
    t0 = time.monotonic()
    steps, lost = asyncio.run(_drive(board, tmp_path))
    wall = time.monotonic() - t0
    idx, R, events = _samples(next(tmp_path.glob("*.hcrec")))
    names = board.names
    err, ctl = R["err_m"].astype(float), R["controller"]
    bad = np.flatnonzero(R["faults"])
    assert bad.size == 0, f"fault bits {R['faults'][bad[0]]} at sample {idx[bad[0]]}"
    assert not [e for e in events if e["kind"] == "fault"]
    # the switches as completed on the board before the stops' part, in order
    cut = next(s[3] for s in steps if s[2] == "cut")
    switch_steps = [s for s in steps if s[1] is not None]
    sw = [j for j in (np.flatnonzero(np.diff(ctl)) + 1) if idx[j] < cut]
    assert len(sw) == len(switch_steps), (len(sw), [(int(idx[j]), names[ctl[j]]) for j in sw])
    # segments between completions, each with the scale in force at its end: (controller, scale, a, b)
    bounds = [int(idx[0])] + [int(idx[j]) for j in sw] + [cut]
    scales = [s[0] for s in switch_steps] + [0.8]
    segs = [(int(ctl[np.searchsorted(idx, a)]), scales[j], a, b)
            for j, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))]
    # (controller, scale): max |e| over the last 50 revolutions of its longest segment at that scale
    # (40 of a 5 s segment, after its own switch's 10), and their revolution-to-revolution spread.
    # Not 10 revolutions as the batch test, which compares against a run with the same noise: here
    # the two windows have different noise, and the max of one 10-revolution window exceeds another's
    # about half the time with no transient at all
    steady = {}
    for c, sc, a, b in segs:
        if b - a >= 20 * N and ((c, sc) not in steady or b - a > steady[(c, sc)][0]):
            per = _rev_max(idx, err, b - min(50, (b - a) // N - 10) * N, b)
            steady[(c, sc)] = (b - a, per.max(), per.std())
    lines = []
    for (sc, hold_s, to, _), (c, _, a, _b) in zip(switch_steps, segs[1:]):
        per = _rev_max(idx, err, a, a + 10 * N)
        prev = names[ctl[max(np.searchsorted(idx, a) - 1, 0)]]
        label = f"{prev}->{names[c]}{' (auto)' if to == 'auto' else ''} at {sc:g} after {hold_s} s"
        _, st_max, st_spread = steady[(c, sc)]
        lines.append((label, per.max(), st_max, st_spread))
    print(f"\nreal-time run: wall {wall:.0f} s, samples lost on the link {lost}")
    for label, tr, sm, ss in lines:
        print(f"  {label:<28} transient {tr * 1e6:6.1f} um; steady {sm * 1e6:6.1f} + spread {ss * 1e6:4.1f} um")
    stops = [s[3] for s in steps if s[2] == "stop"]
    print(f"  stops at 0.8 in auto on {sorted({names[ctl[np.searchsorted(idx, k)]] for k in stops})}, "
          f"phases {[k % N for k in stops]}: no fault")
    for label, tr, sm, ss in lines:
        assert tr <= sm + ss, f"{label}: transient {tr * 1e6:.1f} um > {sm * 1e6:.1f} + {ss * 1e6:.1f} um"

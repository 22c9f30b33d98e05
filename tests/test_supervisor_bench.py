"""Keeping up at the full 2 kHz telemetry rate (issues 7, 17): nothing lost, CPU figure measured.

The emulator runs in its own process, so the CPU measured here (getrusage of this process: the
UI thread, the link worker and the decoder) is the supervisor's alone.  Default 5 s so the suite
stays quick; HYDRACAM_SV_BENCH_S=60 runs the issue's 60 s benchmark and prints the figures.

Honest under load (issue 17): what must hold on any machine is asserted exactly (whole frames
only; every sample the board made during the run counted once or counted as lost, the plots' ring
in sample order, and every sample the supervisor misses one the board reports having dropped).  Speed is a
measured figure; the throughput floor is judged only when the emulated board kept its own time
(its pacing report) and this process was not starved (the screen's refresh kept its 10 Hz);
otherwise the test is skipped with the figures that say "machine too slow".
"""
import asyncio
import os
import resource
import time

import numpy as np
import pytest

from supervisor.app import REFRESH_HZ, SupervisorApp
from supervisor.link import SerialLink

SECONDS = float(os.environ.get("HYDRACAM_SV_BENCH_S", "5"))


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def test_keeps_up_at_2khz_without_losing_frames():
    from testsupport.board import start_board
    board = start_board()
    try:
        async def main():
            app = SupervisorApp(SerialLink(board.path), suite_hash=board.suite_hash)
            async with app.run_test(size=(160, 48)) as pilot:
                st = app.session.state
                t0 = time.monotonic()
                while st.snapshot(1).link.frames_per_s < 150 and time.monotonic() - t0 < 10:
                    await asyncio.sleep(0.05)
                s0, c0, w0, r0 = st.snapshot(1), _cpu(), time.monotonic(), app.refreshes
                with st.lock:                     # counted samples and the board's index, together
                    n0, i0, l0 = st.total_samples, st.board.sample_index, st.link.samples_lost
                await asyncio.sleep(SECONDS)
                s1, c1, w1, r1 = st.snapshot(1), _cpu(), time.monotonic(), app.refreshes
                with st.lock:
                    n1, i1, l1 = st.total_samples, st.board.sample_index, st.link.samples_lost
                ring = st.snapshot()
                wall = w1 - w0
                out = {"wall_s": wall, "cpu_share": (c1 - c0) / wall, "refresh_hz": (r1 - r0) / wall,
                       "samples_per_s": (st.total_samples - n0) / wall,
                       "frames_per_s": (s1.link.stats.frames - s0.link.stats.frames) / wall,
                       "samples_lost": s1.link.samples_lost, "seq_gaps": s1.link.stats.seq_gaps,
                       "crc_errors": s1.link.stats.crc_errors, "truncated": s1.link.stats.truncated,
                       "decimation": s1.board.decimation,
                       "counted": n1 - n0, "index_span": i1 - i0, "lost_in_run": l1 - l0}
                good = ring.index[~np.isnan(ring.ref)]
                order_kept = bool(np.all(np.diff(good) > 0))
                gaps = int(np.count_nonzero(np.diff(good) != 1))
                await pilot.press("q")
                return out, order_kept, gaps
        out, order_kept, gaps = asyncio.run(main())
    finally:
        board.stop()
    rep = board.report() if hasattr(board, "report") else None
    print("\nsupervisor benchmark:", {k: round(v, 3) for k, v in out.items()})
    print(f"supervisor CPU share {out['cpu_share'] * 100:.1f} % of one core "
          f"at {out['samples_per_s']:.0f} samples/s (figure for the notes, not a pass criterion)")
    if rep:
        print(f"board pacing: {rep['late_ticks']} late ticks of {rep['ticks']}, worst lag "
              f"{rep['worst_lag_s'] * 1e3:.0f} ms, {rep['samples_dropped']} samples dropped")
    # exact, on any machine
    assert out["decimation"] == 1                        # full rate, no decimation
    assert out["crc_errors"] == 0 and out["truncated"] == 0
    # every sample the board made in the run was counted once, or counted as lost
    assert out["counted"] + out["lost_in_run"] == out["index_span"]
    assert order_kept                                    # the plots' ring holds them in order
    if out["samples_lost"] == 0:
        assert gaps == 0
    if rep is not None:
        assert out["samples_lost"] <= rep["samples_dropped"]      # no loss the board did not report
    else:
        assert out["samples_lost"] == 0 and out["seq_gaps"] == 0
    # speed, where the machine allowed it to be judged
    slow = []
    if rep is not None and (rep["worst_lag_s"] > 0.1 or rep["late_ticks"] > 0.02 * rep["ticks"]):
        slow.append(f"the emulated board ran late ({rep['late_ticks']} late ticks, worst "
                    f"{rep['worst_lag_s'] * 1e3:.0f} ms)")
    if out["refresh_hz"] < 0.8 * REFRESH_HZ:
        slow.append(f"the screen refreshed at {out['refresh_hz']:.1f} of {REFRESH_HZ} Hz (this process starved)")
    if slow:
        pytest.skip("machine too slow: " + "; ".join(slow)
                    + f"; measured {out['samples_per_s']:.0f} samples/s, CPU {out['cpu_share'] * 100:.1f} %")
    assert out["samples_per_s"] > 1800
    assert out["samples_lost"] == 0

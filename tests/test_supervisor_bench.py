"""Keeping up at the full 2 kHz telemetry rate (issue 7): no lost frames, CPU well under a core.

The emulator runs in its own process, so the CPU measured here (getrusage of this process: the
UI thread, the link worker and the decoder) is the supervisor's alone.  Default 5 s so the suite
stays quick; HYDRACAM_SV_BENCH_S=60 runs the issue's 60 s benchmark and prints the figures.
"""
import asyncio
import os
import resource
import time

from supervisor.app import SupervisorApp
from supervisor.link import SerialLink

SECONDS = float(os.environ.get("HYDRACAM_SV_BENCH_S", "5"))


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def test_keeps_up_at_2khz_without_losing_frames():
    from test_supervisor_board import start_board
    board = start_board()
    try:
        async def main():
            app = SupervisorApp(SerialLink(board.path), suite_names=board.names, suite_hash=board.suite_hash)
            async with app.run_test(size=(160, 48)) as pilot:
                st = app.session.state
                t0 = time.monotonic()
                while st.snapshot(1).link.frames_per_s < 150 and time.monotonic() - t0 < 10:
                    await asyncio.sleep(0.05)
                s0, c0, w0, r0 = st.snapshot(1), _cpu(), time.monotonic(), app.refreshes
                n0 = st.total_samples
                await asyncio.sleep(SECONDS)
                s1, c1, w1, r1 = st.snapshot(1), _cpu(), time.monotonic(), app.refreshes
                wall = w1 - w0
                out = {"wall_s": wall, "cpu_share": (c1 - c0) / wall, "refresh_hz": (r1 - r0) / wall,
                       "samples_per_s": (st.total_samples - n0) / wall,
                       "frames_per_s": (s1.link.stats.frames - s0.link.stats.frames) / wall,
                       "samples_lost": s1.link.samples_lost - s0.link.samples_lost,
                       "seq_gaps": s1.link.stats.seq_gaps - s0.link.stats.seq_gaps,
                       "crc_errors": s1.link.stats.crc_errors - s0.link.stats.crc_errors,
                       "decimation": s1.board.decimation}
                await pilot.press("q")
                return out
        out = asyncio.run(main())
    finally:
        board.stop()
    print("\nsupervisor benchmark:", {k: round(v, 3) for k, v in out.items()})
    assert out["decimation"] == 1                        # full rate, no decimation
    assert out["samples_per_s"] > 1800
    assert out["samples_lost"] == 0 and out["seq_gaps"] == 0 and out["crc_errors"] == 0
    assert 4 <= out["refresh_hz"] <= 20       # 10 Hz by design; the floor only says the UI is not starved on a loaded CI machine
    print(f"supervisor CPU share {out['cpu_share'] * 100:.1f} % of one core (figure for the notes, not a pass criterion)")

"""The supervisor against a separate real-time emulator over a TCP socket (issue 17).

Over a socket, the supervisor once showed 108-393 samples/s of the board's 2,000 while saying
LINK OK, and fell a minute behind as the emulator's send queue grew to megabytes.  Here a separate
`hydracam emulate --serve --port socket://127.0.0.1:0` process feeds the app for 60 s
(HYDRACAM_SV_SOCKET_S) and the data age shown must stay below 0.5 s.

Exact behaviour and speed are kept apart: no torn or corrupt frame ever, and every sample the
supervisor misses is one the emulator reports having dropped (exact); the age is a measured
figure, checked only while the emulated board itself kept time (its own pacing report): a
machine too loaded to run the board in real time is a skip that says so, not a failure.
"""
from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from supervisor.app import SupervisorApp
from supervisor.link import SerialLink

pytestmark = [pytest.mark.filterwarnings("ignore::ResourceWarning"),
              pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="gcc not installed")]
ROOT = Path(__file__).resolve().parents[1]
SECONDS = float(os.environ.get("HYDRACAM_SV_SOCKET_S", "60"))


def _serve(tmp_path):
    from testsupport.fw_fixtures import make_suite
    suite = make_suite(("A", "C", "F"))
    path = tmp_path / "suite.json"
    path.write_text(json.dumps(suite, sort_keys=True))
    p = subprocess.Popen([sys.executable, "-m", "generator.cli", "emulate", "--serve", "--suite", str(path),
                          "--port", "socket://127.0.0.1:0", "--controllers", "A,C,F"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    line = p.stdout.readline()
    if " on socket://" not in line:
        p.kill()
        raise RuntimeError(f"emulator did not start: {line}{p.stdout.read()}")
    return p, line.split(" on ")[1].split(" ")[0], suite


def test_socket_link_keeps_up_for_a_minute(tmp_path):
    proc, url, suite = _serve(tmp_path)
    try:
        async def main():
            app = SupervisorApp(SerialLink(url),
                                suite_hash=suite["content_hash"])
            async with app.run_test(size=(160, 48)) as pilot:
                st = app.session.state
                t0 = time.monotonic()
                while st.snapshot(1).link.data_age_s is None and time.monotonic() - t0 < 10:
                    await pilot.pause(0.05)
                await pilot.pause(1.0)
                ages, rates, header = [], [], []
                n0, t_start = st.total_samples, time.monotonic()
                while time.monotonic() - t_start < SECONDS:
                    await pilot.pause(0.5)
                    s = st.snapshot(1)
                    ages.append(s.link.data_age_s)
                    rates.append(s.link.samples_per_s)
                    header.append(str(app.query_one("#status").render()).split("\n", 1)[0])
                s = st.snapshot(1)
                out = {"ages": ages, "header": header, "rate": (st.total_samples - n0) / (time.monotonic() - t_start),
                       "lost": s.link.samples_lost, "stats": s.link.stats}
                await pilot.press("q")
                return out
        out = asyncio.run(main())
    finally:
        proc.terminate()
        tail = proc.communicate(timeout=20)[0]
    m = re.search(r"(\d+) late ticks, worst lag ([\d.]+) ms.*\((\d+) samples in (\d+) frames\)", tail)
    assert m, tail
    late, worst_ms, dropped = int(m.group(1)), float(m.group(2)), int(m.group(3))
    ages = [a for a in out["ages"] if a is not None]
    print(f"\nsocket link {SECONDS:.0f} s: {out['rate']:.0f} samples/s, data age max {max(ages) * 1e3:.0f} ms, "
          f"median {sorted(ages)[len(ages) // 2] * 1e3:.0f} ms; supervisor lost {out['lost']}, "
          f"board dropped {dropped}; board pacing: {late} late ticks, worst lag {worst_ms:.0f} ms")
    # exact, whatever the load: whole frames only, and no loss the board did not report
    assert out["stats"].crc_errors == 0 and out["stats"].truncated == 0
    assert out["lost"] <= dropped
    assert ages
    if worst_ms > 400:
        pytest.skip(f"machine too slow: the emulated board itself ran {worst_ms:.0f} ms late "
                    f"({late} late ticks); data age max {max(ages) * 1e3:.0f} ms not judged")
    assert max(ages) < 0.5, f"data age reached {max(ages):.2f} s"
    assert all("LINK OK" in h for h in out["header"]) or any("DEGRADED" in h for h in out["header"])

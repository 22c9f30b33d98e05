"""Campaign runs: rows independent of the number of workers, resumable after SIGINT, complete when
a worker of a separate dask cluster is killed, unstable and faulted rigs stored as results.

Short cases (a fixed 60 settling cycles, one scale) keep this to seconds of simulation."""
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from generator.cli import main

N_CASES = 24          # 12 sample rigs x F, A x full scale
CAMPAIGN = '''schema = "hydracam-campaign/1"
name = "small"
suite = "{suite}"
controllers = ["F", "A"]
scales = [1.0]
samples = 12
seed = 5
settle_cycles = 60
[vary.hydraulics]
p_supply = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
beta = {{ dist = "normal", kind = "relative", std = 0.05, low = 0.9, high = 1.1 }}
[vary.actuator]
mass = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
f_coulomb = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
'''
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def campaign(default_suite_file, tmp_path_factory):
    path = tmp_path_factory.mktemp("campaign") / "small.toml"
    path.write_text(CAMPAIGN.format(suite=default_suite_file))
    return path


@pytest.fixture(scope="module")
def reference(campaign, tmp_path_factory):
    """The campaign on a LocalCluster of one worker."""
    out = tmp_path_factory.mktemp("ref")
    assert main(["campaign", str(campaign), "--workers", "1", "--out", str(out), "--no-progress"]) == 0
    return pq.read_table(out / "results.parquet"), out


def test_one_and_two_workers_give_identical_rows(campaign, reference, tmp_path):
    ref, ref_out = reference
    assert ref.num_rows == N_CASES and ref.column("case").to_pylist() == list(range(N_CASES))
    assert set(ref.column("status").to_pylist()) <= {"ok", "unstable", "failed"} and "ok" in ref.column("status").to_pylist()
    assert main(["campaign", str(campaign), "--workers", "2", "--out", str(tmp_path), "--no-progress"]) == 0
    two = pq.read_table(tmp_path / "results.parquet")
    assert two.equals(ref)                     # every column, bit for bit
    for f in ("summary.json", "report.html", "figures/hist_rms.png", "figures/scatter.png",
              "figures/correlations.png"):
        assert (ref_out / f).stat().st_size > 0
    assert (ref_out / "figures/scatter.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list((tmp_path / "parts").glob("*"))     # consolidated


def test_complete_campaign_runs_nothing_again(campaign, reference, capsys):
    ref, out = reference
    before = (out / "results.parquet").read_bytes()
    assert main(["campaign", str(campaign), "--workers", "1", "--out", str(out), "--no-progress"]) == 0
    assert "all 24 cases already in" in capsys.readouterr().out
    assert (out / "results.parquet").read_bytes() == before


def test_more_samples_run_only_the_new_cases(campaign, reference, tmp_path, capsys):
    import shutil

    ref, out = reference
    grown = tmp_path / "grown.toml"
    grown.write_text(campaign.read_text().replace("samples = 12", "samples = 13"))
    shutil.copytree(out, tmp_path / "out")
    assert main(["campaign", str(grown), "--workers", "1", "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    assert "resuming, 24 of 26 cases already in" in capsys.readouterr().out
    t = pq.read_table(tmp_path / "out" / "results.parquet")
    assert t.column("case").to_pylist() == list(range(26))
    assert t.slice(0, N_CASES).equals(ref) and set(t.slice(N_CASES).column("sample").to_pylist()) == {12}


def test_another_campaign_in_the_same_folder_is_refused(campaign, reference, tmp_path, capsys):
    _, out = reference
    other = tmp_path / "other.toml"
    other.write_text(campaign.read_text().replace("seed = 5", "seed = 6"))
    assert main(["campaign", str(other), "--out", str(out)]) == 2
    assert "holds the results of another campaign" in capsys.readouterr().err


def _cli(campaign, out, *extra):
    return subprocess.Popen([str(BIN / "hydracam"), "campaign", str(campaign), "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_line(proc, pattern, timeout=120.0):
    """Read proc's stderr in a thread; an Event set when a line contains pattern."""
    seen = threading.Event()
    lines = []

    def reader():
        for line in proc.stderr:
            lines.append(line)
            if pattern in line:
                seen.set()
    threading.Thread(target=reader, daemon=True).start()
    return seen, lines


def test_sigint_then_restart_completes_with_every_case_once(campaign, reference, tmp_path):
    ref, _ = reference
    proc = _cli(campaign, tmp_path, "--workers", "1")
    seen, lines = _wait_for_line(proc, "campaign small: ")
    assert seen.wait(180), "".join(lines)
    # a part file exists once the first result is stored
    deadline = time.monotonic() + 60
    while not list((tmp_path / "parts").glob("part-*.parquet")) and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)      # as Ctrl-C in a terminal: the cluster's processes too
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out + "".join(lines)
    assert "interrupted" in out and not (tmp_path / "results.parquet").exists()
    parts = [pq.read_table(p) for p in (tmp_path / "parts").glob("part-*.parquet")]
    stored = sorted(c for t in parts for c in t.column("case").to_pylist())
    assert 0 < len(stored) < N_CASES and len(stored) == len(set(stored))
    assert main(["campaign", str(campaign), "--workers", "1", "--out", str(tmp_path), "--no-progress"]) == 0
    done = pq.read_table(tmp_path / "results.parquet")
    assert done.column("case").to_pylist() == list(range(N_CASES))
    assert done.equals(ref)
    runs = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert len(runs) == 2 and '"interrupted": true' in runs[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


def test_separate_scheduler_worker_killed_loses_no_case(campaign, reference, tmp_path):
    from distributed import Client

    ref, _ = reference
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    sched = subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                              "--dashboard-address", ":0"], **quiet)
    workers = []
    try:
        for _ in range(2):
            workers.append(subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nthreads", "1",
                                             "--nworkers", "1", "--no-dashboard"], **quiet))
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(addr, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=60)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        with Client(addr, timeout="5s") as c:
            pids = c.run(os.getpid)                          # worker address -> worker process
            proc = _cli(campaign, tmp_path, "--scheduler", addr)
            seen, lines = _wait_for_line(proc, "campaign small: ")
            assert seen.wait(180), "".join(lines)
            assert proc.poll() is None, "the campaign ended before a worker could be killed"
            # kill (worker and nanny) a worker that is running a case right now
            busy = {}
            while not busy and proc.poll() is None:
                busy = {a: k for a, k in c.processing().items() if any("-payload" not in x for x in k)}
            assert busy, "the campaign ended before a worker could be killed"
            addr_busy, keys = next(iter(busy.items()))
            victim = next(w for w in workers if os.getpgid(pids[addr_busy]) == w.pid)
            os.killpg(victim.pid, signal.SIGKILL)
            victim.wait(timeout=30)
        assert keys
        out, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, out + "".join(lines)
        done = pq.read_table(tmp_path / "results.parquet")
        assert done.column("case").to_pylist() == list(range(N_CASES))   # none lost, none twice
        assert done.equals(ref)
    finally:
        for p in workers + [sched]:
            _stop(p)


def test_unstable_and_faulted_rigs_are_results(default_suite):
    """A rig with four times the moving mass (40 kg) diverges (reference rule) or trips the board's
    3 mm tracking-error fault (board supervision): both are rows, not exceptions."""
    from sim.campaign.runner import run_case_task
    from sim.rigparams import load_rig

    rig = load_rig()
    base = {"suite": default_suite, "rig_path": str(rig.path), "rig_name": rig.name, "rig_values": dict(rig.values),
            "cam": None, "plugins": ["fb", "rc", "ff"], "rpm": 600.0, "settle_cycles": 20}
    case = {"index": 3, "sample": 1, "controller": "F", "scale": 1.0, "noise_seed": 0,
            "values": [["actuator_mass", 40.0]]}
    row = run_case_task({**base, "supervision": "reference"}, case)
    assert row["status"] == "unstable" and row["reason"].startswith("diverged at t =")
    assert row["case"] == 3 and row["rms_um"] is None and row["actuator_mass"] == 40.0
    assert row["size_rms_um"] > 1e3 and row["predicted_rms_um"] > 0      # a failure keeps its size
    row = run_case_task({**base, "supervision": "board"}, case)
    assert row["status"] == "fault: TRACKING" and row["rms_um"] is None
    row = run_case_task({**base, "supervision": "reference"}, {**case, "controller": "G"})
    assert row["status"] == "error: InputError" and "'G'" in row["reason"]


def test_a_master_profile_runs_in_every_case(default_suite_file, tmp_path):
    """`master = "ripple:600:0.02:2"` in the campaign file: each case is the rig and noise drawn
    for it, run with that master (sim.boards.emulator.run_master_case_c), the numbers of the same
    run made directly; the results' manifest names the profile."""
    import json

    from generator.core.master import parse_master
    from generator.core.suitefile import load_suite
    from sim.boards.emulator import run_master_case_c
    from sim.campaign.draw import all_cases
    from sim.campaign.spec import load_campaign
    from sim.experiments.tracking import TrackingCase
    from sim.rigparams import load_rig

    path = tmp_path / "ripple.toml"
    path.write_text(CAMPAIGN.format(suite=default_suite_file).replace('controllers = ["F", "A"]', 'controllers = ["F"]')
                    .replace("samples = 12", "samples = 2").replace("settle_cycles = 60", 'settle_cycles = 10\nmaster = "ripple:600:0.02:2"'))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--workers", "1", "--out", str(out), "--no-progress"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["case"] for r in rows] == [0, 1] and all(r["status"] == "ok" for r in rows), rows
    assert json.loads((out / "campaign.json").read_text())["master"] == "ripple:600:0.02:2"
    k = all_cases(load_campaign(path))[1]
    res = run_master_case_c(load_suite(default_suite_file), TrackingCase("F", 1.0, ("fb", "rc", "ff"), k.noise_seed, 600.0, 10),
                            parse_master("ripple:600:0.02:2"), load_rig().with_values(**dict(k.values)))
    assert rows[1]["rms_um"] == res["metrics"]["rms_um"] and rows[1]["max_um"] == res["metrics"]["max_um"]
    assert rows[1]["rms_um"] > 8.0          # the ripple's error (13-16 um at 1-2 Hz), not the steady 3.8 um

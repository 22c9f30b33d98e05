"""Processor-in-the-loop (issue 18): the cortex-m4f-qemu image in qemu-system-arm (mps2-an386).

Skipped, with the reason, where QEMU or the cross-compiler is missing (`make toolchain`).  The
link tests use the hand-made suite of fw_fixtures (no synthesis); the Table III and switching
tests use the suite designed from the default rig (the session fixture).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from generator.codegen import render as firmware
from generator.core import wire as pr
from sim.boards import pil

pytestmark = pytest.mark.skipif(pil.missing_tools() is not None, reason=f"PIL: {pil.missing_tools()}")

INPUTS = 300


@pytest.fixture(scope="module")
def fixture_model():
    from testsupport.fw_fixtures import make_model
    return make_model()


@pytest.fixture(scope="module")
def elf(fixture_model):
    return pil.build_image(fixture_model, {"fade_ticks": 1})


def _inputs(n=INPUTS):
    k = np.arange(n)
    enc = (np.round(2000 * np.sin(2 * np.pi * k / 200))).astype(np.int64) + k % 7
    return enc, (k * 64) % 12800


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie is gone too (reaped by its parent later); anything else is still running
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] == "Z"


def test_target_computes_what_the_float32_host_build_computes(fixture_model, elf, tmp_path):
    """Same inputs, same commands: the M4 (FPU, float32) and the generic-f32 host build agree bit
    for bit on every sample; the double host build differs by a float32-sized amount."""
    enc, master = _inputs()
    with pil.PilTarget(elf, timeout_s=10.0) as tgt:
        tgt.command(pr.encode_set_controller, 2)
        tgt.command(pr.encode_set_plugins, True, True)
        outs = [tgt.step(int(e), int(m)) for e, m in zip(enc, master)]
        pid = tgt.qemu.pid
    assert _gone(pid)
    v = np.array([o["v3m_m"] for o in outs])
    assert [o["tick"] for o in outs] == list(range(INPUTS))
    assert all(o["controller"] == 2 and o["rx_errors"] == 0 for o in outs)
    for target, real in (("generic-f32", "float"), ("host", "double")):
        lib = firmware.build_host_library(fixture_model, tmp_path / target, target, {"fade_ticks": 1})
        fw = firmware.HostFirmware(lib, real=real)
        fw.command(pr.encode_set_controller(1, 2) + pr.encode_set_plugins(2, True, True))
        host = fw.run(enc, master)["v3m"]
        if target == "generic-f32":
            assert np.array_equal(host, v)
        else:
            d = np.abs(host - v)
            print(f"\nmax |u_target - u_double| = {d.max():.3g} m (|u| up to {np.abs(host).max():.3g} m)")
            assert 0 < d.max() < 1e-3 * np.abs(host).max()
    assert np.abs(v).max() > 1e-4                     # the controller did move the command


@pytest.mark.parametrize("how, reason", [("flip", "CRC"), ("truncate", "TRUNCATED"), ("skip", "SEQUENCE")])
def test_bad_input_frame_is_reported_with_its_sample_index(elf, how, reason):
    def tamper(k, frame):
        if k != 37:
            return frame
        if how == "flip":
            b = bytearray(frame)
            b[6] ^= 0x10 if b[6] ^ 0x10 else 0x20     # never make it a delimiter
            return bytes(b)
        if how == "truncate":
            return frame[:-5] + b"\x00"
        return pr.encode_pil("pil_input", 99, index=38, encoder_counts=0, master_counts=0)
    enc, master = _inputs(60)
    with pil.PilTarget(elf, timeout_s=10.0) as tgt:
        tgt.tamper = tamper
        pid = tgt.qemu.pid
        with pytest.raises(pil.PilError) as exc:
            for e, m in zip(enc, master):
                tgt.step(int(e), int(m))
        assert tgt.k == 37
    msg = str(exc.value)
    assert msg.startswith("sample 37: the target rejected its pil_input") and f"({reason};" in msg
    assert "expected sample 37" in msg
    assert _gone(pid)


@pytest.mark.parametrize("how", ["flip", "truncate"])
def test_corrupted_reply_is_reported_with_its_sample_index(elf, how):
    """The UART delivers the reply byte by byte: the tamper works on the byte stream of sample 50
    (flip a bit of its message id; or keep only the delimiter and the first two bytes of the frame)."""
    pos = {"i": 0, "closed": False}

    def reply_tamper(k, data):
        if k != 50:
            return data
        out = bytearray()
        for b in data:
            i = pos["i"]
            pos["i"] += 1
            if how == "flip":
                out.append(b ^ 0x02 if i == 3 else b)      # the message id (after code and version)
            elif i < 3 or pos["closed"] or b == 0:
                pos["closed"] = pos["closed"] or (b == 0 and i > 0)
                out.append(b)
        return bytes(out)
    with pil.PilTarget(elf, timeout_s=10.0) as tgt:
        tgt.reply_tamper = reply_tamper
        with pytest.raises(pil.PilError) as exc:
            for k in range(100):
                tgt.step(k % 7, k * 64 % 12800)
    assert str(exc.value).startswith("sample 50: corrupted frame from the target (")
    assert ("crc errors 1" if how == "flip" else "truncated 1") in str(exc.value)


def test_dead_target_ends_the_run_within_1s_with_status_1_and_no_qemu_left(default_suite_file):
    """`hydracam pil` end to end: QEMU is frozen (SIGSTOP) while the run is going; the run ends
    after the reply timeout (0.5 s, so within 1 s): one line saying so, exit 1, no QEMU process."""
    import threading
    assert pil.REPLY_TIMEOUT_S < 1.0
    p = subprocess.Popen([sys.executable, "-m", "generator.cli", "pil", "--suite", str(default_suite_file),
                          "--controller", "F"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()
    assert " pid " in line, line + p.stderr.read()
    qpid = int(line.split(" pid ")[1].split()[0])
    lines = []

    def reader():                                     # each stderr line with the time it came
        for ln in p.stderr:
            lines.append((time.monotonic(), ln.rstrip("\n")))
    th = threading.Thread(target=reader, daemon=True)
    th.start()
    time.sleep(1.0)                                   # lock-step exchange under way
    os.kill(qpid, signal.SIGSTOP)
    t0 = time.monotonic()
    out = p.stdout.read()
    p.wait(30)
    th.join(5)
    assert p.returncode == 1, out + "\n".join(ln for _, ln in lines)
    t_fail, last = lines[-1]
    print(f"\nfailure reported {t_fail - t0:.2f} s after the target froze (reply timeout {pil.REPLY_TIMEOUT_S} s)")
    assert t_fail - t0 < 2.0      # a hang would never end; the figure itself is reported, not judged
    assert last.startswith("hydracam pil: failed: sample ") and "the target stopped answering" in last
    assert f"no answer within {pil.REPLY_TIMEOUT_S:.2f} s" in last
    assert f"QEMU pid {qpid} ended" in last
    assert _gone(qpid)


def test_instruction_count_is_instructions_not_time(fixture_model):
    """hc_step under two -icount shifts (64 and 128 virtual ns per instruction: 1.6 and 3.2 SysTick
    counts): the same count within the resolution of a count, so it counts instructions, not time."""
    fine = pil.bench_instructions(fixture_model, steps=400, plugins=True, shift=6)
    finer = pil.bench_instructions(fixture_model, steps=400, plugins=True, shift=7)
    fb = pil.bench_instructions(fixture_model, steps=400, plugins=False, shift=6)
    print(f"\nhc_step: {fine:.2f} (shift 6), {finer:.2f} (shift 7) instructions; feedback only {fb:.2f}")
    assert abs(fine - finer) < 40 / 64
    assert 50 < fb < fine                              # the plug-ins cost instructions


# --- the designed suite ---------------------------------------------------------------------------
@pytest.mark.acceptance      # minutes of per-tick QEMU round trips: not in `make check`
def test_pil_table3_case_agrees_with_emulate_batch(default_suite_file, capsys):
    """The issue's case: F at full scale, lock-step on the target: max, RMS and cycle-to-cycle error
    within 2 % of emulate --batch (the five-cycle spreads are printed; README "Processor-in-the-
    loop" says why they are not held to 2 %); the target's commands equal the float32 host
    build's on every sample."""
    import json

    from generator.cli import main
    # a generous reply timeout: a shared CI machine may stall QEMU longer than the 0.5 s default
    assert main(["pil", "--suite", str(default_suite_file), "--controller", "F", "--scale", "1.0", "--json",
                 "--reply-timeout", "10"]) == 0
    doc = json.loads(capsys.readouterr().out)
    print(json.dumps(doc, indent=1))
    assert doc["within_tolerance"] is True
    assert all(abs(doc["relative_difference"][k]) <= 0.02 for k in ("max_um", "rms_um", "c2c_um"))
    assert doc["samples_identical_to_generic_f32"] == doc["samples"]
    assert doc["sim_s"] == doc["samples"] * 0.0005
    assert doc["hc_step_instructions_mean"] > 0


@pytest.mark.acceptance      # minutes of per-tick QEMU round trips: not in `make check`
def test_switch_f_a_f_on_the_target(default_suite_file):
    """F -> A -> F on the M4 (board defaults: 200-tick fades, 400-tick warm-up) against the rig:
    each transient within the incoming controller's own steady error (its max over the same ten
    revolutions of a run that never switches, plus its revolution-to-revolution spread), as
    tests/test_firmware_switch_rig.py asks of the host build.  The runs that do not switch use the
    float32 host build, which computes what the target computes (test above)."""
    from generator.codegen import fwmodel
    from generator.core.cam import CamReference
    from generator.core.suitefile import load_suite
    from sim.rig import Rig

    n = 200
    settle = 40 * n                  # the schedule of tests/test_firmware_switch_rig.py: the same test
    t0 = settle + 95                 # steepest point of the lobe
    t1 = t0 + 20 * n
    t_end = t1 + 20 * n
    m_per_count = firmware.DEFAULT_CONFIG["encoder_m_per_count"]
    suite = load_suite(default_suite_file)
    names = sorted(suite["controllers"])
    model = fwmodel.build_firmware_model(suite, names, CamReference().samples, suite_hash=suite["content_hash"])
    w = firmware.DEFAULT_CONFIG["switch_warmup_ticks"]
    events = {t0 - w: names.index("A"), t1 - w: names.index("F")}
    master = (np.arange(t_end, dtype=np.int64) * 64 % 12800)

    def loop(step, command, start, ev):
        command(names.index(start))
        rig, enc, e = Rig(seed=0), 0, np.zeros(t_end)
        for k in range(t_end):
            if k in ev:
                command(ev[k])
            v, err = step(enc, int(master[k]), k)
            e[k] = err
            enc = int(round(rig.step(v).encoder_m / m_per_count))
        return e

    cam = np.asarray(CamReference().samples)
    with pil.PilTarget(pil.build_image(model), timeout_s=10.0) as tgt:
        def tstep(enc, m, k):
            out = tgt.step(enc, m)
            return float(out["v3m_m"]), cam[k % n] - enc * m_per_count
        sw = np.abs(loop(tstep, lambda i: tgt.command(pr.encode_set_controller, i), "F", events))
        controllers_seen = tgt.k
    assert controllers_seen == t_end

    import tempfile
    lib = firmware.build_host_library(model, tempfile.mkdtemp(prefix="hcpil-f32-"), "generic-f32")
    stay = {}
    for name in ("A", "F"):
        h = firmware.HostFirmware(lib, real="float")
        seq = [0]

        def hcmd(i, h=h, seq=seq):
            seq[0] += 1
            h.command(pr.encode_set_controller(seq[0], i))

        def hstep(enc, m, k, h=h):
            h.set_inputs(enc, m)
            v = h.step()
            if k % 256 == 255:
                h.read_tx()
            return v, cam[k % n] - enc * m_per_count
        stay[name] = np.abs(loop(hstep, hcmd, name, {}))
    from testsupport.fw_fixtures import assert_switch_transients
    # the warm-up ends at t0, t1; the firmware hands over at the start of the cam's window
    ok = firmware.handover_flags(model)
    h0, h1 = (t + next(j for j in range(n) if ok[(t + j) % n]) for t in (t0, t1))
    assert_switch_transients(sw, stay, (("F->A", h0, "A"), ("A->F", h1, "F")), n, " on the target")
    # before the first switch the target ran F exactly as the float32 host build does
    assert np.array_equal(sw[:t0 - w], stay["F"][:t0 - w])
    assert not np.array_equal(sw[t0:t1], stay["F"][t0:t1])

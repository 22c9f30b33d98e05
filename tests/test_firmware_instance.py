"""The firmware as an instance (issue 27 item 4): a caller-owned hc_t, so that two instances run
side by side in one process on one copy of the library, each computing exactly what it computes
alone; and the overrun detection of the Cortex-M glue (SysTick's pending bit at the end of the
handler), tested in QEMU with a tick made too long.

The hand-made suite of fw_fixtures (no synthesis) on the default rig model.
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from generator.codegen import render as fw
from generator.core import wire as pr

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

TICKS = 1500
CHUNK = 37                       # interleaving chunk: not a divisor of the revolution (200)


@pytest.fixture(scope="module")
def model():
    from testsupport.fw_fixtures import make_model
    return make_model()


@pytest.fixture(scope="module")
def emu_lib(model):
    from sim.boards import emulator as em
    from sim.rigparams import load_rig
    params = load_rig()
    n = len(model["cam"]["table_m"])
    cfg = em.batch_config(params.values["encoder_resolution"], n, 1.0)
    return em.build_library(model, cfg), params, n


def _emulator(emu_lib, controller: int, scale: float, seed: int):
    from sim.boards import emulator as em
    lib, params, n = emu_lib
    e = em.Emulator(lib, params, seed=seed, n_per_rev=n)
    e.command(pr.encode_set_controller(1, controller) + pr.encode_set_plugins(2, True, True)
              + pr.encode_set_scale_rate(3, 0.5) + pr.encode_set_cam_scale(4, scale))
    return e


def _track(e, ticks: int) -> np.ndarray:
    rec = e.track(np.zeros(ticks), divergence_m=1e9)          # never stops early
    assert rec["ticks"] == ticks
    return np.column_stack([rec["r_m"], rec["y_m"], rec["v_m"]])


def test_two_emulators_interleaved_equal_their_single_runs(emu_lib):
    """Two emulated boards (firmware + rig + HAL state each), different controllers, cam scales
    and noise seeds, stepped in interleaved chunks in one process: each gives bit for bit the
    trace it gives alone, and both run on the one loaded library (no private copies)."""
    cases = ((2, 1.0, 0), (0, 0.5, 1))
    alone = []
    for c in cases:
        alone.append(_track(_emulator(emu_lib, *c), TICKS))
    a, b = (_emulator(emu_lib, *c) for c in cases)
    assert a.lib is b.lib and a.emu != b.emu
    parts = ([], [])
    for k0 in range(0, TICKS, CHUNK):
        m = min(CHUNK, TICKS - k0)
        parts[0].append(_track(a, m))
        parts[1].append(_track(b, m))
        if k0 % (4 * CHUNK) == 0:
            a.read_tx()                       # the link runs on each, interleaved too
            b.read_tx()
    for got, want in zip(parts, alone):
        assert np.array_equal(np.concatenate(got), want)
    # the two runs are not the same run: different controllers, scales and seeds
    assert not np.array_equal(alone[0], alone[1])
    assert np.abs(alone[0][:, 2]).max() > 1e-5 and np.abs(alone[1][:, 2]).max() > 1e-5
    assert a.sig.controller == 2 and b.sig.controller == 0


def test_two_host_firmwares_interleaved_tick_by_tick(model, tmp_path):
    """The host build: two HostFirmware instances on one library, stepped alternately tick by
    tick on different inputs and commands, equal their single runs (all eight signals)."""
    lib = fw.build_host_library(model, tmp_path / "host", "host", {"fade_ticks": 1})
    k = np.arange(600)
    inputs = [((np.round(2000 * np.sin(2 * np.pi * k / 200))).astype(np.int64) + k % 7, (k * 64) % 12800),
              ((np.round(900 * np.cos(2 * np.pi * k / 200))).astype(np.int64) - k % 5, (k * 64) % 12800)]
    cmds = [pr.encode_set_controller(1, 2) + pr.encode_set_plugins(2, True, True),
            pr.encode_set_controller(1, 1) + pr.encode_set_plugins(2, True, False)]

    def fresh(i):
        h = fw.HostFirmware(lib)
        h.command(cmds[i])
        return h
    alone = [fresh(i).run(*inputs[i]) for i in range(2)]
    hs = [fresh(0), fresh(1)]
    assert hs[0].lib is hs[1].lib
    got = [{c: [] for c in fw.SIM_COLUMNS} for _ in range(2)]
    for j in range(k.size):
        for i in (0, 1):
            h = hs[i]
            h.set_inputs(int(inputs[i][0][j]), int(inputs[i][1][j]))
            h.step()
            s = h.signals()
            for c in fw.SIM_COLUMNS:
                got[i][c].append(s[f"{c}_m"])
    for i in (0, 1):
        for c in fw.SIM_COLUMNS:
            assert np.array_equal(np.array(got[i][c]), alone[i][c]), (i, c)
    assert not np.array_equal(alone[0]["v3m"], alone[1]["v3m"])


# --- overrun on the Cortex-M (QEMU mps2-an386) ---------------------------------------------------
def _qemu_missing():
    from sim.boards import pil
    return pil.missing_tools()


@pytest.mark.skipif(_qemu_missing() is not None, reason=f"QEMU: {_qemu_missing()}")
def test_overrun_fires_on_a_long_tick_and_not_in_normal_running(model):
    """SysTick cannot preempt its own handler, so a re-entry guard never sees an overrun; the glue
    reads SysTick's pending bit (ICSR.PENDSTSET) as the handler ends.  In QEMU, 40 ticks from the
    2 kHz SysTick interrupt: none overruns; with tick 15 made longer than a period (it waits for
    SysTick to wrap once more) the handler sees it, and OVERRUN latches at the next tick."""
    from sim.boards import pil
    normal = pil.overrun_run(model, ticks=40, long_tick=0)
    assert normal["ticks"] == 40
    assert normal["overruns"] == 0 and normal["first_tick"] == 0
    assert normal["faults"] & pr.FAULT_BITS["OVERRUN"] == 0
    late = pil.overrun_run(model, ticks=40, long_tick=15)
    assert late["ticks"] == 40
    assert late["overruns"] == 1 and late["first_tick"] == 15     # that one tick, and only it
    assert late["faults"] & pr.FAULT_BITS["OVERRUN"]

"""The handover-phase map (issue 30): one switch request moved over the cycle, on the board of
`emulate --serve` (sim.boards.realtime's build: the same library, rig and link), each run exact and
judged against a run that keeps the incoming controller with the same noise (rig seed, scale
commands at the same ticks), over the 10 revolutions after the switch completes."""
from __future__ import annotations

import numpy as np

from generator.core import wire as pr

N = 200
CONTROLLERS = ("A", "B", "C", "D", "E", "F")
SETTLE = 40 * N                 # the outgoing (and the kept run) settled this long before a request


def board(suite, seed: int = 0, config: dict | None = None):
    """A fresh emulated board + rig, as RealtimeEmulator._build makes it (config: firmware keys on top)."""
    from sim.boards import emulator as em
    from sim.boards.realtime import RealtimeEmulator
    rt = RealtimeEmulator(suite, controllers=list(CONTROLLERS), port=None, seed=seed)
    if not config:
        return rt._build()
    table = em._cam_table(rt.cam_profile_m, rt.rpm)
    model = em.firmware_model(rt.suite, table, rt.controllers)
    cfg = em.realtime_config(rt.rig_params.values["encoder_resolution"], table.size, rt.scale)
    cfg["init_decimation"] = rt.decimation
    cfg.update(config)
    return em.Emulator(em.build_library(model, cfg), rt.rig_params, seed=seed, n_per_rev=table.size)


def run(emu, cmds: dict, n_ticks: int, chunk: int = 200) -> dict:
    """cmds {tick: frame} given before that tick, a ping every chunk (the link watchdog); the
    per-tick err (float32 telemetry) and controller of ticks 0 .. n_ticks - 1."""
    from supervisor.decode import BulkDecoder, records_array
    out = bytearray()
    todo = sorted(cmds)
    k, seq = 0, 0
    while k < n_ticks:
        while todo and todo[0] <= k:
            emu.command(cmds[todo.pop(0)])
        seq = (seq + 1) & 0x7F
        emu.command(pr.encode_ping(seq, seq))
        n = min(chunk, n_ticks - k, (todo[0] - k) if todo else n_ticks)
        emu.run(n)
        k += n
        out += emu.read_tx()
    out += emu.read_tx(flush=True)
    recs = [records_array(f) for f in BulkDecoder().feed(bytes(out)) if f.name == "telemetry" and f.records]
    rec = np.concatenate(recs)
    assert rec.size >= n_ticks, "the board's link dropped samples"
    rec = rec[:n_ticks]
    return {"err": np.abs(rec["err_m"].astype(float)), "controller": rec["controller"].astype(int),
            "faults": rec["faults"], "e": rec["err_m"].astype(float), "u_rc": rec["u_rc_m"].astype(float)}


def phase_map(suite, scale: float, outgoing: str, incoming: str, auto: bool, phases, seed: int = 0,
              config: dict | None = None) -> list[dict]:
    """One run per request phase (table index of the request tick): the request at SETTLE + phase,
    the outgoing selected before tick 0; the kept run selects the incoming there instead."""
    names = list(CONTROLLERS)
    base = {0: pr.encode_set_controller(0xF0, names.index(outgoing))}
    if scale != 1.0:
        base[1] = pr.encode_set_cam_scale(0xF1, scale)
    from generator.codegen.render import DEFAULT_CONFIG
    warmup = (config or {}).get("switch_warmup_ticks", DEFAULT_CONFIG["switch_warmup_ticks"])
    n_ticks = SETTLE + max(phases) + warmup + N + 10 * N + N
    kept_cmds = dict(base)
    kept_cmds[0] = pr.encode_set_controller(0xF0, names.index(incoming))
    kept = run(board(suite, seed, config), kept_cmds, n_ticks)
    assert not kept["faults"].any()
    out = []
    for p in phases:
        cmds = dict(base)
        cmds[SETTLE + p] = (pr.encode_auto_select(0xF2) if auto
                            else pr.encode_set_controller(0xF2, names.index(incoming)))
        r = run(board(suite, seed, config), cmds, n_ticks)
        ctl = r["controller"]
        sw = np.flatnonzero(np.diff(ctl[SETTLE:])) + SETTLE + 1
        assert sw.size == 1 and names[ctl[sw[0]]] == incoming, (p, [(j, names[ctl[j]]) for j in sw])
        j = int(sw[0])
        win = slice(j, j + 10 * N)
        per = kept["err"][win].reshape(10, N).max(axis=1)
        out.append({"request": p, "handover": j % N, "after_request": j - SETTLE - p,
                    "transient": float(r["err"][win].max()), "kept": float(kept["err"][win].max()),
                    "spread": float(per.std()), "faults": int(np.count_nonzero(r["faults"]))})
    return out

"""The scale ramp of issue 17 on the emulator (test_firmware_auto_ramp, test_firmware_auto_ramp_rigs):
the board, the ramp run, the scale bands and the two criteria (see test_firmware_auto_ramp)."""
import numpy as np

from generator.core import wire as pr
from generator.core.cam import CamReference

SETTLE_REVS = 50              # at scale 0.1 before the ramp
RAMP_S = 60.0
S_LO, S_HI = 0.1, 1.0
CMD_TICKS = 20                # a set_cam_scale every 10 ms
BAND = 0.1
TRANSIENT_REVS = 10


_BOARDS: dict = {}          # per test process: the library and model of each measurement seed


def board_for(measurement_seed: int, default_suite_file, tmp_dir) -> tuple:
    """(library, model, rig params, cam) for the suite designed from the default rig's swept sines
    of one measurement seed (seed 0: the session's default suite), its selection table from the
    validation on the rig with that seed, as `hydracam measure / design / validate` make them."""
    if measurement_seed in _BOARDS:
        return _BOARDS[measurement_seed]
    from generator.core.suitefile import load_suite, write_suite
    from generator.design.suite import build_suite
    from sim.boards import emulator as em
    from sim.measure import measure_rig
    from sim.rigparams import load_rig
    from sim.experiments.validate_suite import validate_suite
    params = load_rig()
    if measurement_seed == 0:
        path = default_suite_file
    else:
        frf = measure_rig(params, (0.5, 1, 2, 3, 4, 5), seed=measurement_seed, show_progress=False)
        path = tmp_dir / f"suite-m{measurement_seed}.json"
        write_suite(build_suite(frf, seed=measurement_seed, log=lambda m: None), path)
    suite = load_suite(path)
    res = validate_suite(path, list(suite["controllers"]), None, measurement_seed, 2, show_progress=False)
    validation = {"suite_hash": suite["content_hash"], "controllers": res}
    cam = CamReference()
    model = em.firmware_model(suite, np.asarray(cam.samples), validation=validation)
    cfg = em.realtime_config(params.values["encoder_resolution"], cam.n, S_LO)
    _BOARDS[measurement_seed] = (em.build_library(model, cfg), model, params, cam)
    return _BOARDS[measurement_seed]


RAMP_RATE = (S_HI - S_LO) / (RAMP_S / 2)     # 0.03 /s


def run_ramp(board, first_command: bytes, seed: int = 0) -> dict:
    """The ramp on a fresh emulated board + rig (noise seed `seed`); per-tick error, controller per chunk.

    The board makes the ramp itself: set_scale_rate(0.03 /s) with set_cam_scale(1.0) after the
    settling revolutions, set_cam_scale(0.1) at the top, as an operator's "ramp to" does.  The
    reference is sent in chunks of CMD_TICKS at the scale the board shows before each chunk, and
    the link read after each: the chunks that carry a command or its ACK (the first two, each
    command's and the one after it) one by one from here, the runs of chunks between them in one
    C call each (Emulator.track_cam: the same calls in the same order, without Python per chunk)."""
    from sim.boards import emulator as em
    lib, model, params, cam = board
    emu = em.Emulator(lib, params, seed=seed, n_per_rev=cam.n)
    emu.command(first_command)
    n_rev = cam.n
    dt = emu.dt
    total = SETTLE_REVS * n_rev + int(round(RAMP_S / dt))
    commands = {SETTLE_REVS * n_rev // CMD_TICKS: pr.encode_set_scale_rate(1, RAMP_RATE) + pr.encode_set_cam_scale(2, S_HI),
                (SETTLE_REVS * n_rev + int(round(RAMP_S / 2 / dt))) // CMD_TICKS: pr.encode_set_cam_scale(3, S_LO)}
    table = np.asarray(cam.samples, float)
    n_chunks = total // CMD_TICKS
    e = np.empty(total)
    scale = np.empty(n_chunks)
    ctl = np.empty(n_chunks, int)
    acks = []
    by_hand = sorted({0, 1} | set(commands) | {j + 1 for j in commands})
    j = 0
    while j < n_chunks:
        k0 = j * CMD_TICKS
        if j not in by_hand:
            stop = next((b for b in by_hand if b > j), n_chunks)
            out = emu.track_cam(stop - j, CMD_TICKS, table, k0)
            done = out["chunks"]
            e[k0:k0 + done * CMD_TICKS] = out["e_m"]
            scale[j:j + done], ctl[j:j + done] = out["scale"], out["controller"]
            assert out["reason"] == 0, f"run ended in chunk {j + done} (tick {(j + done) * CMD_TICKS}): reason {out['reason']}"
            assert done == stop - j, (f"fault {em.fault_name(int(out['faults'][-1]))} by tick {(j + done + 1) * CMD_TICKS} "
                                      f"(scale {emu.sig.cam_scale:.3f}, controller {emu.sig.controller})")
            j = stop
            continue
        if j in commands:
            emu.command(commands[j])
        s_now = emu.sig.cam_scale
        r_next = s_now * table[(k0 + 1 + np.arange(CMD_TICKS)) % n_rev]
        rec = emu.track(r_next)
        assert rec["ticks"] == CMD_TICKS, f"run ended at tick {k0 + rec['ticks']}: reason {rec['reason']}"
        e[k0:k0 + CMD_TICKS] = rec["r_m"] - rec["y_m"]
        sig = emu.sig
        scale[j], ctl[j] = sig.cam_scale, sig.controller
        assert sig.faults == 0, (f"fault {em.fault_name(sig.faults)} by tick {k0 + CMD_TICKS} (scale "
                                 f"{sig.cam_scale:.3f}, controller {sig.controller})")
        tx = emu.read_tx()
        acks += [f.values for f in pr.FrameDecoder().feed(tx) if f.name == "ack"]
        j += 1
    assert len(acks) == 4, acks
    assert acks and all(a["result"] == pr.RESULT["ACCEPTED"] for a in acks), acks
    ramp = e[SETTLE_REVS * n_rev:]
    n_ramp = ramp.size // n_rev
    per = ramp[:n_ramp * n_rev].reshape(n_ramp, n_rev)
    per_chunk = n_rev // CMD_TICKS
    sc = scale[SETTLE_REVS * per_chunk:][:n_ramp * per_chunk].reshape(n_ramp, per_chunk).mean(axis=1)
    cc = ctl[SETTLE_REVS * per_chunk:][:n_ramp * per_chunk].reshape(n_ramp, per_chunk)
    return {"rms": np.sqrt(np.mean(per ** 2, axis=1)), "max": np.max(np.abs(per), axis=1),
            "scale": sc, "ctl_end": cc[:, -1], "ctl": cc}


def ramp_runs(board, seed: int) -> tuple:
    """(names, runs, model): the ramp in auto and with each controller fixed, on one board and
    rig noise seed."""
    lib, model, params, cam = board
    names = [c["name"] for c in model["controllers"]]
    out = {"auto": run_ramp(board, pr.encode_auto_select(200), seed)}
    for i, name in enumerate(names):
        out[name] = run_ramp(board, pr.encode_set_controller(200, i), seed)
    return names, out, model


def bands(scale: np.ndarray):
    """(label, mask) per 0.1-wide scale band, rising and falling half of the ramp apart."""
    n = scale.size
    up = np.arange(n) < n // 2
    edges = np.round(np.arange(S_LO, S_HI + 1e-9, BAND), 3)
    out = []
    for direction, half in (("rising", up), ("falling", ~up)):
        seq = list(zip(edges[:-1], edges[1:]))
        for lo, hi in (seq if direction == "rising" else seq[::-1]):
            m = half & (scale >= lo) & ((scale < hi) | ((hi >= S_HI) & (scale <= hi + 1e-6)))
            if m.any():
                out.append((f"{direction} {lo:.1f}-{hi:.1f}", m))
    return out


def check_auto_within_best_fixed(runs):
    """In every band the auto RMS is at most 1.2 x the best fixed controller's; auto used more than one
    controller and ended where it started."""
    names, out, model = runs
    auto = out["auto"]
    sel = model["selection"]
    print(f"\nselection table: {', '.join(r['name'] for r in sel['table'])}"
          + (f"; not eligible: {', '.join(x['name'] + ' (' + x['why'] + ')' for x in sel['excluded'])}"
             if sel["excluded"] else ""))
    print("| scale band | revs | auto RMS (um) | auto used | best fixed RMS (um) | best fixed | auto / best |")
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    failures = []
    for label, m in bands(auto["scale"]):
        fixed = {n: float(out[n]["rms"][m].mean()) for n in names}
        best = min(fixed, key=fixed.get)
        a = float(auto["rms"][m].mean())
        used = sorted({names[c] for c in auto["ctl"][m].ravel()})
        ratio = a / fixed[best]
        worst = max(worst, ratio)
        print(f"| {label} | {int(m.sum())} | {a * 1e6:.2f} | {','.join(used)} | {fixed[best] * 1e6:.2f} | {best} | {ratio:.3f} |")
        if ratio > 1.2:
            failures.append((label, ratio))
    print(f"worst auto / best fixed: {worst:.3f}")
    assert not failures, failures
    # the ramp made auto use more than one controller, and it ended where it started
    assert len(set(auto["ctl_end"])) > 1 and auto["ctl_end"][0] == auto["ctl_end"][-1]


def check_switch_transients(runs):
    """After every automatic switch the largest error over the next 10 revolutions is within the
    incoming controller's own largest error over them (plus its revolution-to-revolution spread)."""
    names, out, _ = runs
    auto = out["auto"]
    c = auto["ctl_end"]
    switches = [j for j in range(1, c.size) if c[j] != c[j - 1]]
    assert switches, "no automatic switch on the ramp"
    # each switch completes once per boundary crossing: no chatter
    assert len(switches) <= 2 * (len(names) - 1)
    for j in switches:
        incoming = names[c[j]]
        win = slice(j, min(j + TRANSIENT_REVS, c.size))
        transient = auto["max"][win].max()
        steady_per_rev = out[incoming]["max"][win]
        steady, spread = steady_per_rev.max(), steady_per_rev.std()
        print(f"\nswitch to {incoming} in revolution {j} (scale {auto['scale'][j]:.3f}): transient "
              f"{transient * 1e6:.1f} um, {incoming} fixed {steady * 1e6:.1f} um (spread {spread * 1e6:.1f} um)")
        assert transient <= steady + spread

"""Electronic cam tracking on the rig: run to steady state, record five cycles, paper metrics."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.core.metrics import PAPER_CYCLES, tracking_metrics

from generator.reference.controllers import BASELINE

from sim.experiments.closedloop import LoopRecord, run_loop
from generator.reference.blocks import ReferenceController
from sim.rig import Rig
from sim.steady import settle_and_record


@dataclass
class TrackingResult:
    metrics: dict            # Table III figures (um), or empty when the loop went unstable
    cycles_run: int
    record: LoopRecord
    n_per_cycle: int
    settle_cycles: int = 0
    steady: bool | None = None     # steady state reached (None: fixed settling time)
    saturation: dict | None = None  # share of samples with the rig saturated (sim.verdicts)
    long: dict | None = None       # means over the long record (generator.core.metrics_long), if asked
    recorded_cycles: int = PAPER_CYCLES

    @property
    def unstable(self) -> bool:
        return self.record.unstable

    def last_cycles_error_m(self, n_cycles: int = PAPER_CYCLES) -> np.ndarray:
        """The first n_cycles recorded cycles (the paper's; the last ones without a long record)."""
        start = self.record.error_m.size - self.recorded_cycles * self.n_per_cycle
        return self.record.error_m[start:start + n_cycles * self.n_per_cycle]


def track(rig: Rig, controller: ReferenceController, reference_cycle_m: np.ndarray,
          settle_cycles: int | None = None, n_cycles: int = PAPER_CYCLES,
          long_cycles: int = 0, predicted: tuple | None = None) -> TrackingResult:
    """Track a periodic reference (one cycle given) until steady state (sim.steady; or for
    settle_cycles cycles when given), then record n_cycles cycles: the paper's protocol.  With
    long_cycles, the recording goes on to that many cycles; the paper's figures stay those of the
    first n_cycles, and `long` holds the means over all (generator.core.metrics_long).  predicted:
(RMS, cycle) of the error eq. (21) predicts (sim.steady.settle_and_record's excess-error verdict)."""
    n = int(reference_cycle_m.size)
    cycle = np.asarray(reference_cycle_m, float)
    p = controller.preview
    controller.reset()
    parts: list[LoopRecord] = []
    state = {"k": 0, "enc": 0.0}

    def run(k_cycles: int):
        m = k_cycles * n
        ref = cycle[(state["k"] + np.arange(m + p)) % n]
        rec = run_loop(rig, controller, ref, encoder0_m=state["enc"], check_growth=False, k0=state["k"])
        parts.append(rec)
        state["k"] += rec.position_m.size
        state["enc"] = rec.encoder_next_m
        return rec.error_m, rec.reason if rec.unstable else ""

    n_rec = max(n_cycles, int(long_cycles))
    st = settle_and_record(run, n, settle_cycles, n_rec, dt=rig.dt, predicted=predicted)
    rec = LoopRecord(np.concatenate([r.reference_m for r in parts]),
                     np.concatenate([r.position_m for r in parts]),
                     np.concatenate([r.command_m for r in parts]), bool(st.reason), st.reason,
                     state["enc"])
    sat = rig.saturation()
    from sim.verdicts import is_failed
    if rec.unstable and not is_failed(st.reason):     # a failed run is complete: its figures are kept
        return TrackingResult({}, rec.reference_m.size // n, rec, n, st.settle_cycles, st.steady, sat)
    recorded = rec.error_m[-n_rec * n:]
    res = TrackingResult(tracking_metrics(recorded[:n_cycles * n], n, n_cycles),
                         st.settle_cycles + n_rec, rec, n, st.settle_cycles, st.steady, sat)
    res.recorded_cycles = n_rec
    if long_cycles:
        from generator.core.metrics_long import long_metrics
        res.long = long_metrics(recorded, n)
    return res




@dataclass(frozen=True)
class TrackingCase:
    """One Table III run: everything that determines its numbers (same case, same numbers)."""

    controller: str
    scale: float
    plugins: tuple = ("fb", "rc", "ff")
    seed: int = 0
    rpm: float = 600.0
    settle_cycles: int | None = None     # None: until steady state (sim.steady)
    long_cycles: int = 0                 # record this many cycles for the long means (0: five only)

    def label(self) -> str:
        return f"{self.controller} x{self.scale:g} {'+'.join(self.plugins)}"


def case_prediction(suite: dict, case: TrackingCase, reference_cycle_m) -> tuple:
    """(RMS m, one cycle m) of the error the model predicts for this case: the RMS with the
    feedforward's share of the model error W_r (sim.verdicts.predicted_error_rms), the cycle of
    eq. (21) alone (predicted_error_cycle)."""
    from sim.verdicts import predicted_error_cycle, predicted_error_rms
    entry = suite["controllers"][case.controller]
    e = predicted_error_cycle(entry, reference_cycle_m, case.plugins)
    return predicted_error_rms(entry, reference_cycle_m, case.plugins), e


def run_case(suite: dict, case: TrackingCase, rig_params=None, cam_profile_m=None) -> dict:
    """Track the cam with one suite entry on a fresh rig (Python reference loop).

    Returns {"metrics": Table III dict or {}, "unstable": bool, "reason": str}.  The controller
    "RC0" is the paper's pure repetitive baseline (see baseline_controller)."""
    from generator.core.cam import CamReference

    from generator.reference.controllers import baseline_controller, reference_controller

    from sim.steady import error_size
    from sim.verdicts import is_failed

    ref = CamReference(cam_profile_m, rpm=case.rpm, scale=case.scale)
    predicted = None
    if case.controller == BASELINE:
        ctrl = baseline_controller(suite, ref.n)
    else:
        ctrl = reference_controller(suite["controllers"][case.controller], case.plugins, ref.n)
        predicted = case_prediction(suite, case, ref.samples)
    res = track(Rig(rig_params, seed=case.seed), ctrl, ref.samples, settle_cycles=case.settle_cycles,
                long_cycles=case.long_cycles, predicted=predicted)
    out = {"metrics": res.metrics, "unstable": res.unstable, "reason": res.record.reason,
           "failed": is_failed(res.record.reason),
           "error_m": res.last_cycles_error_m() if not res.unstable else None,
           "settle_cycles": res.settle_cycles, "steady": res.steady, "saturation": res.saturation,
           "size": error_size(res.record.error_m, ref.n),
           "predicted_rms_um": None if predicted is None else predicted[0] * 1e6}
    if case.long_cycles:
        out["long"] = res.long
    return out


# --- any master motion: the Python twin of sim.boards.emulator.MasterRun --------------------------------
class PyMasterRun:
    """The Python reference loop with the master following `master`, doing what the generated
    firmware does tick by tick: the reference from the cam table by master counts (linear between
    points, hc_ctrl.c cam_at), the preview extrapolated at the master's last advance, and the
    repetitive memory's period from the master-lag block (generator.reference.blocks.MasterLag).
    The table, counts per revolution and period bounds are the emulator's (sim.boards.emulator
    .master_library and generator.codegen.render.master_block), so the two engines run the same
    experiment; run_revs(k) as MasterRun.run_revs."""

    def __init__(self, suite: dict, case, master, rig_params=None, cam_profile_m=None):
        from generator.codegen.render import DEFAULT_CONFIG, LAG_DEADBAND_TICKS, master_block
        from generator.codegen.fwmodel import relearn_gain, speed_range
        from generator.core.cam import fourier_resample, synth_cam
        from generator.core.master import ticks_per_rev
        from generator.reference.blocks import MasterLag, RepetitiveController
        from generator.reference.controllers import plugin_designs, reference_controller
        from generator.core.timebase import TICK_S
        from generator.reference.relearn import RelearnSchedule, SpeedTerm
        from generator.design.plugins import plugins_for_n

        from sim.boards.emulator import DENSE_TABLE_N, MASTER_COUNTS_PER_TICK
        self.master = master
        lo, hi = speed_range(suite)
        mb = master_block({"master": {"rpm_min": lo, "rpm_max": hi, "interp": 4}})
        base = synth_cam(200) if cam_profile_m is None else np.asarray(cam_profile_m, float)
        self.table = fourier_resample(base, DENSE_TABLE_N)
        self.cpr = MASTER_COUNTS_PER_TICK * self.table.size
        n_int = int(round(ticks_per_rev(master.rpm0)))
        entry = suite["controllers"][case.controller]
        self.ctrl = reference_controller(entry, case.plugins, n_int)
        if self.ctrl.rc is not None:
            rc_des, _ = plugin_designs(entry, n_int)
            self.ctrl.rc = RepetitiveController(rc_des, n_max=mb["lag_max"], interp=mb["interp"])
        self.lag = MasterLag(self.cpr, mb["lag_min"], mb["lag_max"], n_int, LAG_DEADBAND_TICKS, mb["settle"])
        self.relearn = None
        if self.ctrl.rc is not None:                  # the firmware's learning-gain schedule
            rc_json = plugins_for_n(entry, n_int)["rc"]
            self.relearn = RelearnSchedule(relearn_gain(rc_json) / float(rc_json["k_r"]),
                                           DEFAULT_CONFIG["relearn_revs"], DEFAULT_CONFIG["relearn_speed_rel"],
                                           self.cpr)
            if DEFAULT_CONFIG["rc_speed"]:                # the speed-derivative memory m1
                self.ctrl.rc1 = RepetitiveController(rc_des, n_max=mb["lag_max"], interp=mb["interp"])
                quad = bool(DEFAULT_CONFIG["rc_speed_quad"])
                self.ctrl.speed = SpeedTerm(min(1.0, TICK_S / float(DEFAULT_CONFIG["rc_speed_tau_s"])),
                                            DEFAULT_CONFIG["rc_speed_rho"], self.relearn.beta,
                                            DEFAULT_CONFIG["rc_speed_dmin"],
                                            min(1.0, TICK_S / float(DEFAULT_CONFIG["rc_speed_tau_q_s"])) if quad else None,
                                            DEFAULT_CONFIG["rc_speed_qmin"])
                if quad:
                    self.ctrl.rc2 = RepetitiveController(rc_des, n_max=mb["lag_max"], interp=mb["interp"])
        self.scale = float(case.scale)
        self.rig = Rig(rig_params, seed=case.seed)
        self.m = n_int
        self.k = 0
        self.revs_done = 0
        self.enc = 0.0
        self.prev_count = None
        self.err: list[np.ndarray] = []
        self.rev_k: list[np.ndarray] = []

    def _cam_at(self, ph: int) -> float:
        n, cpr = self.table.size, self.cpr
        i = ph // cpr
        f = ph - i * cpr
        t0 = self.table[i]
        if f == 0:
            return float(t0)
        tm, t1, t2 = self.table[(i - 1) % n], self.table[(i + 1) % n], self.table[(i + 2) % n]
        x = f * (1.0 / cpr)                 # Catmull-Rom, as hc_ctrl.c cam_at
        c1 = 0.5 * (t1 - tm)
        c2 = tm - 2.5 * t0 + 2.0 * t1 - 0.5 * t2
        c3 = 0.5 * (t2 - tm) + 1.5 * (t0 - t1)
        return float(t0 + x * (c1 + x * (c2 + x * c3)))

    def run_ticks(self, n: int) -> tuple[np.ndarray, str]:
        from generator.core.timebase import TICK_S
        counts = self.master.counts(self.k, n, self.cpr)
        rev = self.master.rev((self.k + np.arange(n)) * TICK_S)
        e = np.zeros(n)
        p = self.ctrl.preview
        nt, period = self.table.size, self.table.size * self.cpr
        for j in range(n):
            c = int(counts[j])
            d = 0 if self.prev_count is None else (c - self.prev_count) % self.cpr
            dph = self.cpr if self.k == 0 else d * nt
            self.prev_count = c
            lag = self.lag.step(c)
            if self.lag.recentred and self.ctrl.speed is not None and self.ctrl.speed.ref > 0.0:
                self.ctrl.speed.ref = lag          # the period re-centred: the same speed (hc_ctrl.c master_lag)
            if self.ctrl.rc is not None:
                self.ctrl.rc.set_lag(lag)
                self.ctrl.rc.learn_gain = self.relearn.step(d, lag, self.lag.valid)
                if self.ctrl.rc1 is not None:
                    if self.relearn.speed_started:
                        self.ctrl.rc1.reset()
                        if self.ctrl.rc2 is not None:
                            self.ctrl.rc2.reset()
                    self.ctrl.speed.step(lag, self.lag.valid, self.relearn.left > 0)
                    self.ctrl.rc1.set_lag(lag)
                    if self.ctrl.rc2 is not None:
                        self.ctrl.rc2.set_lag(lag)
            ph = c * nt
            prev = np.empty(p + 1)
            for i in range(p + 1):
                prev[i] = self.scale * self._cam_at(ph)
                ph = (ph + dph) % period
            e[j] = prev[0] - self.enc
            u = self.ctrl.step(prev, self.enc)
            self.enc = self.rig.step(u).encoder_m
            self.k += 1
            if not np.isfinite(self.enc) or abs(e[j]) > 0.02 or self.rig.stop_hits:
                self.err.append(e[:j + 1])
                self.rev_k.append(rev[:j + 1])
                return e[:j + 1], f"diverged at t = {(self.k - 1) * TICK_S:.3f} s"
        self.err.append(e)
        self.rev_k.append(rev)
        return e, ""

    def run_revs(self, k_revs: int) -> tuple[np.ndarray, str]:
        from sim.boards.emulator import run_to_revolution
        return run_to_revolution(self, k_revs)


def run_master_case(suite: dict, case, master, rig_params=None, cam_profile_m=None) -> dict:
    """sim.boards.emulator.run_master_case_c on the Python reference loop (PyMasterRun)."""
    from generator.core.metrics import tracking_metrics
    run = PyMasterRun(suite, case, master, rig_params, cam_profile_m)
    n_rec = max(PAPER_CYCLES, int(getattr(case, "long_cycles", 0)))
    st = settle_and_record(run.run_revs, run.m, case.settle_cycles, n_rec)
    if st.reason:
        return {"metrics": {}, "unstable": True, "reason": st.reason, "settle_cycles": st.settle_cycles}
    first = st.error_m[-n_rec * run.m:][:PAPER_CYCLES * run.m]
    return {"metrics": tracking_metrics(first, run.m, PAPER_CYCLES), "unstable": False, "reason": "",
            "settle_cycles": st.settle_cycles, "steady": st.steady, "error_m": first, "engine": "python"}

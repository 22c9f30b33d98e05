"""A small hand-made suite for the firmware tests (no H-infinity synthesis needed).

Plant: the brief's P(s) = K0 / ((s + 300)(s^2 + 2 0.5 w0 s + w0^2)), w0 = 2 pi 300, with K0 chosen
for unit DC gain (the analog loop makes v_3m -> x_am about 1 m/m), ZOH at 0.5 ms.  Controllers:
PI with a first-order roll-off, and for "F" an extra lead-lag section (two biquads), each checked
to stabilise the plant (closed-loop spectral radius < 1).  Plug-ins come from
generator.design.plugins.design_plugins, exactly what the suite pipeline will store.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import cont2discrete, tf2sos

from generator.design import plugins
from generator.core.cam import synth_cam

DT = 0.0005
W0 = 2 * np.pi * 300
P_NUM_S = [300.0 * W0 ** 2]
P_DEN_S = np.polymul([1, 300.0], [1, 2 * 0.5 * W0, W0 ** 2])
# W_r(s): 5 % at low frequency, rising to about 80 % at 1 kHz
WR_NUM = [0.8 / (2 * np.pi * 400), 0.05]
WR_DEN = [1.0 / (2 * np.pi * 4000), 1.0]

GAINS = {            # kp, ki [1/s], roll-off pole (z), lead-lag (zero, pole) in z or None
    "A": (0.35, 250.0, 0.3, None),
    "C": (0.45, 320.0, 0.3, None),
    "F": (0.55, 400.0, 0.3, (0.6, 0.3)),
}


def plant_z():
    num, den, _ = cont2discrete((P_NUM_S, P_DEN_S), DT, method="zoh")
    return np.trim_zeros(np.ravel(num), "f"), np.ravel(den)


def controller_z(name: str):
    kp, ki, roll, lead = GAINS[name]
    # PI: kp + ki T z / (z - 1) = ((kp + ki T) z - kp) / (z - 1); roll-off (1 - roll) z / (z - roll)
    num = np.polymul([kp + ki * DT, -kp], [1 - roll, 0.0])
    den = np.polymul([1.0, -1.0], [1.0, -roll])
    if lead is not None:
        zl, pl = lead
        num = np.polymul(num, np.array([1.0, -zl]) * (1 - pl) / (1 - zl))
        den = np.polymul(den, [1.0, -pl])
    return num, den


def controller_record(name: str) -> dict:
    pn, pd = plant_z()
    kn, kd = controller_z(name)
    tn, td = plugins.closed_loop(pn, pd, kn, kd)
    rho = float(np.max(np.abs(np.roots(td))))
    assert rho < 0.995, f"controller {name} does not stabilise the test plant (rho {rho})"
    sos = tf2sos(kn, kd)
    des = plugins.design_plugins(pn, pd, kn, kd, WR_NUM, WR_DEN, DT, 200)
    return {"kfb_z": {"num": list(map(float, kn)), "den": list(map(float, kd)), "dt": DT},
            "kfb_sos": sos.tolist(), "plugins": des.to_json(),
            "nominal_plant": {"discrete": {"num": list(map(float, pn)), "den": list(map(float, pd)), "dt": DT}},
            "wr": {"num": WR_NUM, "den": WR_DEN}, "closed_loop_spectral_radius": rho}


def make_suite(names=("A", "C", "F")) -> dict:
    from generator.core.suitefile import SCHEMA, content_hash
    filler = {"range_amplitudes_mm": [0.5], "break_frequency_rad_s": 1.0, "rp_peak": 0.9, "uncertainty": {},
              "order_full": 3, "order_kept": 3, "regularisation": 0.0, "condition_11": [], "stable": True}
    doc = {"schema": SCHEMA, "sample_time_s": DT,
           "controllers": {n: {**filler, **controller_record(n)} for n in names}}
    doc["content_hash"] = content_hash(doc)
    return doc


def cam_table() -> np.ndarray:
    return synth_cam(200)


def make_model(names=("A", "C", "F")) -> dict:
    from generator.codegen.fwmodel import build_firmware_model
    suite = make_suite(names)
    return build_firmware_model(suite, list(names), cam_table(), suite_hash=suite["content_hash"])


# --- Python mirror of what the firmware computes ------------------------------------------------
MASTER_CPR = 12800
M_PER_COUNT = 0.6e-6


def reference_controller(model_ctrl, suite_ctrl: dict, u_limit_m: float = 0.02):
    """sim.experiments.closedloop.ReferenceController built from the same suite record the C was made from."""
    from generator.reference.blocks import RepetitiveController
    from generator.design.repetitive import RepetitiveDesign
    from generator.design.zpetc import ZpetcDesign
    from generator.reference.blocks import ZpetcFeedforward
    from generator.reference.blocks import ReferenceController, SosFilter
    rc, ff = suite_ctrl["plugins"]["rc"], suite_ctrl["plugins"]["ff"]
    arr = lambda k, d: np.asarray(d[k], float)
    rdes = RepetitiveDesign(rc["n"], rc["d"], arr("b_cl", rc), arr("a_cl", rc), arr("q_taps", rc), rc["k_r"],
                            arr("m_taps", rc), rc["m_lead"], float(np.sum(np.abs(rc["b_cl"])) ** 2), arr("b_plus", rc))
    fdes = ZpetcDesign(ff["d"], arr("a", ff), arr("b", ff), arr("b_a", ff), arr("b_u", ff), arr("num", ff),
                       ff["preview"])
    return ReferenceController(SosFilter(suite_ctrl["kfb_sos"]), RepetitiveController(rdes),
                               ZpetcFeedforward(fdes, 0.0), u_limit_m)


class CamPreview:
    """The firmware's reference: table by master angle, linear interpolation, preview along the
    master's last advance (same integer phase arithmetic and operation order as hc_ctrl.c)."""

    def __init__(self, table, scale: float = 1.0, cpr: int = MASTER_CPR):
        self.t = np.asarray(table, float)
        self.n, self.cpr, self.scale = self.t.size, cpr, scale
        self.inv = 1.0 / cpr
        self.prev = None

    def _at(self, ph: int) -> float:
        i = ph // self.cpr
        f = ph - i * self.cpr
        i1 = 0 if i + 1 == self.n else i + 1
        t0 = self.t[i]
        return t0 + f * self.inv * (self.t[i1] - t0)

    def __call__(self, master: int, p: int) -> np.ndarray:
        master %= self.cpr
        d = 0 if self.prev is None else (master - self.prev + self.cpr) % self.cpr
        self.prev_was_none = self.prev is None
        self.prev = master
        ph, period = master * self.n, self.n * self.cpr
        dph = self.cpr if self.prev_was_none else d * self.n          # first tick: one point a tick
        out = np.empty(p + 1)
        for j in range(p + 1):
            out[j] = self.scale * self._at(ph)
            ph += dph
            if ph >= period:
                ph -= period
        return out


class LinearPlant:
    """ZOH plant as a state-space recursion; y quantised to encoder counts.

    mismatch=True: the "true" plant differs from the nominal one the controllers were designed
    for (gain x1.15, an extra 600 Hz lag), so the feedforward is imperfect and the feedback and
    repetitive controller carry real signal, as on the rig."""

    def __init__(self, mismatch: bool = False):
        from scipy.signal import cont2discrete, tf2ss
        if mismatch:
            wl = 2 * np.pi * 600
            num, den, _ = cont2discrete((np.polymul(P_NUM_S, [1.15 * wl]), np.polymul(P_DEN_S, [1, wl])),
                                        DT, method="zoh")
            num, den = np.trim_zeros(np.ravel(num), "f"), np.ravel(den)
        else:
            num, den = plant_z()
        self.A, self.B, self.C, self.D = tf2ss(num, den)
        self.x = np.zeros(self.A.shape[0])

    def counts(self) -> int:
        return int(np.round(float(self.C[0] @ self.x) / M_PER_COUNT))

    def step(self, u: float) -> None:
        self.x = self.A @ self.x + self.B[:, 0] * u


def master_counts(n: int, counts_per_tick: int = 64) -> np.ndarray:
    return (np.arange(n, dtype=np.int64) * counts_per_tick % MASTER_CPR).astype(np.uint32)


def python_closed_loop(ctrl, table, n: int, scale: float = 1.0):
    """Close the Python reference around LinearPlant; returns (enc counts, master counts, v3m)."""
    plant, cam = LinearPlant(), CamPreview(table, scale)
    mas = master_counts(n)
    enc = np.zeros(n, np.int64)
    v = np.zeros(n)
    for k in range(n):
        enc[k] = plant.counts()
        v[k] = ctrl.step(cam(int(mas[k]), ctrl.preview), enc[k] * M_PER_COUNT)
        plant.step(v[k])
    return enc, mas, v


# --- the C build, closed around the linear plant -------------------------------------------------
import functools  # noqa: E402
from pathlib import Path  # noqa: E402


@functools.lru_cache(maxsize=None)
def host_library(target: str = "host", config: tuple = ()) -> Path:
    """The hand-made model's host library, from the artefact store (built once for every test
    process); HostFirmware copies the .so, so instances are independent."""
    from generator.codegen.toolchain import stored_host_library
    return stored_host_library(make_model(), target, dict(config))


def c_closed_loop(fw, n: int, events=None, mismatch: bool = True, extra: dict | None = None):
    """Run the C firmware against LinearPlant for n ticks; events {tick: frame bytes} are sent
    just before that tick.  Returns dict of arrays (v, e, r, offset, controller, status, ...; extra
    {key: signal field} records more of the tick's signals) and the tx bytes under "tx"."""
    plant = LinearPlant(mismatch)
    mas = master_counts(n)
    extra = extra or {}
    rec = {k: np.zeros(n) for k in ("v", "e", "r", "y", "offset", "u_rc", "u_ff", "controller", "status", "state",
                                    "scale", *extra)}
    tx = bytearray()
    for k in range(n):
        if events and k in events:
            fw.command(events[k])
        fw.set_inputs(plant.counts(), int(mas[k]))
        v = fw.step()
        plant.step(v)
        s = fw._sig
        rec["v"][k], rec["e"][k], rec["r"][k], rec["y"][k] = v, s.e_m, s.r_m, s.y_m
        rec["offset"][k], rec["u_rc"][k], rec["u_ff"][k] = s.offset_m, s.u_rc_m, s.u_ff_m
        rec["controller"][k], rec["status"][k], rec["state"][k] = s.controller, s.status, s.state
        rec["scale"][k] = s.cam_scale
        for key, field in extra.items():
            rec[key][k] = getattr(s, field)
        if k % 64 == 63:
            tx += fw.read_tx()
    tx += fw.read_tx(flush=True)
    rec["tx"] = bytes(tx)
    return rec


def changes(x) -> list[int]:
    """The first value of a recorded signal, then each value it changes to."""
    x = np.asarray(x)
    return [int(x[0])] + [int(b) for a, b in zip(x[:-1], x[1:]) if a != b]


# --- float32 error bound of the generated controller ---------------------------------------------
EPS32 = 2.0 ** -24          # unit roundoff of binary32, round to nearest


def _l1(h) -> float:
    return float(np.sum(np.abs(h)))


def _delta(n: int) -> np.ndarray:
    return np.r_[1.0, np.zeros(n - 1)]


def _cascade(sos, x_seq, z0=(0.0, 0.0), maxima: dict | None = None) -> np.ndarray:
    """DF2T cascade (as SosFilter) with the first stage's state preset to z0; optionally records
    per-stage maxima of |input|, |output|, |d1|, |d2|."""
    sos = np.atleast_2d(np.asarray(sos, float))
    ns = sos.shape[0]
    z = np.zeros((ns, 2))
    z[0] = z0
    mx = np.zeros((4, ns))
    out = np.empty(len(x_seq))
    for k, x in enumerate(x_seq):
        for s_ in range(ns):
            b0, b1, b2, _, a1, a2 = sos[s_]
            y = b0 * x + z[s_, 0]
            z[s_, 0] = b1 * x - a1 * y + z[s_, 1]
            z[s_, 1] = b2 * x - a2 * y
            if maxima is not None:
                mx[:, s_] = np.maximum(mx[:, s_], np.abs([x, y, z[s_, 0], z[s_, 1]]))
            x = y
        out[k] = x
    if maxima is not None:
        maxima.update(x=mx[0], y=mx[1], d1=mx[2], d2=mx[3])
    return out


def float32_bound(suite_ctrl: dict, sig: dict, mem_max: float, n: int) -> dict:
    """Worst-case |v_3m(float32) - v_3m(double)| over an n-tick open-loop replay.

    Each float32 operation returns x (1 + d), |d| <= eps = 2^-24, and each coefficient is itself
    rounded once; a sum of m products then errs by at most (m + 1) eps sum |c_i x_i| (Higham's
    gamma_m plus the coefficient).  The controller is linear (no saturation in the replay), so
    every such error is an input injected at a known point, reaching v_3m through a known impulse
    response h; summed over the run, its effect is at most E max_k * ||h[0:n]||_1.  Injection points:
      e    : reference interpolation and scaling (6 roundings of r), y = counts * m, r - y
      mem  : the repetitive memory store s = Q-sum + e  (reaches v via K_rep and K_fb:
             ||h|| <= ||h_e|| + ||h_fb||)
      x    : the repetitive output sum M*Q and e + u_rc
      d1, d2, y of every biquad: the DF2T state updates (through the rest of the cascade)
      w    : the ZPETC numerator sum and the B^a recursion (through 1/B^a)
      v    : u_fb + u_ff.
    Signal maxima come from the double-precision run (sig) and the Python memory (mem_max).
    """
    eps = EPS32
    rc, ff = suite_ctrl["plugins"]["rc"], suite_ctrl["plugins"]["ff"]
    sos = np.asarray(suite_ctrl["kfb_sos"], float)
    g = np.convolve(rc["m_taps"], rc["q_taps"])
    q = np.asarray(rc["q_taps"])
    num, ba = np.asarray(ff["num"]), np.asarray(ff["b_a"])
    rmax, ymax, emax = (float(np.max(np.abs(sig[k]))) for k in ("r", "y", "e"))
    xmax = float(np.max(np.abs(sig["e"] + sig["u_rc"])))
    uffmax, vmax = float(np.max(np.abs(sig["u_ff"]))), float(np.max(np.abs(sig["v3m"])))

    h_fb = _cascade(sos, _delta(n))
    # e -> v: K_fb (1 + K_rep) (repetitive memory included): run the Python blocks on an impulse
    ref = reference_controller(None, suite_ctrl)
    ref.ff = None
    h_e = np.array([ref.step(np.array([1.0 if k == 0 else 0.0]), 0.0) for k in range(n)])
    terms = {"e": eps * (6 * rmax + 2 * ymax + emax) * _l1(h_e),
             "mem": eps * ((q.size + 1) * np.sum(np.abs(q)) + 1) * mem_max * (_l1(h_e) + _l1(h_fb)),
             "x": eps * ((g.size + 1) * np.sum(np.abs(g)) * mem_max + 2 * xmax) * _l1(h_fb)}
    mx = {}
    _cascade(sos, sig["e"] + sig["u_rc"], maxima=mx)       # per-stage maxima of x, y, d1, d2
    stage_terms = 0.0
    nst = sos.shape[0]
    for s_ in range(nst):
        b, a = sos[s_, 0:3], sos[s_, 4:6]
        xin, yout, d1m, d2m = mx["x"][s_], mx["y"][s_], mx["d1"][s_], mx["d2"][s_]
        h_out = _cascade(sos[s_ + 1:], _delta(n)) if s_ + 1 < nst else _delta(n)
        h_d1 = _cascade(sos[s_:], np.zeros(n), z0=(1.0, 0.0))
        h_d2 = _cascade(sos[s_:], np.zeros(n), z0=(0.0, 1.0))
        stage_terms += eps * (4 * (abs(b[1]) * xin + abs(a[0]) * yout + d2m) * _l1(h_d1)
                              + 3 * (abs(b[2]) * xin + abs(a[1]) * yout) * _l1(h_d2)
                              + 3 * (abs(b[0]) * xin + d1m) * _l1(h_out))
    terms["biquads"] = stage_terms
    h_ba = np.zeros(n)                                         # 1 / B^a(z^-1) impulse response
    for k in range(n):
        acc = (1.0 if k == 0 else 0.0) - sum(ba[j] * h_ba[k - j] for j in range(1, ba.size) if k - j >= 0)
        h_ba[k] = acc / ba[0]
    terms["w"] = eps * ((num.size + 1) * np.sum(np.abs(num)) * rmax
                        + (ba.size + 2) * np.sum(np.abs(ba)) * uffmax) * _l1(h_ba)
    terms["v"] = 2 * eps * vmax
    terms["total"] = float(sum(terms.values()))
    return terms


def assert_switch_transients(sw, stay: dict, switches, n: int, where: str = "") -> None:
    """The switching rule (README "Bumpless transfer"), one check for every engine that runs it.

    `sw`: |e| of the run that switches; `stay[name]`: |e| of a run that keeps `name` (same seed,
    same noise); `switches`: (label, tick, incoming name).  Over the 10 revolutions of `n` ticks
    after each switch, the transient (max |e|) stays within the incoming controller's own max over
    the same revolutions plus its revolution-to-revolution spread."""
    for label, t, incoming in switches:
        win = slice(t, t + 10 * n)
        per_rev = stay[incoming][win].reshape(10, n).max(axis=1)
        transient, steady, spread = sw[win].max(), stay[incoming][win].max(), per_rev.std()
        print(f"\n{label}{where}: transient {transient * 1e6:.1f} um; {incoming} steady {steady * 1e6:.1f} um "
              f"(per-revolution max spread {spread * 1e6:.1f} um)")
        assert transient <= steady + spread, f"{label}{where}: transient {transient * 1e6:.1f} um"

"""Build the Python reference controller of one suite entry: K_fb plus the chosen plug-ins."""
from __future__ import annotations

import numpy as np

from generator.design import plugins as plugin_design
from generator.design.zpoly import desc_to_asc
from .blocks import RepetitiveController
from generator.design.repetitive import RepetitiveDesign
from generator.design.zpetc import ZpetcDesign
from .blocks import ZpetcFeedforward

from .blocks import ReferenceController, SosFilter

PLUGIN_NAMES = ("fb", "rc", "ff")
BASELINE = "RC0"          # controller name of the pure repetitive baseline (not a suite entry)


def parse_plugins(text: str) -> tuple[str, ...]:
    from generator.core.errors import InputError

    names = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [n for n in names if n not in PLUGIN_NAMES]
    if bad or "fb" not in names:
        raise InputError(f"--plugins: expected a list from {','.join(PLUGIN_NAMES)} including fb, found {text!r}")
    return names


def plugin_designs(entry: dict, n_per_rev: int):
    """The entry's plug-in designs for N samples a revolution (generator.design.plugins.plugins_for_n:
    stored when made for this N, else designed afresh), as the blocks take them."""
    j = plugin_design.plugins_for_n(entry, n_per_rev)
    return _rc_from_json(j["rc"]), _ff_from_json(j["ff"])


def _rc_from_json(j: dict) -> RepetitiveDesign:
    return RepetitiveDesign(int(j["n"]), int(j["d"]), np.array(j["b_cl"]), np.array(j["a_cl"]),
                            np.array(j["q_taps"]), float(j["k_r"]), np.array(j["m_taps"]),
                            int(j["m_lead"]), float(j["b_norm"]), np.array(j["b_plus"]))


def _ff_from_json(j: dict) -> ZpetcDesign:
    return ZpetcDesign(int(j["d"]), np.array(j["a"]), np.array(j["b"]), np.array(j["b_a"]),
                       np.array(j["b_u"]), np.array(j["num"]), int(j["preview"]))


def reference_controller(entry: dict, plugins=("fb", "rc", "ff"), n_per_rev: int = 200,
                         u_limit_m: float = 0.02) -> ReferenceController:
    rc_des, ff_des = plugin_designs(entry, n_per_rev) if len(plugins) > 1 else (None, None)
    return ReferenceController(
        SosFilter(entry["kfb_sos"]),
        rc=RepetitiveController(rc_des) if "rc" in plugins else None,
        ff=ZpetcFeedforward(ff_des) if "ff" in plugins else None,
        u_limit_m=u_limit_m)


class BaselineController:
    """The paper's first experiment (Tsao and Tomizuka): a repetitive controller alone, designed
    on the stabilised open-loop plant of range A (the analog loop is the only feedback).

    v_3m = r + u_rc with u_rc = K_rep e, K_rep of eq. (17) with T_o = P_o,A; its Q is chosen by
    the same robust-stability rule as the plug-ins, with the open-loop uncertainty M_A itself as
    the bound (the 'closed loop' is the plant)."""

    def __init__(self, entry_a: dict, n_per_rev: int = 200, u_limit_m: float = 0.02):
        pz = entry_a["nominal_plant"]["discrete"]
        unc = entry_a["uncertainty"]
        dt = entry_a["kfb_z"]["dt"]
        d, b, a = desc_to_asc(pz["num"], pz["den"])
        omega = np.linspace(0.0, np.pi, plugin_design.N_GRID)
        m = plugin_design.open_loop_bound(omega, entry_a["wr"]["num"], entry_a["wr"]["den"], dt,
                                          unc["freqs_hz"], unc["m_fit"])
        des, self.q_name, _, _ = plugin_design.choose_robust_q(b, a, d, n_per_rev, 1.0, omega, m, dt)
        self.rc = RepetitiveController(des)
        self.u_limit_m = u_limit_m
        self.preview = 0
        self.saturated = False

    def reset(self) -> None:
        self.rc.reset()
        self.saturated = False

    def step(self, r_preview: np.ndarray, y: float) -> float:
        r = float(r_preview[0])
        u = r + self.rc.step(0.0 if self.saturated else r - y)
        self.saturated = abs(u) > self.u_limit_m
        return float(np.clip(u, -self.u_limit_m, self.u_limit_m))


def baseline_controller(suite: dict, n_per_rev: int = 200) -> BaselineController:
    if "A" not in suite["controllers"]:
        from generator.core.errors import InputError
        raise InputError("the pure repetitive baseline needs controller A in the suite")
    return BaselineController(suite["controllers"]["A"], n_per_rev)

"""Plug-in design for one controller of the suite: repetitive (eqs. 16-18) and ZPETC (19-20).

Inputs are what the suite holds: K_fb(z) and the nominal ZOH plant P_o(z) (descending powers of
z), and the uncertainty weight W_r(s).  The repetitive controller is designed on the nominal closed
loop T_o = P_o K_fb / (1 + P_o K_fb); Q is the mildest zero-phase low-pass with
|Q| < 1 / M_cl (condition 18), M_cl the closed-loop bound that W_r implies.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import repetitive, zpetc

N_GRID = 2048


def _desc_to_asc(num, den):
    """Descending-z (num, den) of a proper TF -> (d, B(z^-1), A(z^-1)) ascending in z^-1."""
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    num = np.trim_zeros(num, "f")
    if num.size > den.size:
        raise ValueError("transfer function must be proper")
    pad = np.r_[np.zeros(den.size - num.size), num]
    nz = np.flatnonzero(np.abs(pad) > 1e-14 * np.max(np.abs(pad)))
    d = int(nz[0])
    b = np.trim_zeros(pad[d:], "b")
    return d, b / den[0], den / den[0]


def closed_loop(p_num, p_den, k_num, k_den):
    """T_o = P K / (1 + P K) as descending-z (num, den)."""
    n = np.polymul(p_num, k_num)
    d = np.polyadd(np.polymul(p_den, k_den), n)
    return n, d


def freq_response_z(num, den, omega):
    z = np.exp(1j * np.asarray(omega))
    return np.polyval(num, z) / np.polyval(den, z)


@dataclass(frozen=True)
class PluginDesign:
    rc: repetitive.RepetitiveDesign
    q_name: str
    q_margin: float
    ff: zpetc.ZpetcDesign
    m_cl_peak: float

    def to_json(self) -> dict:
        return {
            "rc": {"n": self.rc.n, "d": self.rc.d, "k_r": self.rc.k_r,
                   "q_taps": self.rc.q_taps.tolist(), "q_name": self.q_name, "q_margin": self.q_margin,
                   "m_taps": self.rc.m_taps.tolist(), "m_lead": self.rc.m_lead,
                   "b_cl": self.rc.b_cl.tolist(), "a_cl": self.rc.a_cl.tolist(),
                   "m_cl_peak": self.m_cl_peak},
            "ff": {"d": self.ff.d, "num": self.ff.num.tolist(), "preview": self.ff.preview,
                   "b_a": self.ff.b_a.tolist(), "b_u": self.ff.b_u.tolist(),
                   "a": self.ff.a.tolist(), "b": self.ff.b.tolist()},
        }


def design_plugins(p_num, p_den, k_num, k_den, wr_num, wr_den, dt: float, n_per_rev: int,
                   k_r: float = 1.0) -> PluginDesign:
    """Repetitive and feedforward plug-ins for one feedback design."""
    t_num, t_den = closed_loop(p_num, p_den, k_num, k_den)
    if np.any(np.abs(np.roots(t_den)) >= 1.0):
        raise ValueError("K_fb does not stabilise the nominal plant: no plug-in can be designed")
    d, b_cl, a_cl = _desc_to_asc(t_num, t_den)
    omega = np.linspace(0.0, np.pi, N_GRID)
    t_o = freq_response_z(t_num, t_den, omega)
    s_o = 1.0 - t_o
    w_r = np.abs(np.polyval(wr_num, 1j * omega / dt) / np.polyval(wr_den, 1j * omega / dt))
    m_cl = repetitive.closed_loop_bound(w_r, s_o, t_o)
    q = repetitive.choose_q(omega, m_cl)
    rc = repetitive.design(b_cl, a_cl, d, n_per_rev, q_taps=q.taps, k_r=k_r)
    ff = zpetc.from_discrete_tf(p_num, p_den)
    return PluginDesign(rc, q.name, q.margin, ff, float(np.max(m_cl[np.isfinite(m_cl)])))


def s_nom_response(design: PluginDesign, p_num, p_den, k_num, k_den, omega, use_rc=True, use_ff=True):
    """Eq. (21) on a grid: the nominal error transfer of every plug-in combination."""
    t_num, t_den = closed_loop(p_num, p_den, k_num, k_den)
    s_o = 1.0 - freq_response_z(t_num, t_den, omega)
    po_kff = design.ff.tracking_response(omega) if use_ff else None
    if not use_rc:
        return s_o * (1 - (po_kff if po_kff is not None else 0))
    return repetitive.s_nom(omega, design.rc, s_o=s_o, po_kff=po_kff)

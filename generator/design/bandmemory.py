"""A band's repetitive memory checked against the band's own corner sweeps (issue 25).

A band's F is designed from the sweep at the band's centre: its feedback keeps the one-condition
bandwidth, and its repetitive Q is chosen robustly stable against each plant that sweep measured
(plugins.choose_robust_q).  The rigs the band serves reach its edges, where the hydraulic mode
sits up to +-5 % away.  Measured (docs/robust.md "Margin on the principal criterion"): on the
stiff edge of band t36-44-m950 (36.1 C, 9.21 kg) F at 1/10 scale limit-cycles at 188 Hz with
the memory at k_r 0.5 and is stable without it or at k_r 0.25, whatever the noise draw.  The
engineer has the sweeps that show it: the band's stiffest and softest corners, measured for A.

`recheck` redesigns the plug-ins of a controller designed from the centre sweep with Q and k_r
chosen against the centre's plants *and* the corners' (the same rule, more measured plants): the
feedback, its 1/tau and the feedforward are unchanged; Q or k_r falls only where a corner needs it.
"""
from __future__ import annotations

import numpy as np

from generator.core.errors import InputError
from generator.core.frf import FrfSet

from . import fitting, plugins
from .ranges import RANGES
from .suite import PLUGIN_N, plant_deviations


def recheck(entry: dict, name: str, centre: FrfSet, corners: list[FrfSet]) -> dict:
    """The controller record with its plug-ins chosen against centre's and corners' plants."""
    amps = RANGES[name]
    w = 2 * np.pi * np.asarray(centre.freqs_hz, float)
    lv = entry["nominal_plant"]["lvdt_output"]
    p_fit = fitting.freq_response(lv["num"], lv["den"], w)
    rows = [plant_deviations(centre, centre.select(amps), p_fit)]
    for c in corners:
        if c.freqs_hz.shape != centre.freqs_hz.shape or not np.allclose(c.freqs_hz, centre.freqs_hz):
            raise InputError(f"{c.source}: memory_frf must share the band's frequency grid")
        rows.append(plant_deviations(c, c.select(amps), p_fit))
    pz, k, wr = entry["nominal_plant"]["discrete"], entry["kfb_z"], entry["wr"]
    unc = entry.get("uncertainty") or {}
    des = plugins.design_plugins(pz["num"], pz["den"], k["num"], k["den"], wr["num"], wr["den"], k["dt"],
                                 PLUGIN_N, m_freqs_hz=centre.freqs_hz, m_values=unc.get("m_fit"),
                                 deltas=np.vstack(rows))
    return {**entry, "plugins": des.to_json()}

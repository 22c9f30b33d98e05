"""Before a run: can the rig deliver what the cam asks at this master speed?

A hydraulics engineer checks a motion profile against the actuator's load locus: at every point
of the cam the piston must produce the force m a + B v + F_c sgn(v) (load pressure
P_L = F / A, at most P_s - P_t) and pass the flow A |v|, which the valve, fully open, delivers
only as Q_max = C_d w x_max sqrt((P_s - P_t - P_L sgn(v)) / rho) (two metering edges in series,
the load pressure taken from the drop when it opposes the motion; Merritt ch. 5, Moog's valve
sizing procedure).  x_max is the smaller of the spool's stroke limit and the opening the
amplifier's current limit commands.  A cam that needs more than the rig has is run anyway (the
user may want to see it), with a warning naming the worst point; sim.verdicts then reports how
much of the run the rig spent saturated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CamDemand:
    force_share: float        # max |P_L| / (P_s - P_t)
    flow_share: float         # max A |v| / Q_max(P_L)
    force_at_deg: float       # master angle of the worst force point
    flow_at_deg: float        # master angle of the worst flow point
    max_speed_m_s: float
    max_accel_m_s2: float

    def warnings(self, what: str = "cam") -> list[str]:
        out = []
        if self.force_share > 1.0:
            out.append(f"warning: {what} needs {self.force_share:.0%} of the rig's force (load pressure "
                       f"beyond supply) at {self.force_at_deg:.0f} deg ({self.max_accel_m_s2:.0f} m/s^2 peak)")
        if self.flow_share > 1.0:
            need = ("more flow than the valve passes against that load" if math.isinf(self.flow_share)
                    else f"{self.flow_share:.0%} of the valve's flow at that load")
            out.append(f"warning: {what} needs {need} at {self.flow_at_deg:.0f} deg "
                       f"({self.max_speed_m_s:.2f} m/s peak)")
        return out


def valve_opening_max(params) -> float:
    """Largest spool opening (m): the stroke limit, or what the current limit commands."""
    v = params.values
    return min(v["valve_x_spool_max"], v["amplifier_i_max"] * v["valve_k_torque"] / v["valve_k_feedback"])


def cam_demand(samples_m, rpm: float, params) -> CamDemand:
    """Force and flow the periodic reference samples_m (one revolution, metres, at rpm) ask of the
    rig described by params (sim.rigparams.RigParams), as shares of what it can deliver."""
    v = params.values
    x = np.asarray(samples_m, float)
    n = x.size
    w0 = 2 * math.pi * rpm / 60.0
    spec = np.fft.rfft(x)
    k = np.arange(spec.size)
    d1 = 1j * w0 * k * spec
    if n % 2 == 0:
        d1[-1] = 0.0
    vel = np.fft.irfft(d1, n)
    acc = np.fft.irfft(-(w0 * k) ** 2 * spec, n)
    area, mass = v["actuator_area"], v["actuator_mass"]
    span = v["hydraulics_p_supply"] - v["hydraulics_p_tank"]
    force = mass * acc + v["actuator_b_viscous"] * vel + v["actuator_f_coulomb"] * np.tanh(vel / v["actuator_v_smooth"])
    p_load = force / area
    force_share = np.abs(p_load) / span
    drop = np.maximum(span - p_load * np.sign(vel), 0.0)
    q_max = v["valve_c_d"] * v["valve_w_area"] * valve_opening_max(params) * np.sqrt(drop / v["hydraulics_rho"])
    q = area * np.abs(vel)
    flow_share = np.where(q_max > 0, q / np.where(q_max > 0, q_max, 1.0), np.where(q > 0, np.inf, 0.0))
    i_f, i_q = int(np.argmax(force_share)), int(np.argmax(flow_share))
    return CamDemand(float(force_share[i_f]), float(flow_share[i_q]), 360.0 * i_f / n, 360.0 * i_q / n,
                     float(np.abs(vel).max()), float(np.abs(acc).max()))


def cam_warnings(cam_profile_m, rpm: float, scale: float, params, what: str = "cam") -> list[str]:
    """The warnings for tracking cam_profile_m (None: the built-in lobe) at rpm and scale."""
    from generator.core.cam import CamReference

    from sim.rigparams import load_rig
    n = 120000.0 / rpm
    if abs(n - round(n)) < 1e-9:
        samples = CamReference(cam_profile_m, rpm=rpm, scale=scale).samples
    else:                                   # a revolution of no whole number of ticks: the dense table
        from generator.core.cam import fourier_resample, synth_cam
        base = synth_cam(200) if cam_profile_m is None else np.asarray(cam_profile_m, float)
        samples = fourier_resample(base, 2048) * scale
    return cam_demand(samples, rpm, params or load_rig()).warnings(f"{what} at {rpm:g} r/min, scale {scale:g}")


def _dense_samples(cam_profile_m, scale: float) -> np.ndarray:
    from generator.core.cam import fourier_resample, synth_cam
    base = synth_cam(200) if cam_profile_m is None else np.asarray(cam_profile_m, float)
    return fourier_resample(base, 2048) * scale


def capacity_rpm(cam_profile_m, scale: float, params, hi_rpm: float = 1.0e4) -> float:
    """The highest master speed (r/min) at which the rig delivers the cam (None: the built-in lobe)
    at this scale: force and flow shares at most 1.  Both grow with speed (acceleration with its
    square, velocity with it), so the speed is found by bisection to 0.1 r/min; hi_rpm if the rig
    carries the cam even there."""
    from sim.rigparams import load_rig
    params = params or load_rig()
    samples = _dense_samples(cam_profile_m, scale)

    def fits(rpm: float) -> bool:
        d = cam_demand(samples, rpm, params)
        return d.force_share <= 1.0 and d.flow_share <= 1.0
    lo, hi = 0.0, float(hi_rpm)
    if fits(hi):
        return hi
    while hi - lo > 0.1:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def top_speed_warnings(cam_profile_m, scale: float, params, rpm_max: float, what: str = "cam") -> list[str]:
    """A warning when the rig cannot deliver the cam at the top of the declared speed range (the
    existing force and flow check, at that speed): a build serves the whole range."""
    cap = capacity_rpm(cam_profile_m, scale, params)
    if cap >= rpm_max:
        return []
    return [f"warning: {what} at scale {scale:g} exceeds the rig's force or flow above {cap:.0f} r/min, "
            f"below the declared top speed {rpm_max:g} r/min"]

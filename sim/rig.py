"""The simulated rig: a Python handle on the C model, one control period per step.

Inputs and outputs are those of the real rig: the analog loop set-point v_3m (m) in, the laser
encoder and LVDT readings out.  Internal states are exposed for tests and fault injection only.
"""
from __future__ import annotations

import numpy as np

from sim.native import rig_lib
from sim.rigparams import RigParams, load_rig


def c_rig_params(ffi, lib, params: RigParams):
    """The C model's parameter struct filled from a checked RigParams (one place for every
    library that links rig.c: the rig handle and the emulator)."""
    from generator.core.errors import InputError
    p = ffi.new("hc_rig_params *")
    fields = {name for name, _ in ffi.typeof("hc_rig_params").fields}
    missing = fields - set(params.values)
    if missing:
        raise RuntimeError(f"rig schema and C struct disagree: {sorted(missing)}")
    for name, value in params.values.items():
        setattr(p, name, value)
    code = lib.hc_rig_check(p)
    if code != 0:
        raise InputError(f"rig '{params.name}': parameters rejected by the C model (code {code})")
    return p


class Rig:
    """One rig instance with its own noise generator (seeded: same seed, same numbers)."""

    def __init__(self, params: RigParams | None = None, seed: int = 0):
        self.params = params or load_rig()
        self._ffi, self._lib = rig_lib()
        self._p = c_rig_params(self._ffi, self._lib, self.params)
        self._r = self._ffi.new("hc_rig *")
        self._out = self._ffi.new("hc_rig_out *")
        self.reset(seed)

    @property
    def dt(self) -> float:
        return self.params.dt

    def reset(self, seed: int = 0) -> None:
        """Back to the hydraulic equilibrium at null, with a fresh noise sequence."""
        self.seed = int(seed)
        self._lib.hc_rig_init(self._r, self._p, self.seed & 0xFFFFFFFFFFFFFFFF)

    @property
    def time(self) -> float:
        return float(self._r.t)

    @property
    def supply_scale(self) -> float:
        return float(self._r.supply_scale)

    @supply_scale.setter
    def supply_scale(self, value: float) -> None:
        """Fault injection: scale the supply pressure (1.0 = nominal)."""
        self._r.supply_scale = float(value)

    @property
    def stop_hits(self) -> int:
        """Integrator sub-steps spent beyond an end stop since reset."""
        return int(self._r.stop_hits)

    def saturation(self) -> dict:
        """Share of the control periods since reset with the rig saturated, per kind
        (sim.verdicts.saturation_shares)."""
        from sim.verdicts import saturation_shares
        return saturation_shares(self._r.sat)

    def step(self, v3m: float):
        """Advance one control period with v_3m held; returns the full output record."""
        self._lib.hc_rig_step(self._r, float(v3m), self._out)
        return self._out

    def state(self) -> np.ndarray:
        return np.array(self._ffi.unpack(self._r.x, len(self._r.x)))

    def sos_loop(self, sos_rows, z: np.ndarray, u_limit_m: float, ref_m: np.ndarray, y_m: float,
                 y_bound_m: float) -> tuple[np.ndarray, float, bool]:
        """The feedback-only closed loop in C for len(ref_m) periods (hc_rig_sos_loop, rig.h): e = r - y
        through the biquads `sos_rows` ({b0, b1, b2, a1, a2} per row; state z, 2 per row, updated in
        place), clipped to +-u_limit_m, into the rig.  Returns (e for the periods run, the last
        reading, stopped), stopped when a reading is not finite, beyond y_bound_m, or an end stop
        was hit; bit for bit the Python loop of sim.experiments.validate.sensitivity_sweep."""
        c = np.ascontiguousarray(sos_rows, dtype=np.float64)
        ref = np.ascontiguousarray(ref_m, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 5 or z.dtype != np.float64 or z.size != 2 * c.shape[0] \
                or not z.flags.c_contiguous:
            raise ValueError("sos_loop: rows of 5 coefficients and a contiguous float64 state of 2 per row")
        e = np.empty(ref.size)
        f = self._ffi
        y, stopped = f.new("double *", float(y_m)), f.new("int *")
        done = self._lib.hc_rig_sos_loop(self._r, f.cast("double *", f.from_buffer(c)), c.shape[0],
                                         f.cast("double *", f.from_buffer(z)), float(u_limit_m),
                                         f.cast("double *", f.from_buffer(ref)), ref.size, float(y_bound_m),
                                         y, f.cast("double *", f.from_buffer(e)), stopped)
        return e[:done], float(y[0]), bool(stopped[0])

    def run(self, v3m: np.ndarray) -> dict[str, np.ndarray]:
        """Run the set-point sequence (one value per control period) entirely in C."""
        u = np.ascontiguousarray(v3m, dtype=np.float64)
        n = u.size
        lvdt, enc, pos = (np.empty(n) for _ in range(3))
        ptr = self._ffi.cast("double *", self._ffi.from_buffer(u))
        self._lib.hc_rig_run(self._r, ptr, n,
                             self._ffi.cast("double *", self._ffi.from_buffer(lvdt)),
                             self._ffi.cast("double *", self._ffi.from_buffer(enc)),
                             self._ffi.cast("double *", self._ffi.from_buffer(pos)))
        return {"lvdt_m": lvdt, "encoder_m": enc, "position_m": pos}

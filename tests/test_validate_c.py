"""The validation's closed-loop sweep in C (Rig.sos_loop, hc_rig_sos_loop) is its Python loop bit
for bit: the same sensitivity at every frequency, the same verdict, at the same frequency when the
loop diverges part-way through the sweep (the rig and the controller's state carry over from one
frequency to the next).  Controllers: the hand-made PI + roll-off + lead-lag of
tests/testsupport/fw_fixtures.py on the default rig (no design needed); raised by 1.2 it is
stable at 0.15 mm in the first 27 frequencies and diverges at 2 mm after 15 of 40 (measured)."""
import numpy as np
import pytest
from scipy.signal import tf2sos

from sim.experiments.validate import sensitivity_sweep
from sim.rigparams import load_rig
from testsupport import fw_fixtures as fx

FREQS_HZ = np.geomspace(1.0, 500.0, 40)


def _sos(name: str, gain: float):
    num, den = fx.controller_z(name)
    return tf2sos(np.asarray(num) * gain, den)


@pytest.mark.parametrize("name, gain, amp_mm", [("A", 1.0, 0.15), ("F", 1.0, 2.0), ("F", 1.2, 2.0)],
                         ids=["A-stable", "F-stable", "F-diverges-part-way"])
def test_c_sweep_is_the_python_loop_bit_for_bit(name, gain, amp_mm):
    params = load_rig()
    sos = _sos(name, gain)
    f_py, s_py, bad_py = sensitivity_sweep(params, sos, amp_mm, FREQS_HZ, seed=1, engine="python")
    f_c, s_c, bad_c = sensitivity_sweep(params, sos, amp_mm, FREQS_HZ, seed=1, engine="c")
    assert bad_c == bad_py
    assert np.array_equal(f_c, f_py)
    assert np.array_equal(s_c, s_py, equal_nan=True)
    measured = int(np.isfinite(s_c).sum())
    if gain > 1.0:
        assert bad_c and 0 < measured < FREQS_HZ.size        # diverged part-way, as measured
    else:
        assert not bad_c and measured == FREQS_HZ.size


def test_bad_engine_and_state_are_refused():
    params = load_rig()
    with pytest.raises(ValueError, match="engine 'fortran'"):
        sensitivity_sweep(params, _sos("A", 1.0), 0.15, FREQS_HZ[:2], engine="fortran")
    from sim.rig import Rig
    with pytest.raises(ValueError, match="contiguous float64 state"):
        Rig(params).sos_loop(np.zeros((1, 5)), np.zeros(3), 0.02, np.zeros(4), 0.0, 0.02)

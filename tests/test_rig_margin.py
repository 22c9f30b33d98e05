"""sim.experiments.rig_margin: the gain factor at which a step goes unstable on the rig, per step amplitude."""
import numpy as np

from sim.experiments.rig_margin import format_margins, scaled_sos, step_gain_margin
from sim.rigparams import load_rig
from sim.experiments.validate import step_response


def test_scaled_sos_scales_the_gain_only():
    sos = np.array([[1.0, 0.5, 0.25, 1.0, -0.5, 0.1], [1.0, 0.2, 0.0, 1.0, 0.3, 0.0]])
    out = scaled_sos(sos, 2.0)
    assert np.array_equal(out[0, :3], [2.0, 1.0, 0.5]) and np.array_equal(out[0, 3:], sos[0, 3:])
    assert np.array_equal(out[1], sos[1]) and sos[0, 0] == 1.0        # the input is not changed


def test_margin_brackets_the_unstable_gain_on_the_rig(default_suite):
    """A's 1.5 mm step: stable as designed, unstable (a limit cycle) just above the margin found,
    stable just below it; A's loop has an upper gain margin of 1.2-2x on the default rig."""
    p = load_rig()
    sos = default_suite["controllers"]["A"]["kfb_sos"]
    m = step_gain_margin(p, sos, 1.5, rel_tol=0.02)
    assert m.gain is not None and 1.2 < m.gain < 2.0 and "limit cycle" in m.reason
    assert step_response(p, scaled_sos(sos, m.gain), 1.5).unstable
    assert not step_response(p, scaled_sos(sos, m.gain / 1.03), 1.5).unstable
    assert not step_response(p, sos, 1.5).unstable
    assert format_margins("A", [m]).startswith("A: 1.5 mm: ")


def test_a_controller_already_unstable_has_margin_one(default_suite):
    p = load_rig()
    sos = scaled_sos(default_suite["controllers"]["A"]["kfb_sos"], 2.5)
    m = step_gain_margin(p, sos, 0.5)
    assert m.gain == 1.0 and m.reason

"""Table I column 2 (sim.experiments.validate.allowable_amplitude): the contiguous passing range that holds
the designed range's smallest amplitude, so one marginal point below it does not empty the column."""
from sim.experiments.validate import SENSITIVITY_AMPLITUDES_MM, allowable_amplitude

AMPS = SENSITIVITY_AMPLITUDES_MM          # 0.15 ... 4 mm


def _passes(failing):
    return {a: a not in failing for a in AMPS}


def test_marginal_point_below_the_designed_range_is_ignored():
    assert allowable_amplitude(_passes({0.15, 2.5}), (0.5,)) == 2.0
    assert allowable_amplitude(_passes({0.15}), (0.5, 1.0, 2.0)) == 4.0


def test_the_run_from_the_bottom_is_the_old_rule():
    assert allowable_amplitude(_passes({0.7}), (0.15,)) == 0.5
    assert allowable_amplitude(_passes(set()), (0.15,)) == 4.0


def test_failing_at_the_designed_amplitude_takes_the_run_below_it():
    # the paper's A: designed at 0.5 mm, condition (11) met up to 0.4 mm
    assert allowable_amplitude(_passes({0.5, 0.7, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0}), (0.5,)) == 0.4
    assert allowable_amplitude(_passes(set(AMPS)), (0.5,)) is None
    assert allowable_amplitude(_passes(set(AMPS) - {2.0}), (0.5, 1, 2, 3, 4, 5)) is None


def test_above_the_designed_range_counts_while_it_passes():
    assert allowable_amplitude(_passes({2.5}), (0.5, 1, 2, 3, 4, 5)) == 2.0
    assert allowable_amplitude(_passes({1.0}), (0.5, 1.0, 2.0)) == 0.7

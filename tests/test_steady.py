"""The steady-state rule of Table III runs (sim.steady), on synthetic error signals."""
import numpy as np

from sim import steady

N = 10


def _runner(cycle_rms_of):
    """A fake loop whose cycle c has RMS error cycle_rms_of(c); counts the cycles it is asked for."""
    state = {"c": 0, "calls": []}

    def run(k):
        state["calls"].append(k)
        out = []
        for c in range(state["c"], state["c"] + k):
            out.append(np.full(N, cycle_rms_of(c)))      # constant samples: RMS = the value
        state["c"] += k
        return np.concatenate(out), ""
    return run, state


def test_cycle_rms_of_whole_cycles():
    e = np.r_[np.full(N, 2.0), np.full(N, -3.0), [9.0]]
    assert np.allclose(steady.cycle_rms(e, N), [2.0, 3.0])


def test_constant_error_is_steady_at_the_minimum():
    run, st = _runner(lambda c: 5e-6)
    res = steady.settle_and_record(run, N)
    assert res.steady and res.settle_cycles == steady.MIN_CYCLES
    assert st["calls"] == [steady.MIN_CYCLES, 5]
    assert res.error_m.size == (steady.MIN_CYCLES + 5) * N


def test_slow_convergence_waits_until_the_windows_agree():
    tau = 30.0                                     # cycles
    run, st = _runner(lambda c: 4e-6 + 100e-6 * np.exp(-c / tau))
    res = steady.settle_and_record(run, N)
    assert res.steady and steady.MIN_CYCLES < res.settle_cycles < steady.MAX_CYCLES
    r = steady.cycle_rms(res.error_m[:res.settle_cycles * N], N)
    last, before = r[-5:].mean(), r[-10:-5].mean()
    assert abs(last - before) <= max(steady.REL_TOL * before, steady.ABS_TOL_M)
    # one window earlier the rule was not met (it stops at the first window that meets it)
    r2 = r[:-5]
    assert abs(r2[-5:].mean() - r2[-10:-5].mean()) > max(steady.REL_TOL * r2[-10:-5].mean(), steady.ABS_TOL_M)


def test_growing_error_is_flagged_not_steady():
    run, _ = _runner(lambda c: 1e-6 * 1.05 ** c)
    res = steady.settle_and_record(run, N)
    assert res.steady is False and res.settle_cycles >= steady.MAX_CYCLES
    assert steady.growing_at_end(res.error_m)


def test_fixed_settling_and_failures():
    run, st = _runner(lambda c: 1e-6)
    res = steady.settle_and_record(run, N, fixed_cycles=7)
    assert res.steady is None and res.settle_cycles == 7 and st["calls"] == [7, 5]

    def failing(k):
        return np.zeros(3), "diverged at t = 0.001 s"
    res = steady.settle_and_record(failing, N)
    assert res.reason.startswith("diverged") and res.steady is False

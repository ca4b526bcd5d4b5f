"""The control path's transport delay: exact in plant steps, seeded jitter, order kept; the
same in lockstep over Zenoh as in the batch runner."""

import numpy as np
import pytest

from bridge.delay import DelayLine
from bridge.run_folder import read_trajectory
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.drivers.pair import run_pair


def test_no_delay_applies_at_once_and_a_delay_waits_whole_steps():
    line = DelayLine()
    line.push(0, 0.3)
    assert line.due(0) == 0.3 and line.due(1) is None
    line = DelayLine.of_seconds(0.05, 0.0, 1e-3)
    line.push(20, 0.1)
    line.push(40, 0.2)
    assert [line.due(k) for k in (69, 70, 89, 90)] == [None, 0.1, None, 0.2]


def test_jitter_is_bounded_seeded_and_never_reorders():
    def arrivals(seed):
        line = DelayLine(10, 30, seed)
        for k in range(0, 2000, 20):
            line.push(k, float(k))
        return [(k, u) for k in range(3000) if (u := line.due(k)) is not None]

    got = arrivals(1)
    assert got == arrivals(1) and got != arrivals(2)
    values = [u for _, u in got]
    assert values == sorted(values)  # a later control never lands first
    lags = [k - u for k, u in got]
    assert min(lags) >= 10 and max(lags) <= 10 + 30 + 20


@pytest.mark.parametrize("bad", [{"delay_s": -0.01}, {"jitter_s": float("nan")},
                                 {"delay_s": 100.0}])
def test_bad_delays_are_refused(bad):
    with pytest.raises(ValueError, match="must lie in"):
        DelayLine.of_seconds(bad.get("delay_s", 0.0), bad.get("jitter_s", 0.0), 1e-3)


def test_held_gives_what_arrived_last_and_before_that_the_initial_item():
    line = DelayLine(30)
    line.push(0, "a")
    line.push(20, "b")
    assert [line.held(k, "init") for k in (0, 29, 30, 49, 50, 90)] == [
        "init", "init", "a", "a", "b", "b"]


def test_lockstep_with_delays_equals_the_batch_run_with_them(tmp_path):
    extra = ["--delay", "0.06", "--delay-jitter", "0.01", "--meas-delay", "0.04",
             "--meas-delay-jitter", "0.02", "--delay-seed", "3"]
    assert run_pair("I-A", 3.0, tmp_path, mode="lockstep", extra_emulator=extra) == 0
    trajectory = read_trajectory(tmp_path)
    batch = simulate(builtin("I-A"), "pi+st", duration=3.0, delay_s=0.06, jitter_s=0.01,
                     delay_seed=3, meas_delay_s=0.04, meas_jitter_s=0.02)
    undelayed = simulate(builtin("I-A"), "pi+st", duration=3.0)
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    np.testing.assert_array_equal(trajectory.column("u"), batch.column("delta_m_se"))
    assert not np.array_equal(batch.column("p78_mw"), undelayed.column("p78_mw"))

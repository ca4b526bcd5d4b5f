"""The control path's transport delay: exact in plant steps, seeded jitter, order kept; seeded
loss on either path; the same in lockstep over Zenoh as in the batch runner."""

import math
from pathlib import Path

import numpy as np
import pytest

from bridge.delay import DelayLine
from bridge.run_folder import load_stats, read_trajectory
from controller.laws import guarded
from emulator.scenarios import builtin
from tools.cli import build_parser
from tools.drivers.batch import simulate
from tools.drivers.pair import run_pair

GAIN_LAW = f"{Path(__file__).parent.parent / 'examples' / 'gain_law.py'}:make"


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


# --- loss -----------------------------------------------------------------------------------

def test_loss_drops_its_share_of_the_items_seeded():
    def dropped(seed: int) -> list[int]:
        line = DelayLine(seed=seed, loss=0.01)
        return [k for k in range(100_000) if not line.push(k, k)]

    lost = dropped(1)
    n, p = 100_000, 0.01
    assert abs(len(lost) - n * p) <= 5 * math.sqrt(n * p * (1 - p))  # 5 sigma: 157 of 1000
    assert lost == dropped(1) and lost != dropped(2)
    line = DelayLine(seed=1, loss=0.01)
    arrived = sum(line.push(k, k) and line.due(k) == k for k in range(100_000))
    assert (arrived, line.dropped) == (n - len(lost), len(lost))


def test_loss_leaves_the_kept_items_jitter_as_it_was():
    def arrivals(loss: float) -> dict[int, int]:
        line = DelayLine(10, 15, 4, loss)  # jitter below the spacing: no item waits for one
        for k in range(0, 4000, 20):
            line.push(k, k)
        return {u: k for k in range(5000) if (u := line.due(k)) is not None}

    lossless, lossy = arrivals(0.0), arrivals(0.3)
    assert 0.6 * len(lossless) < len(lossy) < 0.8 * len(lossless)
    assert lossy == {u: lossless[u] for u in lossy}


def test_the_receiver_holds_what_it_had_when_an_item_is_lost():
    line = DelayLine(seed=1, loss=0.5)
    kept = [line.push(k, k) for k in range(20)]
    held = [line.held(k, -1) for k in range(20)]
    first = kept.index(True)
    assert held == [-1] * first + [max(j for j in range(first, k + 1) if kept[j])
                                   for k in range(first, 20)]
    assert line.dropped == kept.count(False) > 0


@pytest.mark.parametrize("loss", [-0.01, 1.0, float("nan")])
def test_a_loss_outside_0_to_1_is_refused(loss):
    with pytest.raises(ValueError, match=r"loss must lie in \[0, 1\)"):
        DelayLine.of_seconds(0.0, 0.0, 1e-3, loss=loss)


@pytest.mark.parametrize("command", [["emulator"], ["run"], ["simulate", "I-A"]])
@pytest.mark.parametrize("flag", ["--loss", "--meas-loss"])
@pytest.mark.parametrize("value", ["1", "-0.01", "5"])
def test_the_loss_flags_refuse_a_share_outside_0_to_1(command, flag, value, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args([*command, flag, value])
    assert f"{flag}: must lie in [0, 1)" in capsys.readouterr().err


def test_batch_with_control_loss_drops_its_share_and_repeats_itself():
    run = simulate(builtin("I-A"), "pi+st", duration=20.0, loss=0.01)
    samples = 1000  # 20 s of 20 ms samples
    dropped = run.summary["control_delay"]["dropped"]
    assert abs(dropped - 0.01 * samples) <= 4 * math.sqrt(samples * 0.01 * 0.99)
    assert dropped > 0 and run.summary["measurement_delay"]["dropped"] == 0
    again = simulate(builtin("I-A"), "pi+st", duration=20.0, loss=0.01)
    lossless = simulate(builtin("I-A"), "pi+st", duration=20.0)
    np.testing.assert_array_equal(run.data, again.data)
    assert not np.array_equal(run.column("p78_mw"), lossless.column("p78_mw"))
    assert lossless.summary["control_delay"] == {"delay_s": 0.0, "jitter_s": 0.0, "loss": 0.0,
                                                 "dropped": 0}


@pytest.mark.parametrize(("flag", "path", "seed"), [
    # seeds that lose a few within the run's 150 samples (3 controls; 4 measurements)
    ("--loss", "control_delay", 8), ("--meas-loss", "measurement_delay", 5)])
def test_lockstep_with_loss_equals_the_batch_run_with_it(tmp_path, flag, path, seed):
    """With a law that acts on each measurement (pi+st only probes in its first seconds:
    what it sends does not depend on them)."""
    extra = [flag, "0.01", "--delay-seed", str(seed)]
    assert run_pair("I-A", 3.0, tmp_path, mode="lockstep", extra_emulator=extra,
                    extra_controller=["--law", GAIN_LAW, "--law-param", "k=1.5"]) == 0
    trajectory = read_trajectory(tmp_path)
    shares = {"loss": 0.01} if flag == "--loss" else {"meas_loss": 0.01}
    batch = simulate(builtin("I-A"), "pi", duration=3.0, delay_seed=seed,
                     law=guarded(GAIN_LAW, {"k": 1.5}), **shares)
    lossless = simulate(builtin("I-A"), "pi", duration=3.0, law=guarded(GAIN_LAW, {"k": 1.5}))
    dropped = load_stats(tmp_path)["emulator"][path]["dropped"]
    assert dropped == batch.summary[path]["dropped"] >= 3
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    np.testing.assert_array_equal(trajectory.column("u"), batch.column("delta_m_se"))
    assert not np.array_equal(batch.column("delta_m_se"), lossless.column("delta_m_se"))

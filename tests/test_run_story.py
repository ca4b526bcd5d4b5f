"""What a run's add-on did (tools.analysis.run_story), against a known ring-down: the
damping of a synthetic P78 after each disturbance, the states and the commissioned mode."""

import math

import numpy as np
import pytest

from bridge.run_folder import Trajectory, trajectory_columns, write_trajectory
from emulator.scenarios import Event
from emulator.two_area import TwoAreaPlant
from tools.analysis.run_story import aftermath, folder_story

NAMES = TwoAreaPlant().measurement_names


def _ringdown(t: np.ndarray, start: float, freq: float, zeta: float) -> np.ndarray:
    """4 pu and a 0.5 pu swing from ``start``: the P78 column in pu."""
    w = 2 * math.pi * freq
    tau = np.clip(t - start, 0.0, None)
    swing = 0.5 * np.exp(-zeta * w / math.sqrt(1 - zeta**2) * tau) * np.sin(w * tau)
    return 4.0 + np.where(t >= start, swing, 0.0)


def _trajectory(t: np.ndarray, p78: np.ndarray) -> Trajectory:
    data = np.zeros((t.size, 2 + len(NAMES)))
    data[:, 0] = t
    data[:, 2 + NAMES.index("p78")] = p78
    return Trajectory(data, trajectory_columns(NAMES))


def test_each_disturbance_gets_the_mode_and_rms_of_what_followed():
    t = np.arange(0.0, 60.0, 1e-3)
    p78 = np.where(t < 30.0, _ringdown(t, 10.1, 0.50, 0.05), _ringdown(t, 30.0, 0.45, 0.15))
    fault = Event("fault", 10.0, 10.1, fault_type="3ph", bus=8)
    opening = Event("open", 30.0, math.inf, branches=("L7_12b", "L12_8b"))
    first, second = aftermath(_trajectory(t, p78), [opening, fault])  # any order
    assert first.what == "3ph fault at bus 8" and first.window_s == pytest.approx((10.6, 30.0))
    assert first.freq_hz == pytest.approx(0.50, abs=0.005)
    assert first.damping_ratio == pytest.approx(0.05, abs=0.005)
    assert second.what == "opening of L7_12b, L12_8b" and second.window_s[0] == 30.5
    assert second.damping_ratio == pytest.approx(0.15, abs=0.01)
    assert first.p78_rms_mw > second.p78_rms_mw > 0  # more damped, less oscillation


def test_a_disturbance_too_close_to_the_end_is_said_not_fitted():
    t = np.arange(0.0, 20.0, 1e-3)
    (late,) = aftermath(_trajectory(t, _ringdown(t, 17.0, 0.5, 0.05)),
                        [Event("fault", 17.0, 17.1, fault_type="slg", bus=7)])
    assert late.damping_ratio is None and "no mode fitted" in late.note


def test_the_story_of_a_folder_names_states_commissioning_and_the_fault(tmp_path):
    t = np.arange(0.0, 60.0, 1e-3)
    traj = _trajectory(t, _ringdown(t, 45.07, 0.48, 0.12))
    write_trajectory(tmp_path, traj.data, traj.columns)
    stats = {"emulator": {"scenario": "scenarios/demo-commissioning.json"},
             "controller": {"controller": {
                 "addon": "pi+st", "law": None, "mode": {"freq_hz": 0.49, "damping_ratio": 0.03},
                 "states": [{"t": 0.0, "status": "probing", "freq_hz": 0.0,
                             "damping_ratio": 0.0},
                            {"t": 40.2, "status": "in service", "freq_hz": 0.487,
                             "damping_ratio": 0.031},
                            {"t": 45.0, "status": "frozen", "freq_hz": 0.487,
                             "damping_ratio": 0.031}]}}}
    story = folder_story(tmp_path, stats)
    assert story is not None and story.commissioned == (40.2, 0.487, 0.031)
    text = "\n".join(story.lines())
    assert "probing 0.0 s, in service 40.2 s, frozen 45.0 s" in text
    assert "commissioned at 40.2 s: its model's mode 0.487 Hz, 3.1 % damping" in text
    assert "after the 3ph fault at bus 8 at 45 s: P78's mode 0.480 Hz, 12.0 % damping" in text
    assert "P78 RMS" in text and "(matrix pencil over 45.6-60.0 s)" in text
    assert folder_story(tmp_path, {"emulator": {}}) is None  # no add-on, no story

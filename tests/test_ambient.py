"""Ambient excitation and overlapping events: the plant as real grids are, and as scenarios
write them."""

import math

import numpy as np
import pytest

from emulator import dynamics as dyn
from emulator.ambient import HOLD_S, Ambient, AmbientError, AmbientSource, perturbed_network
from emulator.network import NetworkDataError
from emulator.scenarios import ScenarioError, builtin, parse_scenario, with_ambient
from emulator.two_area import TwoAreaPlant


def _plant(spec_extra: dict | None = None, events=(), duration=30.0) -> TwoAreaPlant:
    spec = {"name": "t", "condition": "II", "events": list(events), "duration_s": duration,
            **(spec_extra or {})}
    sc = parse_scenario(spec)
    return TwoAreaPlant(sc.condition, "pi", events=sc.events, ambient=sc.ambient)


def test_ou_process_has_the_asked_spread_and_correlation():
    """Steady-state standard deviation load_std, autocorrelation exp(-lag / tau)."""
    ambient = Ambient(seed=4, load_std=0.005, tau_s=0.5)
    source = AmbientSource(ambient, 1e-3)
    n = 200_000  # updates of HOLD_S: 2000 s
    x = np.empty(n)
    for k in range(n):
        while not source.advance():
            pass
        x[k] = source.state[0]
    assert np.std(x) == pytest.approx(0.005, rel=0.05)
    lag = round(ambient.tau_s / HOLD_S)
    rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.03)


def test_perturbed_network_is_the_inverse_of_the_perturbed_admittance_matrix():
    plant = _plant({"ambient": True})
    deviation = np.array([0.02, -0.03, -0.01, 0.04])
    out = np.empty_like(plant.Zc)
    perturbed_network(plant.Zc, plant._ambient_rows, plant._ambient_cols, plant._ambient_g,
                      plant._ambient_b, deviation, plant._ambient_work, out)
    net = plant.network
    Y = plant._augmented(net)
    for j, row in enumerate(plant._ambient_rows):
        Y[row, row] += (plant._ambient_g[j] * deviation[2 * j]
                        - 1j * plant._ambient_b[j] * deviation[2 * j + 1])
    columns = [*plant.gen_rows, net.index(7), net.index(13), *plant._ambient_rows]
    np.testing.assert_allclose(out, np.linalg.inv(Y)[:, columns], rtol=0, atol=1e-14)
    assert np.abs(out - plant.Zc).max() > 1e-5  # and it did change something


def _p78(plant: TwoAreaPlant, steps: int, read_every: int = 0) -> np.ndarray:
    plant.reset()
    out = np.empty(steps)
    for k in range(steps):
        for _ in range(read_every):
            plant.controller_inputs()  # a driver that reads the measurement more often
        plant.step()
        out[k] = plant.alg[dyn.A_P78]
    return out


def test_a_realisation_is_a_function_of_its_seed_alone():
    a = _plant({"ambient": {"seed": 3, "meas_noise_mw": 1.0}})
    first = _p78(a, 3000)
    np.testing.assert_array_equal(first, _p78(a, 3000, read_every=3))  # reset + reads
    other = _plant({"ambient": {"seed": 4}})
    assert np.abs(_p78(other, 3000) - first).max() > 1e-4
    quiet = _p78(_plant(), 3000)
    assert np.ptp(quiet) < 1e-9  # without ambient the operating point stays put
    assert np.ptp(first) > 1e-3


def test_measurement_noise_reaches_the_add_on_input_only():
    plant = _plant({"ambient": {"seed": 5, "load_std": 0.0, "meas_noise_mw": 2.0}})
    plant.reset()
    every = round(HOLD_S / plant.dt)
    y = []
    for k in range(20_000):
        plant.step()
        if k % every == 0:
            y.append(plant.controller_inputs()[0])
    assert np.std(y) * 100.0 == pytest.approx(2.0, rel=0.1)
    assert abs(plant.alg[dyn.A_P78] - plant.p78_scheduled) < 1e-9  # the plant is undisturbed


@pytest.mark.parametrize("spec, message", [
    ({"seed": -1}, "seed must be a non-negative integer"),
    ({"tau_s": 0}, "tau_s must be a positive time"),
    ({"load_std": -0.1}, "load_std must be a number >= 0"),
    ({"buses": [7, 7]}, "distinct bus numbers"),
    ({"buses": "7"}, "must list bus numbers"),
    ({"colour": 1}, "unknown ambient fields"),
    ("yes", "true, false or an object"),
])
def test_bad_ambient_specifications_are_refused(spec, message):
    with pytest.raises(ScenarioError, match=message):
        parse_scenario({"name": "x", "condition": "II", "ambient": spec})


def test_ambient_is_off_in_the_paper_runs_unless_asked():
    assert builtin("I-A").ambient is None
    on = with_ambient(builtin("I-A"), seed=9)
    assert on.ambient == Ambient(seed=9)
    assert with_ambient(parse_scenario({"name": "x", "condition": "II",
                                        "ambient": {"load_std": 0.01}})).ambient.load_std == 0.01
    with pytest.raises(AmbientError):
        Ambient(buses=())
    with pytest.raises(ScenarioError, match="load buses"):
        parse_scenario({"name": "x", "condition": "II", "ambient": {"buses": [8]}})


OPEN_B = {"kind": "open", "branches": ["L7_12b", "L12_8b"], "start_s": 2.0,
          "duration_s": 600.0}
FAULT = {"kind": "fault", "type": "3ph", "bus": 8, "start_s": 5.0, "cycles": 4}


def test_a_fault_during_a_line_outage_combines_both():
    """The topology in force is what is open plus the fault: inside the overlap the network
    matrix is the one of the opened network with the fault shunt, before and after it the
    opened network's."""
    plant = _plant(events=[OPEN_B, FAULT], duration=20.0)
    opened = _plant(events=[OPEN_B], duration=20.0)
    faulted = plant._topology(list(plant.events))[0]
    open_only = opened._topology([opened.events[0]])[0]
    times = {t: topology[0] for t, topology in plant._segments}
    assert sorted(times) == [0.0, 2.0, 5.0, 5.0 + 4 / 60, 602.0]
    assert times[0.0] is times[602.0] is plant.Zc  # the line back in after 10 minutes
    np.testing.assert_array_equal(times[2.0], open_only)
    np.testing.assert_array_equal(times[5.0], faulted)
    np.testing.assert_array_equal(times[5.0 + 4 / 60], open_only)
    assert np.abs(faulted - open_only).max() > 1e-3
    plant.reset()
    for _ in range(8000):
        plant.step()
    assert plant._topology_now[0] is times[5.0 + 4 / 60]


def test_a_line_out_for_good_and_the_analysis_window():
    sc = parse_scenario({"name": "x", "condition": "II", "duration_s": 40.0,
                         "events": [{**OPEN_B, "start_s": 5.0, "duration_s": 1000.0},
                                    {**FAULT, "start_s": 20.0}]})
    assert sc.disturbance_end_s() == pytest.approx(20.0 + 4 / 60)
    only_open = parse_scenario({"name": "y", "condition": "II", "duration_s": 40.0,
                                "events": [{**OPEN_B, "start_s": 5.0, "duration_s": 1000.0}]})
    assert only_open.disturbance_end_s() == 5.0  # a line out for good counts from its start
    with pytest.raises(NetworkDataError, match="no branch named"):
        _plant(events=[{**OPEN_B, "branches": ["L7_99"]}])


def test_snapshot_and_schedule_branch_one_run_into_two():
    """A study's branch: restore a quiet run's state and schedule a disturbance from there;
    the result equals the run that had the disturbance scheduled from the start."""
    spec = {"ambient": {"seed": 2}}
    reference = _plant(spec, events=[{**FAULT, "start_s": 3.0}], duration=10.0)
    expected = _p78(reference, 5000)
    quiet = _plant(spec, duration=10.0)
    quiet.reset()
    for _ in range(2000):
        quiet.step()
    state = quiet.snapshot()
    branch = _plant(spec, duration=10.0)
    branch.restore(state)
    branch.schedule(reference.events)
    tail = np.empty(3000)
    for k in range(3000):
        branch.step()
        tail[k] = branch.alg[dyn.A_P78]
    np.testing.assert_array_equal(tail, expected[2000:])

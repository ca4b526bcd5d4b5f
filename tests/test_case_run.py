"""A case in the emulator process (``emulator.case_plant``): the plant interface over the grid
kernel, lockstep over Zenoh equal to the batch run bit for bit, and the refusals."""

import json
from argparse import Namespace

import numpy as np
import pytest
from conftest import run_args

from bridge.run_folder import read_trajectory
from bridge.session import SessionOptions
from emulator.case import load_case
from emulator.case_plant import COI, FLAT, CasePlant, load_case_scenario
from emulator.models import machine
from emulator.plant import Plant
from emulator.process import EmulatorOptions, build_plant
from emulator.scenarios import ScenarioError
from tools.cli.arguments import scenario_of
from tools.cli.run import child_flags
from tools.drivers.pair import run_pair

FAULT_AND_OPENING = {"name": "bus7-then-line", "duration_s": 3.0, "events": [
    {"kind": "fault", "type": "llg", "bus": 7, "start_s": 0.5, "cycles": 5},
    {"kind": "open", "branches": ["7-8-1"], "start_s": 1.2, "duration_s": 1.0}]}


@pytest.fixture(scope="module")
def case():
    return load_case("kundur-full")


@pytest.fixture()
def scenario_file(tmp_path, case):
    assert "7-8-1" in {b.name for b in case.branches}
    path = tmp_path / "fault.json"
    path.write_text(json.dumps(FAULT_AND_OPENING))
    return path


def test_the_case_plant_steps_as_the_batch_run_bit_for_bit(case, scenario_file):
    scenario = load_case_scenario(str(scenario_file), case)
    plant = CasePlant(case, 1e-3, scenario)
    assert isinstance(plant, Plant)
    n = 3000
    out = np.zeros((n, len(plant.measurement_names)))
    plant.run(n, out)
    _, omega = plant.grid.simulate(3.0, 1e-3, plant.grid.topologies(scenario.events))
    np.testing.assert_array_equal(out[:, 1:], omega[:n])
    assert plant.time == pytest.approx(3.0, abs=1e-12)
    assert np.abs(out[:, 1:] - 1.0).max() > 1e-3  # the fault moved the machines
    plant.reset()  # and a reset run is the same run
    again = np.zeros_like(out)
    plant.run(n, again)
    np.testing.assert_array_equal(again, out)


def test_y_is_the_centre_of_inertia_speed_deviation(case, scenario_file):
    plant = CasePlant(case, 1e-3, load_case_scenario(str(scenario_file), case))
    for _ in range(700):
        plant.step()
    measured = plant.measurement()
    m = plant.grid.machine_params[:, machine.M]
    speeds = measured[1:]
    assert plant.measurement_names[0] == COI
    assert measured[0] == pytest.approx(float(np.sum(m * (speeds - 1.0)) / m.sum()), abs=1e-15)
    plant.u = 0.3  # held, acting on nothing
    assert plant.controller_inputs() == (measured[0], 0.0, 0.3)
    step = plant.x.copy()
    plant.step()
    unforced = CasePlant(case, 1e-3, load_case_scenario(str(scenario_file), case))
    for _ in range(701):
        unforced.step()
    np.testing.assert_array_equal(plant.x, unforced.x)
    assert not np.array_equal(step, plant.x)


def test_lockstep_on_a_case_equals_the_batch_run_bit_for_bit(tmp_path, case, scenario_file):
    out = tmp_path / "run"
    emulator, controller = child_flags(run_args(case="kundur-full", controller="pi+pod"), None)
    assert run_pair(str(scenario_file), 2.0, out, "lockstep", emulator, controller) == 0
    trajectory = read_trajectory(out)
    plant = CasePlant(case, 1e-3, load_case_scenario(str(scenario_file), case))
    _, omega = plant.grid.simulate(2.0, 1e-3, plant.grid.topologies(plant.events))
    assert trajectory.data.shape[0] == 2000
    for k, unit in enumerate(plant.grid.units):
        np.testing.assert_array_equal(trajectory.column(f"omega_{unit}"), omega[:2000, k])
    stats = json.loads((out / "emulator-stats.json").read_text())
    assert stats["case"] == "kundur-full"
    assert stats["controls_applied"] == 100
    assert stats["last_output"]["name"] == "COI speed deviation (pu)"



def test_a_case_runs_a_law_not_the_kundur_add_on():
    with pytest.raises(ValueError, match="runs a law there"):
        child_flags(run_args(case="ieee14"), None)
    emulator, _ = child_flags(run_args(case="kundur-upfc"), None)  # the Kundur plant: pi+st
    assert "--case" in emulator


def test_the_default_scenario_follows_the_case():
    assert scenario_of(Namespace(scenario=None, case=None)) == "I-A"
    assert scenario_of(Namespace(scenario=None, case="kundur-upfc")) == "I-A"
    assert scenario_of(Namespace(scenario=None, case="ieee68")) == FLAT
    assert scenario_of(Namespace(scenario="x.json", case="ieee68")) == "x.json"


@pytest.mark.parametrize(("given", "match"), [
    ({"controller": "pi"}, "has no UPFC to set"),
    ({"ambient": True}, "no ambient load model"),
    ({"scenario": "I-A"}, "give 'flat' or a scenario .json file"),
])
def test_the_emulator_refuses_what_a_case_cannot_run(tmp_path, given, match):
    """(Any setting with an add-on or a law is the plant's pi+st and runs: pi+pod below.)"""
    options = EmulatorOptions(**{"scenario": FLAT, "case": "kundur-full", "out": tmp_path,
                                 "prefix": "upfc-hil/case", "run_id": "case",
                                 "session": SessionOptions(), **given})
    with pytest.raises((ValueError, ScenarioError), match=match):
        build_plant(options)


def test_a_case_with_more_machines_than_a_frame_carries_is_refused(case, monkeypatch):
    import emulator.case_plant as case_plant

    monkeypatch.setattr(case_plant, "MAX_MACHINES", 3)
    with pytest.raises(ValueError, match="has 4 machines: a measurement frame carries"):
        CasePlant(case)


def test_the_emulator_runs_a_case_under_a_law_setting(tmp_path):
    options = EmulatorOptions(scenario=FLAT, case="kundur-full", out=tmp_path,
                              prefix="upfc-hil/case", run_id="case",
                              session=SessionOptions(), controller="pi+pod")
    plant, layout, steps = build_plant(options)
    assert isinstance(plant, CasePlant) and layout == 3 and steps == 20000


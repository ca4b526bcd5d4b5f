"""The UPFC on any branch of a case (``emulator.upfc``, ``emulator.grid``), the controller's
input by name (``emulator.signals``) and the POD tuned on a case: the grid kernel's UPFC is the
Kundur plant's, a signal is what the power flow says, the eigenvalues are what the time
domain shows, and lockstep equals the batch loop."""

import itertools
import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import run_args

from bridge.run_folder import read_trajectory
from emulator import dynamics as dyn
from emulator.case import CaseError, load_case
from emulator.case_plant import CasePlant
from emulator.grid import BusFault, GridPlant
from emulator.scenarios import CONDITIONS, Event
from emulator.signals import SignalError, parse_signal
from emulator.two_area import TwoAreaPlant
from emulator.upfc import UpfcModel, kundur_tie_flow, scaled_to_branch
from tools.cases.kundur import kundur_case
from tools.cli.run import child_flags
from tools.drivers.pair import run_pair
from tools.studies.grid_damping import CaseLoop, run_case_loop

DT = 1.0 / 1200.0
"""Five cycles are 100 steps: the fault's edges on step boundaries in both plants."""
FAULT = (1.0, 1.0 + 5.0 / 60.0, 7, 1e-4j)


def _kundur_at(plant: TwoAreaPlant):
    """The ``kundur-upfc`` case at the plant's condition: its ties' lengths and G1, G2's
    dispatch (the UPFC's series transformer is the grid plant's own)."""
    net = plant.network
    case = kundur_case()
    branches = tuple(replace(b, **{k: getattr(net.branch("L13_8a" if b.name == "L7_8a"
                                                         else b.name), k)
                                   for k in ("r", "x", "b")}) for b in case.branches)
    dispatch = {g.bus: g.p_pu * 100.0 for g in net.generators}
    generators = tuple(replace(g, p_mw=dispatch[g.bus]) if g.bus in (1, 2) else g
                       for g in case.generators)
    return replace(case, branches=branches, generators=generators)


@pytest.mark.parametrize("setting", ["pi", "none"])
def test_the_upfc_on_a_case_branch_is_the_kundur_plants(setting):
    start, end, bus, zf = FAULT
    plant = TwoAreaPlant(CONDITIONS["I"], setting, dt=DT,
                         events=(Event("fault", start, end, "3ph", bus, impedance=zf),))
    grid = GridPlant.from_case(_kundur_at(plant), "L7_8a", UpfcModel(),
                               controls_on=setting == "pi")
    for b in range(1, 13):
        assert abs(grid.power_flow.bus_voltage(b) - plant.power_flow.bus_voltage(b)) < 1e-9
    assert np.abs(grid.x0[-dyn.N_UPFC:] - plant.x0[-dyn.N_UPFC:]).max() < 1e-9
    assert grid.state_names[-dyn.N_UPFC] == "UPFC.L7_8a.v_dc"
    n = round(10.0 / DT)
    recorded = np.zeros((n, 5))
    plant.run(n, recorded, columns=plant.recording([*(f"omega_G{k}" for k in range(1, 5)),
                                                    "p_line"]))
    _, omega = grid.simulate(10.0, DT, ((start, BusFault(bus, "3ph", zf), ()), (end, None, ())))
    assert np.abs(recorded[:, :4] - 1.0).max() > 5e-3  # the fault moves them
    assert np.abs(omega[1:] - recorded[:, :4]).max() < 1e-11
    alg, _, _ = grid.outputs(grid.x0)
    assert alg[dyn.A_PLINE] == pytest.approx(plant.outputs(plant.x0)[dyn.A_PLINE], abs=1e-9)
    ours = sorted(m.eigenvalue.imag for m in grid.modes())
    names = [g.name for g in plant.network.generators]
    from emulator.modes import electromechanical_modes, jacobian

    theirs = sorted(m.eigenvalue.imag for m in electromechanical_modes(
        jacobian(lambda x: plant.f(x, 0.0), plant.x0), names))
    assert np.allclose(ours, theirs, atol=1e-6)


def test_a_default_upfc_is_table_iv_rated_to_its_branch():
    u = UpfcModel()
    reference = kundur_tie_flow()
    assert scaled_to_branch(u, reference, reference) == u
    double = scaled_to_branch(u, 2 * reference, reference)
    assert double.x_se == pytest.approx(u.x_se / 2) and double.x_sh == pytest.approx(u.x_sh / 2)
    assert double.h_dc == pytest.approx(2 * u.h_dc) and double.g_loss == pytest.approx(2 * u.g_loss)
    assert double.kp_p == pytest.approx(u.kp_p / 2) and double.ki_v == pytest.approx(u.ki_v / 2)
    assert (double.kp_dc, double.ki_dc, double.m_se_max, double.u_limit) == \
        (u.kp_dc, u.ki_dc, u.m_se_max, u.u_limit)
    grid = GridPlant.from_case(load_case("ieee68"), "50-52-1")
    flow = abs(GridPlant.from_case(load_case("ieee68")).power_flow.branch_flow("50-52-1")[0])
    assert grid.upfc_model.x_se == pytest.approx(0.1 * abs(reference) / (flow / 100.0))
    # the series loops hold the line at its operating point: the references are its flow
    alg, _, dx = grid.outputs(grid.x0)
    assert grid.upfc[0]["p_ref"] == pytest.approx(alg[dyn.A_PLINE], abs=1e-9)
    assert np.abs(dx).max() < 1e-6


@pytest.fixture(scope="module")
def full():
    return load_case("kundur-full")


def test_the_signals_read_what_the_power_flow_says(full):
    plant = CasePlant(full, upfc="7-8-1", signal="p:8-9-1")
    flows = GridPlant.from_case(full, "7-8-1").power_flow
    assert plant.operating_value == pytest.approx(flows.branch_flow("8-9-1")[0].real / 100,
                                                  abs=1e-9)
    angle = CasePlant(full, upfc="7-8-1", signal="angle:7-9")
    va = np.angle(flows.bus_voltage(7)) - np.angle(flows.bus_voltage(9))
    assert angle.operating_value == pytest.approx(va, abs=1e-9)
    own = CasePlant(full, upfc="7-8-1")
    assert own.signal.text == "p:7-8-1"
    assert own.operating_value == pytest.approx(own.grid.upfc[0]["p_ref"], abs=1e-12)
    assert own.measurement_names[-4:] == ("p:7-8-1", "p_line", "m_se", "v_dc")
    assert CasePlant(full).signal.text == "coi"


def test_a_bus_frequency_is_its_angles_rate(full):
    scenario = {"name": "fault", "events": [{"kind": "fault", "type": "3ph", "bus": 8,
                                             "start_s": 0.05, "cycles": 3}]}
    from emulator.scenarios import parse_case_scenario

    plant = CasePlant(full, 1e-3, parse_case_scenario(scenario, full), upfc="7-8-1",
                      signal="f:1")
    angles, freqs, speed = [], [], []
    for _ in range(400):
        plant.step()
        values = plant.measurement()
        freqs.append(values[len(plant.grid.units) + 1])
        angles.append(np.angle(plant._present()[1][plant._ports[0]]))
        speed.append(values[1] - 1.0)
    rates = np.diff(np.unwrap(angles)) / (2 * np.pi * 60.0 * 1e-3)
    np.testing.assert_allclose(freqs[1:], rates, atol=1e-12)
    assert abs(np.array(speed)).max() > 1e-3  # the fault moved the machines
    # within 20 % of its own machine's speed at its terminal, a swing later
    assert np.abs(np.array(freqs[200:]) - np.array(speed[200:])).max() < \
        0.2 * np.abs(speed[200:]).max()
    flat = CasePlant(full, 1e-3, upfc="7-8-1", signal="f:1")
    for _ in range(50):
        flat.step()
    assert abs(flat.measurement()[len(flat.grid.units) + 1]) < 1e-9


def test_the_add_on_input_moves_the_series_modulation(full):
    plant = CasePlant(full, upfc="7-8-1")
    alg, _, _ = plant.grid.outputs(plant.x)
    plant.u = 0.1
    moved = plant.measurement()
    assert moved[-2] == pytest.approx(alg[dyn.A_MSE] + 0.1, abs=1e-12)
    assert plant.controller_inputs()[2] == pytest.approx(0.1, abs=1e-12)
    plant.u = 0.54  # beyond m_se's limit (1) from its operating point
    assert plant.controller_inputs()[2] == pytest.approx(1.0 - alg[dyn.A_MSE], abs=1e-12)
    plant.u = -0.9  # beyond the add-on's own limit and m_se's floor (0)
    assert plant.controller_inputs()[2] == pytest.approx(-alg[dyn.A_MSE], abs=1e-12)


@pytest.mark.parametrize(("text", "match"), [
    ("p:nowhere", "has no branch 'nowhere'"), ("angle:7", "give coi"), ("f:99", "no bus '99'"),
    ("coi:1", "give coi"), ("speed", "give coi")])
def test_a_signal_the_case_cannot_deliver_is_refused(full, text, match):
    with pytest.raises(SignalError, match=match):
        parse_signal(text, full)


def test_a_upfc_on_a_branch_the_case_lacks_is_refused(full):
    with pytest.raises(CaseError, match="no in-service branch"):
        GridPlant.from_case(full, "7-99-1")


def test_the_pod_tuned_on_the_68_bus_case_damps_as_its_eigenvalues_say():
    """A small load pulse keeps the loop linear: the matrix pencil on the wide-area angle
    reads the inter-area mode the eigenvalues put there, with and without the POD."""
    from controller.pod import save_params
    from tools.studies.tune_pod import tune_pod_on_case

    result = tune_pod_on_case("ieee68", "50-52-1", "angle:66-68")
    assert result.target_met and result.closed_loop["damping_ratio"] >= 0.15
    assert result.open_loop["damping_ratio"] < 0.04
    pulse = {"name": "pulse", "events": [{"kind": "load", "bus": 41, "p_mw": 50.0,
                                          "start_s": 1.0, "duration_s": 0.1}]}
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        pod = save_params(result.params, Path(folder) / "pod.json")
        for setting, expected in (("pi", result.open_loop), ("pi+pod", result.closed_loop)):
            run = run_case_loop(CaseLoop("ieee68", "50-52-1", pulse, setting, "angle:66-68",
                                         str(pod), duration_s=30.0))
            assert run.ringdown["freq_hz"] == pytest.approx(expected["freq_hz"], abs=0.01)
            assert run.ringdown["damping_ratio"] == pytest.approx(expected["damping_ratio"],
                                                                  abs=0.01)



def test_lockstep_with_a_upfc_on_a_case_equals_the_batch_loop(tmp_path):
    scenario = {"name": "bus8", "duration_s": 2.0, "events": [
        {"kind": "fault", "type": "3ph", "bus": 8, "start_s": 0.5, "cycles": 5}]}
    path = tmp_path / "fault.json"
    path.write_text(json.dumps(scenario))
    out = tmp_path / "run"
    emulator, controller = child_flags(
        run_args(case="kundur-full", upfc="7-8-1", signal="angle:7-9", controller="pi+pod"),
        None)
    assert run_pair(str(path), 2.0, out, "lockstep", emulator, controller) == 0
    trajectory = read_trajectory(out)
    batch = run_case_loop(CaseLoop("kundur-full", "7-8-1", scenario, "pi+pod", "angle:7-9",
                                   duration_s=2.0))
    np.testing.assert_array_equal(trajectory.column("m_se"), batch.m_se)
    assert np.ptp(batch.m_se) > 0.05  # the POD acted
    stats = json.loads((out / "emulator-stats.json").read_text())
    assert stats["last_output"]["name"] == "angle:7-9 (rad)"


def test_the_kundur_plant_refuses_upfc_flags(tmp_path):
    from bridge.session import SessionOptions
    from emulator.process import EmulatorOptions, build_plant

    options = EmulatorOptions(scenario="I-A", upfc="L7_8a", out=tmp_path, prefix="upfc-hil/x",
                              run_id="x", session=SessionOptions())
    with pytest.raises(ValueError, match="take --case CASE"):
        build_plant(options)


def test_run_points_the_pdc_at_the_declared_signal():
    pdc = "tcp/127.0.0.1:4712"
    _, controller = child_flags(run_args(case="kundur-full", upfc="7-8-1", signal="angle:7-9",
                                          controller="pi+pod", pmu=pdc, pdc=pdc), None)
    flags = dict(itertools.pairwise(controller))
    assert flags["--pdc-signal"] == "angle:7-9" and float(flags["--pdc-scale"]) == 1.0
    _, controller = child_flags(run_args(case="kundur-full", upfc="7-8-1",
                                          controller="pi+pod", pmu=pdc, pdc=pdc), None)
    flags = dict(itertools.pairwise(controller))
    assert flags["--pdc-signal"] == "P" and "--pdc-scale" not in flags  # its default, 0.01
    with pytest.raises(ValueError, match="its stream carries no p:8-9-1"):
        child_flags(run_args(case="kundur-full", upfc="7-8-1", signal="p:8-9-1",
                              controller="pi+pod", pmu=pdc, pdc=pdc), None)


def test_the_self_tuning_add_on_runs_on_a_cases_upfc_from_no_model():
    emulator, controller = child_flags(run_args(case="kundur-full", upfc="7-8-1",
                                                 controller="pi+st"), None)
    assert controller[controller.index("--law") + 1] == "st"
    assert emulator[emulator.index("--controller") + 1] == "pi+st"
    with pytest.raises(ValueError, match="the other add-ons' models are the Kundur"):
        child_flags(run_args(case="kundur-full", upfc="7-8-1", controller="pi+st-fixed"),
                    None)

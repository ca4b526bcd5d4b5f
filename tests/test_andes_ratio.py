"""The ANDES speed comparison: our side and the result's shape without ANDES (CI has none),
and with ANDES, that it simulates the same system (no timing assertions: speed goes to the
bench JSON)."""

import json
import sys

import numpy as np
import pytest

from emulator import dynamics as dyn
from tools.bench.andes_ratio import (
    FAULT_END_S,
    andes_ratio,
    andes_textbook,
    ours,
    textbook_plant,
)

KEYS = {"available", "reason", "andes_version", "case", "andes_tds_s", "andes_setup_s",
        "andes_step_s", "ours_s", "ours_setup_s", "ratio", "what", "sanity", "andes_fine",
        "shipped_case"}


def test_the_textbook_plant_runs_the_fault_as_step_does():
    """The benchmark times run(); it must take the textbook's fault as step() does."""
    batch, single = textbook_plant(), textbook_plant()
    n = round((FAULT_END_S + 0.05) / batch.dt)
    out = np.zeros((n, 3))
    batch.run(n, out)
    for k in range(n):
        single.step()
        assert single.alg[dyn.A_P78] == out[k, 0]
    assert np.array_equal(batch.x, single.x)
    assert out[round(1.03 / batch.dt), 0] < 0.5 * out[0, 0]  # the fault is on


def test_our_side_times_the_run_and_reports_the_first_swing():
    result = ours(duration_s=2.0, repeats=2)
    assert result["ours_steps"] == 2000
    assert len(result["ours_all_s"]) == 2
    assert result["ours_s"] > 0 and result["ours_setup_s"] > 0
    swing = result["sanity"]
    assert swing["p78_initial_mw"] == pytest.approx(400.3, abs=0.5)  # the textbook's transfer
    assert swing["p78_first_peak_mw"] > swing["p78_initial_mw"]
    assert FAULT_END_S <= swing["p78_first_peak_t_s"] <= 2.0
    assert swing["angle_g1_g3_first_peak_deg"] > swing["angle_g1_g3_initial_deg"]
    assert 0 < abs(swing["omega_g1_max_dev_pu"]) < 0.02


def test_without_andes_the_result_says_why_and_keeps_its_shape(monkeypatch):
    monkeypatch.setitem(sys.modules, "andes", None)  # import andes now raises ImportError
    result = andes_ratio(duration_s=1.5, repeats=1)
    assert result["available"] is False
    assert "pip install" in result["reason"]
    assert result["ratio"] is None and result["andes_tds_s"] is None
    assert result["ours_s"] > 0
    assert set(result) >= KEYS
    json.dumps(result)


@pytest.mark.parametrize("kwargs", [{"duration_s": 1.0}, {"dt": 0.0}, {"repeats": 0},
                                    {"fine_repeats": -1}])
def test_bad_arguments_are_refused(kwargs):
    with pytest.raises(ValueError):
        andes_ratio(**kwargs)


def test_andes_solves_the_same_power_flow():
    """The in-memory ANDES case is our network: its power flow must be ours."""
    andes = pytest.importorskip("andes")
    andes.config_logger(stream_level=50)
    plant = textbook_plant()
    ss = andes_textbook(andes, plant)
    assert ss.PFlow.run()
    assert list(ss.Bus.idx.v) == list(plant.network.buses)
    v = ss.Bus.v.v * np.exp(1j * ss.Bus.a.v)
    assert np.max(np.abs(v - plant.power_flow.voltage)) < 1e-5


def test_andes_ratio_with_andes_reports_both_sides_of_one_system():
    pytest.importorskip("andes")
    result = andes_ratio(duration_s=4.0, repeats=1, fine_repeats=0, shipped=False)
    assert result["available"] is True and result["reason"] is None
    assert result["andes_completed"] and result["andes_power_flow_converged"]
    assert result["ratio"] == result["andes_tds_s"] / result["ours_s"]
    assert result["andes_step_s"] == pytest.approx(1 / 30)
    mine, theirs = result["sanity"]["ours"], result["sanity"]["andes"]
    assert theirs["p78_initial_mw"] == pytest.approx(mine["p78_initial_mw"], abs=0.01)
    assert theirs["p78_first_peak_mw"] == pytest.approx(mine["p78_first_peak_mw"], rel=0.02)
    assert theirs["p78_first_peak_t_s"] == pytest.approx(mine["p78_first_peak_t_s"], abs=0.1)
    assert theirs["omega_g1_max_dev_pu"] == pytest.approx(mine["omega_g1_max_dev_pu"], rel=0.1)
    json.dumps(result)

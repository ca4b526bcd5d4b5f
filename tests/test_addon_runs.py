"""The self-tuning add-on in the bench's three ways to run: batch, lockstep over Zenoh and the
command line; models saved and loaded; ambient excitation lockstep-equal to batch."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bridge.run_folder import read_trajectory
from bridge.wire import CONTROL_STATUS
from controller.addon import load_model
from controller.profiles import warm_model
from emulator.scenarios import load_scenario
from tools.cli import main
from tools.drivers.batch import simulate
from tools.drivers.pair import run_pair
from tools.studies.commission import commission_addon

RERUN = Path(sys.executable).with_name("rerun")


def _scenario(path: Path, duration: float, fault_at: float | None = None) -> Path:
    spec = {"name": "ambient-II", "condition": "II", "duration_s": duration,
            "ambient": {"seed": 2, "meas_noise_mw": 0.5},
            "events": [] if fault_at is None else
            [{"kind": "fault", "type": "3ph", "bus": 8, "start_s": fault_at, "cycles": 4}]}
    path.write_text(json.dumps(spec))
    return path


def test_lockstep_with_ambient_equals_batch_bit_for_bit(tmp_path):
    """The ambient processes and measurement noise are drawn in plant-step order from the
    seed: the emulator, which reads the measurement every step, and the batch run, which reads
    it every 20 ms, see the same realisation."""
    scenario = _scenario(tmp_path / "s.json", 4.0, fault_at=2.0)
    assert run_pair(str(scenario), 4.0, tmp_path / "run", mode="lockstep") == 0
    trajectory = read_trajectory(tmp_path / "run")  # by the names the emulator wrote
    batch = simulate(load_scenario(str(scenario)), "pi+st", duration=4.0)
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    np.testing.assert_array_equal(trajectory.column("u"), batch.column("delta_m_se"))
    # the emulator keeps the speeds at a step's start, batch's run.csv at its end
    np.testing.assert_array_equal(trajectory.column("omega_G1")[1:],
                                  batch.column("omega_g1")[:-1])
    controller = json.loads((tmp_path / "run" / "controller-stats.json").read_text())
    assert controller["controller"]["addon"] == "pi+st"
    assert controller["controller"]["status"] == "probing"  # 4 s into its 40 s probe
    assert [s["status"] for s in controller["controller"]["states"]] == ["probing"]
    story = json.loads((tmp_path / "run" / "run-summary.json").read_text())["addon"]
    assert story["states"] == [[0.0, "probing"]] and story["commissioned"] is None
    (after,) = story["aftermath"]  # the fault at 2 s, too close to the end for a mode
    assert after["what"] == "3ph fault at bus 8" and "no mode fitted" in after["note"]


@pytest.mark.slow
def test_a_model_commissioned_in_lockstep_starts_the_next_run_warm(tmp_path):
    """45 s of lockstep: the add-on commissions itself (40 s) and leaves its model in a file;
    a second run loads it and is in service from its first sample."""
    scenario = _scenario(tmp_path / "s.json", 45.0)
    model = tmp_path / "model.json"
    assert run_pair(str(scenario), 45.0, tmp_path / "a", "lockstep",
                    extra_controller=["--model-out", str(model)], quiet=True) == 0
    stats = json.loads((tmp_path / "a" / "controller-stats.json").read_text())
    assert stats["controller"]["status"] == "in service"
    assert stats["controller"]["model_out"] == str(model)
    assert stats["controller"]["counters"]["commissions"] == 1
    saved = load_model(model)
    assert 0.4 < saved["mode"]["freq_hz"] < 0.55
    assert run_pair(str(scenario), 3.0, tmp_path / "b", "lockstep",
                    extra_controller=["--model-in", str(model)], quiet=True) == 0
    warm = json.loads((tmp_path / "b" / "controller-stats.json").read_text())
    assert warm["controller"]["status"] == "in service"
    assert warm["controller"]["state_changes"] == 1
    # started on the saved model, the law then follows the running estimate (3 s here)
    assert warm["controller"]["mode"]["freq_hz"] == pytest.approx(saved["mode"]["freq_hz"],
                                                                  rel=0.02)
    # the state changes are events in the controller's recording
    printed = subprocess.run([str(RERUN), "rrd", "print", str(tmp_path / "a" /
                                                              "controller.rrd")],
                             capture_output=True, text=True, timeout=120).stdout
    assert "events/controller" in printed


def test_simulate_commissions_saves_and_starts_warm(tmp_path, capsys):
    model = tmp_path / "m.json"
    scenario = _scenario(tmp_path / "s.json", 42.0)
    assert main(["simulate", str(scenario), "--controller", "pi+st", "--model-out",
                 str(model), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    events = [e["status"] for e in summary["addon_events"]]
    assert events == ["probing", "in service"]
    assert summary["outputs"]["model"] == str(model)
    assert main(["simulate", "I-A", "--controller", "pi+st", "--model-in", str(model),
                 "--duration", "5", "--json"]) == 0
    warm = json.loads(capsys.readouterr().out)
    assert warm["addon_events"][0]["status"] == "in service"
    assert warm["alpha_range"][0] < 1.0  # the fault at 1 s: the law shifts the mode
    assert main(["simulate", "I-A", "--controller", "pi+st", "--no-probe", "--duration",
                 "3", "--json"]) == 0
    waiting = json.loads(capsys.readouterr().out)
    assert [e["status"] for e in waiting["addon_events"]] == ["waiting"]
    assert waiting["max_abs_delta_m_se"] == 0.0


def test_bad_add_on_options_are_clear_errors(tmp_path, capsys):
    assert main(["simulate", "I-A", "--controller", "pi+st-fixed", "--no-probe"]) == 2
    assert "--no-probe is the self-tuning add-ons'" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text('{"kind": "something else"}')
    assert main(["simulate", "I-A", "--controller", "pi+st", "--model-in",
                 str(tmp_path / "bad.json")]) == 2
    assert "not a upfc-hil self-tuning add-on model" in capsys.readouterr().err
    assert main(["simulate", "I-A", "--controller", "pi+st", "--duration", "2",
                 "--model-out", str(tmp_path / "none.json")]) == 2
    assert "no self-tuning model in service" in capsys.readouterr().err


@pytest.mark.parametrize("variant", ["pi+st", "pi+st-frozen"])
def test_the_packaged_warm_models_are_the_add_ons_own_commissioning(variant):
    """controller/data/two_area_addon_model.json (two_area_frozen_model.json) is what
    ``upfc-hil study commission --addon VARIANT`` makes: the add-on commissioning itself at
    condition II, ambient seed 1 (pi+st then 60 s in service, its law following)."""
    packaged = warm_model(variant)
    made = commission_addon("II", seed=1, variant=variant)
    np.testing.assert_allclose(made["theta"], packaged["theta"], rtol=1e-9, atol=1e-12)
    assert made["mode"]["freq_hz"] == pytest.approx(packaged["mode"]["freq_hz"])
    assert made["error_ms"] == pytest.approx(packaged["error_ms"])
    assert 0.45 < made["mode"]["freq_hz"] < 0.52  # condition II: 0.498 Hz by linearisation


def test_fixed_and_spec_add_ons_keep_their_behaviour():
    """pi+st-fixed is the first round's add-on (alpha fixed, commissioned model)."""
    fixed = simulate(load_scenario("I-A"), "pi+st-fixed", duration=3.0)
    assert fixed.summary["alpha_range"] == pytest.approx([np.exp(-0.4 * 0.02)] * 2)
    assert {e["status"] for e in fixed.summary["addon_events"]} == {"active"}
    spec = simulate(load_scenario("I-A"), "pi+st-spec", duration=3.0)
    assert spec.summary["addon_events"][0]["status"] == "warmup"
    assert set(np.unique(spec.column("status"))) <= {CONTROL_STATUS.index(s)
                                                     for s in CONTROL_STATUS[:4]}

"""The paper's SISO test (Section III-C) over 20 seeds, and its command line."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import match_roots

from tools.cli import main
from tools.studies.siso import (
    SisoCase,
    pole_samples,
    pole_snapshots,
    run_siso,
    sweep,
    write_outputs,
)

TRUE_POLES = np.array([0.8213, 0.859328 + 0.734811j, 0.859328 - 0.734811j])
"""The plant's poles as docs/CONTROLLER-SPEC.md section 2 quotes them (eq. 21)."""


@pytest.fixture(scope="module")
def twenty_seeds():
    return sweep(range(1, 21), duration=60.0)


def test_twenty_seeds_are_bounded_identified_and_tracking(twenty_seeds):
    result = twenty_seeds
    assert result["stable"] == 20
    assert result["param_error_10s_median"] < 0.01
    assert result["param_error_10s_worst"] < 0.03
    assert result["tracking_rms_last_30s_worst"] < 0.04
    assert result["alpha_outside_feasible"] == 0
    assert result["max_abs_u"] <= 1.0


def test_identified_poles_converge_to_the_plant(twenty_seeds):
    for run in twenty_seeds["runs"]:
        poles = np.array([complex(*p) for p in run["identified_poles"]])
        assert match_roots(poles, TRUE_POLES) < 0.01


@pytest.fixture(scope="module")
def forty_seconds():
    run = run_siso(SisoCase(seed=1, duration=40.0))
    return run, pole_snapshots(run, pole_samples(run, (1.0, 10.0, 30.0, 40.0)))


def test_designed_poles_are_alpha_times_the_identified_ones(forty_seconds):
    _, snapshots = forty_seconds
    assert [s.sample for s in snapshots] == [49, 499, 1499, 1999]
    for snap in snapshots:
        expected = np.r_[snap.alpha * snap.open_loop, np.zeros(2)]
        assert match_roots(snap.designed, expected) < 1e-9
        assert np.count_nonzero(snap.designed == 0.0) == 2  # nb - 1 = 2 poles at the origin


def test_identified_poles_and_true_closed_loop_after_convergence(forty_seconds):
    _, snapshots = forty_seconds
    converged = snapshots[2]
    assert converged.t == pytest.approx(29.98)
    assert match_roots(converged.open_loop, TRUE_POLES) < 0.01
    assert np.max(np.abs(converged.true_loop)) < 1.0


def test_pole_instants_without_a_design_are_left_out(forty_seconds):
    run, _ = forty_seconds
    # before the first sample, inside the 8-sample warm-up, past the end (-> the last sample)
    assert pole_samples(run, (0.0, 0.1, 1e9, 40.0)) == [run.case.n_samples - 1]


def test_write_outputs_writes_the_pole_figure_and_json(forty_seconds, tmp_path):
    run, snapshots = forty_seconds
    paths = write_outputs(run, tmp_path, pole_times=(1.0, 10.0, 30.0, 40.0))
    assert paths["poles_png"] == tmp_path / "siso-poles.png"
    png = paths["poles_png"].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    poles = json.loads(paths["json"].read_text())["poles"]
    assert poles == [snap.to_json() for snap in snapshots]
    assert len(poles[0]["open_loop"]) == 3 and len(poles[0]["true_loop"]) == 5


def test_divergence_is_detected_and_reported():
    # sigma = 0.01 with |u| <= 0.55 diverged in 10 of 10 runs of the reference
    # (docs/CONTROLLER-SPEC.md 10)
    run = run_siso(SisoCase(seed=1, duration=20.0, noise_std=0.01, u_limit=0.55))
    assert not run.summary["stable"]
    assert run.summary["samples_run"] < run.case.n_samples


def test_bad_case_is_rejected():
    with pytest.raises(ValueError):
        SisoCase(duration=-1.0)


def test_cli_writes_csv_png_json_and_recording(tmp_path, capsys):
    assert main(["siso", "--duration", "12", "--seed", "3", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "tracking RMS" in printed and "siso.json" in printed
    summary = json.loads((tmp_path / "siso.json").read_text())
    assert summary["stable"] and summary["case"]["seed"] == 3
    header = (tmp_path / "siso.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["t", "y", "y_ref", "u", "alpha"] and "b3" in header
    data = np.loadtxt(tmp_path / "siso.csv", delimiter=",", skiprows=1)
    assert data.shape == (600, len(header))
    assert (tmp_path / "siso.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p["sample"] for p in summary["poles"]] == [49, 499, 599]
    rerun = Path(sys.executable).with_name("rerun")
    verify = subprocess.run([str(rerun), "rrd", "verify", str(tmp_path / "siso.rrd")],
                            capture_output=True, text=True, timeout=60)
    assert verify.returncode == 0, verify.stderr


def test_cli_sweep_writes_aggregate(tmp_path):
    assert main(["siso", "--sweep", "2", "--duration", "12", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "siso-sweep.json").read_text())
    assert result["seeds"] == [1, 2] and len(result["runs"]) == 2


@pytest.mark.parametrize("argv", [
    ["siso", "--duration", "-5"],
    ["siso", "--duration", "abc"],
    ["siso", "--sweep", "0"],
    ["bogus"],
])
def test_cli_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "upfc-hil" in capsys.readouterr().err


def test_cli_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit, match="cannot write to output folder"):
        main(["siso", "--duration", "2", "--out", str(blocker / "sub")])


def test_both_plants_implement_the_plant_interface():
    """The drivers step any ``Plant``: the SISO rig and the two-area plant both are one (the
    protocol checks the attributes and methods by name, controller_inputs included)."""
    from emulator.plant import Plant
    from emulator.scenarios import CONDITIONS
    from emulator.siso_rig import SisoRig
    from emulator.two_area import TwoAreaPlant

    assert isinstance(SisoRig(10), Plant)
    assert isinstance(TwoAreaPlant(CONDITIONS["II"], "pi"), Plant)
    assert not isinstance(object(), Plant)

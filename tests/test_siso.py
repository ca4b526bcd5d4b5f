"""The paper's SISO test (Section III-C) over 20 seeds, and its command line."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools.cli import main
from tools.siso import SisoCase, run_siso, sweep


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
    true_poles = np.sort_complex(np.roots([1.0, -2.54, 2.69, -1.05]))
    for run in twenty_seeds["runs"]:
        poles = np.sort_complex(np.array([complex(*p) for p in run["identified_poles"]]))
        assert np.max(np.abs(poles - true_poles)) < 0.01


def test_divergence_is_detected_and_reported():
    # sigma = 0.01 with |u| <= 0.55 diverged in 10 of 10 runs of the reference (SPEC-ST 10)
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

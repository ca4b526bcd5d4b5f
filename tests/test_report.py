"""``upfc-hil report``: every folder kind rendered from files the project's own code wrote."""

import argparse
import json
import math
import re
import shutil
from pathlib import Path
from urllib.parse import unquote

import pytest

from bridge.session import SessionOptions
from controller.process import ControllerOptions, ControllerProcess
from emulator.process import Emulator, EmulatorOptions
from emulator.scenarios import load_scenario
from tools.analysis.report import ReportError, add_arguments, render_report, run
from tools.drivers import batch
from tools.studies import siso

RUN_ID = "report-test"


def _links(report: Path) -> list[Path]:
    """Every image the report embeds, as a path (links are relative to the folder)."""
    targets = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text())
    return [report.parent / unquote(t) for t in targets]


def _assert_links_exist(report: Path) -> list[Path]:
    links = _links(report)
    assert links
    missing = [p for p in links if not p.is_file()]
    assert not missing
    return links


def _emulator_run(out: Path, scenario: str, duration: float) -> None:
    """The emulator's own bookkeeping and ``finish`` without a wire: stats JSON, trajectory and
    recording exactly as the process writes them."""
    emulator = Emulator(EmulatorOptions(scenario=scenario, out=out, prefix="upfc-hil/report",
                                        run_id=RUN_ID, session=SessionOptions(),
                                        duration=duration))
    emulator.open_outputs()
    assert emulator.decoder.decode(b"\x00\x01") is None  # a runt frame: rejected, "size"
    for k in range(emulator.n_steps):
        emulator.plant.u = 0.01 * math.sin(0.1 * k)
        emulator._record(k, 1e-3 * k)
        emulator.plant.step()
        emulator.steps_done += 1
        emulator.timing["wake_jitter"].add(5.0 + k % 7)
        emulator.timing["compute"].add(4.0)
        emulator.deadline.add(k == 3)
    emulator.finish()


def _controller_run(out: Path, cycles: int) -> None:
    controller = ControllerProcess(ControllerOptions(out=out, prefix="upfc-hil/report",
                                                     run_id=RUN_ID, session=SessionOptions()))
    controller.open_outputs()
    for k in range(cycles):
        controller.cycles += 1
        controller.timing["wake_jitter"].add(20.0 + k)
        controller.timing["compute"].add(3.5)
        controller.deadline.add(False)
    controller.stale = 1
    controller.finish()


@pytest.fixture(scope="module")
def realtime_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("realtime")
    _emulator_run(out, "I-A", 0.3)
    _controller_run(out, 15)
    return out


@pytest.fixture(scope="module")
def simulate_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("simulate")
    result = batch.simulate(load_scenario("I-A"), "pi", duration=2.0)
    batch.write_outputs(result, out)
    if not (out / "run.json").exists():  # the owner is adding run.json to write_outputs
        (out / "run.json").write_text(json.dumps(result.summary))
    return out


@pytest.fixture(scope="module")
def siso_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("siso")
    siso.write_outputs(siso.run_siso(siso.SisoCase(duration=2.0)), out)
    return out


def test_realtime_run(realtime_dir):
    text = render_report(realtime_dir).read_text()
    for heading in ("## Real-time run", "### Deadline statistics",
                    "### Rejected frames by reason", "### Trajectory", "## Recordings"):
        assert heading in text
    assert "| scenario | I-A | - |" in text
    assert "| deadline misses / overruns | 1 | 0 |" in text
    assert "| emulator | wake_jitter | 300 |" in text
    assert "| size | 1 | 0 |" in text
    assert "`emulator.rrd`" in text and "`controller.rrd`" in text
    assert f"upfc-hil view {realtime_dir}" in text
    assert [p.name for p in _assert_links_exist(realtime_dir / "report.md")] == [
        "report-trajectory.png"]


def test_siso_emulator_trajectory(tmp_path):
    _emulator_run(tmp_path, "siso", 0.4)
    text = render_report(tmp_path).read_text()
    assert "| scenario | siso |" in text
    assert "No frame was rejected" not in text  # the runt frame is counted
    _assert_links_exist(tmp_path / "report.md")


def test_lockstep_stats_of_two_runs(realtime_dir, tmp_path):
    for role in ("emulator", "controller"):
        stats = json.loads((realtime_dir / f"{role}-stats.json").read_text())
        stats.update(mode="lockstep", run_id=f"{role}-run", realtime_warnings=["no FIFO"])
        (tmp_path / f"{role}-stats.json").write_text(json.dumps(stats))
    text = render_report(tmp_path).read_text()
    assert "## Lockstep run" in text and "no deadlines are counted" in text
    assert "different run ids" in text
    assert "- controller: real-time setup warning: no FIFO" in text


def test_stats_without_percentiles_nor_trajectory(realtime_dir, tmp_path):
    stats = json.loads((realtime_dir / "controller-stats.json").read_text())
    stats["timing"] = {}  # an in-run update: counters only
    (tmp_path / "controller-stats.json").write_text(json.dumps(stats))
    text = render_report(tmp_path).read_text()
    assert "No percentiles in the stats files" in text
    assert "No `emulator-trajectory.npy`" in text
    assert "No frame was rejected" in text


def test_batch_simulation(simulate_dir):
    text = render_report(simulate_dir).read_text()
    assert "## Batch simulation" in text
    assert "Scenario **I-A**, controller **pi**." in text
    assert "| steps | 2000 |" in text
    assert "`run.rrd`" in text
    assert [p.name for p in _assert_links_exist(simulate_dir / "report.md")] == [
        "report-run.png"]


def test_batch_simulation_without_summary(simulate_dir, tmp_path):
    shutil.copy(simulate_dir / "run.csv", tmp_path)
    text = render_report(tmp_path).read_text()
    assert "No `run.json`" in text
    assert "| steps |" not in text
    _assert_links_exist(tmp_path / "report.md")


def test_siso_study_embeds_its_figures(siso_dir, tmp_path):
    shutil.copytree(siso_dir, tmp_path, dirs_exist_ok=True)
    (tmp_path / "siso-poles.png").unlink(missing_ok=True)  # write_outputs is gaining it
    text = render_report(tmp_path).read_text()
    assert "## SISO study" in text
    assert "| seed | 1 |" in text
    assert "| stable | yes |" in text
    assert [p.name for p in _assert_links_exist(tmp_path / "report.md")] == ["siso.png"]
    shutil.copy(tmp_path / "siso.png", tmp_path / "siso-poles.png")
    render_report(tmp_path)
    assert [p.name for p in _links(tmp_path / "report.md")] == ["siso.png", "siso-poles.png"]


def test_table2_study_screenshot_and_every_part(siso_dir, simulate_dir, tmp_path):
    table = "# Table II\n\n| run | damping |\n|---|---|\n| I-A | 7.1 % |"
    (tmp_path / "table2.md").write_text(table + "\n")
    (tmp_path / "figures").mkdir()
    for name in ("b fig.png", "a.png"):
        shutil.copy(siso_dir / "siso.png", tmp_path / "figures" / name)
    shutil.copy(siso_dir / "siso.png", tmp_path / "screenshot.png")
    shutil.copy(simulate_dir / "run.csv", tmp_path)
    text = render_report(tmp_path).read_text()
    assert "## Table II study" in text and table in text
    assert "## Viewer" in text and "## Batch simulation" in text
    links = [p.relative_to(tmp_path).as_posix()
             for p in _assert_links_exist(tmp_path / "report.md")]
    assert links == ["report-run.png", "figures/a.png", "figures/b fig.png", "screenshot.png"]


def test_command_prints_the_path(simulate_dir, capsys):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert run(parser.parse_args([str(simulate_dir)])) == 0
    assert capsys.readouterr().out.strip() == str(simulate_dir / "report.md")


def test_missing_and_empty_folders(tmp_path):
    with pytest.raises(ReportError, match="no run folder"):
        render_report(tmp_path / "absent")
    (tmp_path / "file").write_text("")
    with pytest.raises(ReportError, match="not a folder"):
        render_report(tmp_path / "file")
    with pytest.raises(ReportError, match=r"nothing to report.*emulator-stats\.json.*run\.csv"):
        render_report(tmp_path)
    assert not (tmp_path / "report.md").exists()


@pytest.mark.parametrize(("name", "content", "message"), [
    ("emulator-stats.json", "{\"role\": ", "not valid JSON"),
    ("controller-stats.json", "[1, 2]", "expected a JSON object"),
    ("run.json", "", "not valid JSON"),
    ("siso.json", "{oops}", "not valid JSON"),
    ("run.csv", "t,p78_mw,delta_m_se\n0,400,abc\n", "not a numeric CSV"),
    ("run.csv", "t,p78_mw,delta_m_se\n0,400\n", "columns of data"),
    ("run.csv", "t,p78_mw\n0,400\n", "no column delta_m_se"),
    ("run.csv", "t,p78_mw,delta_m_se\n", "no data rows"),
    ("emulator-trajectory.npy", "not numpy", "not a numpy array file"),
])
def test_malformed_files_are_named(tmp_path, name, content, message):
    (tmp_path / name).write_text(content)
    with pytest.raises(ReportError, match=re.escape(name) + ".*" + message):
        render_report(tmp_path)

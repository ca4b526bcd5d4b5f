"""Test campaigns: the declaration checked, the criteria judged against the studies' own
figures, a bad law failing with the JUnit file naming its case (read by junitparser, a
JUnit library), a resumed campaign running nothing again, lockstep cases equal to batch."""

import json
import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from junitparser import Error, Failure, JUnitXml, Skipped

from tools.campaigns.cases import run_case
from tools.campaigns.compare import compare
from tools.campaigns.criteria import judge_case
from tools.campaigns.runner import campaign_setting, run_campaign
from tools.campaigns.spec import (
    CampaignError,
    Limit,
    load_campaign,
    parse_campaign,
)
from tools.cli import main
from tools.studies.engine import EngineSpec

ROOT = Path(__file__).resolve().parents[1]
ONE_WORKER = EngineSpec(workers=1, progress=False)
SMALL = {"name": "small", "duration_s": 12.0,
         "cases": {"conditions": ["I"], "disturbances": ["A"]},
         "impairments": {"clean": {}, "delay-50ms": {"delay_ms": 50},
                         "delay-150ms": {"delay_ms": 150}},
         "modes": {"batch": {}},
         "criteria": {"damping_ratio": {"min": 0.05}, "rms_ratio": {"max": 1.0},
                      "delay_margin_s": {"min": 0.05}, "law_failures": {"max": 0}}}
RAISING_LAW = '''
class Raising:
    def step(self, y, y_ref, u_applied, measurement):
        raise RuntimeError("broken on purpose")
    def reset(self):
        pass

def make():
    return Raising()
'''


def test_the_benchmark_campaign_declares_what_the_readme_says():
    spec = load_campaign(ROOT / "campaigns" / "damping-benchmark.toml")
    cases = spec.cases()
    assert len(spec.points) == 16 and len(spec.disturbances) == 7
    assert [i.name for i in spec.impairments] == ["clean", "delay-50ms", "delay-150ms",
                                                  "loss-1pct"]
    assert sum(c.mode == "batch" for c in cases) == 16 * 7 * 4
    assert {c.mode for c in cases} == {"batch", "lockstep", "realtime"}
    assert spec.impairments[3].loss == 0.01 and spec.impairments[3].meas_loss == 0.01


@pytest.mark.parametrize(("change", "message"), [
    ({"colour": 1}, "unknown campaign fields"),
    ({"criteria": {"damping": {"min": 0.1}}}, "unknown; criteria"),
    ({"criteria": {"damping_ratio": {"above": 0.1}}}, "give {min = X}"),
    ({"criteria": {"deadline_misses": {"max": "floor"}}}, "no such mode"),
    ({"criteria": {"rms_ratio": {"max": "floor"}}}, "deadline_misses' max only"),
    ({"impairments": {"clean": {}}, "criteria": {"delay_margin_s": {"min": 0.05}}},
     "needs at least two impairments"),
    ({"impairments": {"x": {"loss": 1.0}}}, "not a number in [0, 1)"),
    ({"impairments": {"x": {"delay": 5}}}, "unknown fields ['delay']"),
    ({"modes": {"hil": {}}}, "unknown modes"),
    ({"modes": {"lockstep": {"points": ["III"]}}}, "not among I"),
    ({"cases": {"conditions": ["V"]}}, "not among I, II, III, IV"),
    ({"cases": {"grid": {"p78_mw": [300]}}}, "give {p78_mw"),
    ({"cases": {"disturbances": ["Z"]}}, "not among A"),
    ({"duration_s": 3}, "not a number in [5, 3600]"),
])
def test_a_campaign_with_a_mistake_is_refused_naming_it(change, message):
    with pytest.raises(CampaignError, match=re.escape(message)):
        parse_campaign({**SMALL, **change})


def test_a_scenario_file_is_a_case_of_its_own(tmp_path):
    """Its condition, events, ambient excitation and duration, under every impairment; the
    baseline runs it too; a file that is missing or not a scenario is refused."""
    (tmp_path / "fault.json").write_text(json.dumps({
        "name": "two-faults", "condition": {"p78_mw": 350, "tie_km": 250},
        "ambient": {"seed": 2}, "duration_s": 12.0,
        "events": [{"kind": "fault", "type": "slg", "bus": 7, "start_s": 1.0, "cycles": 4},
                   {"kind": "fault", "type": "3ph", "bus": 8, "start_s": 2.0,
                    "cycles": 3}]}))
    (tmp_path / "c.toml").write_text(
        'name = "files"\n[cases]\nconditions = ["I"]\ndisturbances = ["A"]\n'
        'scenarios = ["fault.json"]\n[impairments.clean]\n[impairments.d50]\n'
        'delay_ms = 50\n[modes.batch]\n[criteria]\ndamping_ratio = {min = 0.0}\n')
    spec = load_campaign(tmp_path / "c.toml")
    assert [c.name for c in spec.cases()] == ["batch.I.A.clean", "batch.I.A.d50",
                                              "batch.two-faults.scenario.clean",
                                              "batch.two-faults.scenario.d50"]
    case = spec.cases()[2]
    assert case.duration_s == 12.0 and case.scenario()["ambient"] == {"seed": 2}
    result = run_campaign(spec, "pi+pod", tmp_path / "out", engine=ONE_WORKER,
                          say=lambda _: None)
    assert result.ran == 6  # four cases and two baseline runs
    row = result.rows[result.keys["batch.two-faults.scenario.clean"]]
    assert row["status"] == "ok" and row["damping_ratio"] is not None
    assert len(row["signals"]["t"]) == 600  # its own 12 s
    assert row["rms_ratio"] is not None
    (tmp_path / "c.toml").write_text((tmp_path / "c.toml").read_text().replace(
        "fault.json", "nowhere.json"))
    with pytest.raises(CampaignError, match="cannot read scenario file"):
        load_campaign(tmp_path / "c.toml")
    (tmp_path / "bad.json").write_text(json.dumps({"name": "x", "colour": 1}))
    with pytest.raises(CampaignError, match="unknown scenario fields"):
        parse_campaign({**SMALL, "cases": {"scenarios": ["bad.json"]}}, tmp_path)


def test_the_law_under_test_is_a_setting_or_a_law():
    assert campaign_setting("pi+st") == "pi+st"
    assert campaign_setting("pod") == "pi+pod"
    assert campaign_setting("examples/gain_law.py:make") == "pi+examples/gain_law.py:make"
    with pytest.raises(ValueError, match="neither a setting nor a law"):
        campaign_setting("no_such_module:make")


def test_a_case_reads_the_figures_the_table_ii_study_reads():
    """Table II's pi+st at I-A (docs/MEASUREMENTS.md: 9.95 %), pi's at -1.22 %: 20 s runs,
    the window from 0.5 s after the fault."""
    spec = parse_campaign({**SMALL, "duration_s": 20.0})
    case = spec.cases()[0]
    st = run_case({"case": case, "setting": "pi+st", "law_params": {}, "key": "a"})
    pi = run_case({"case": case, "setting": "pi", "law_params": {}, "key": "b"})
    assert st["status"] == pi["status"] == "ok"
    assert st["damping_ratio"] == pytest.approx(0.0995, abs=0.003)
    assert pi["damping_ratio"] == pytest.approx(-0.0122, abs=0.001)
    assert st["p78_rms_mw"] < 0.5 * pi["p78_rms_mw"]
    assert pi["settling_s"] == math.inf  # unstable: it never settles
    assert 0.0 < st["settling_s"] < 20.0 and 0 <= st["saturated_share"] < 1
    assert pi["control_effort"] == 0.0 < st["control_effort"]
    assert len(st["signals"]["t"]) == 1000  # 20 s at 50 Hz


def test_a_judgment_passes_fails_or_is_not_applicable():
    spec = parse_campaign(SMALL)
    case = spec.cases()[0]
    row = {"status": "ok", "damping_ratio": 0.04, "wall_s": 1.0}
    limit = Limit("damping_ratio", "min", 0.05)
    assert judge_case(limit, case, row, None).outcome == "failed"
    assert judge_case(limit, case, {**row, "damping_ratio": 0.06}, None).outcome == "passed"
    lost = {"status": "lost", "reason": "lost synchronism by t = 3.00 s"}
    assert judge_case(limit, case, row, lost).outcome == "skipped"
    assert judge_case(limit, case, {**lost, "law_failures": 0}, None).outcome == "failed"
    skipped = {"status": "skipped", "reason": "no power-flow solution"}
    assert judge_case(limit, case, skipped, None).outcome == "skipped"
    assert judge_case(limit, case, None, None).outcome == "error"


def test_a_campaign_judges_writes_junit_and_resumes(tmp_path):
    spec = parse_campaign(SMALL)
    result = run_campaign(spec, "pi+st", tmp_path, engine=ONE_WORKER, say=lambda _: None)
    assert result.ran == 4  # three cases and pi's baseline run
    by = {(j.subject, j.criterion): j for j in result.judgments}
    assert by[("batch.I.A.clean", "damping_ratio")].outcome == "passed"
    assert by[("batch.I.A.clean", "rms_ratio")].value < 0.5
    margin = by[("batch.I.A", "delay_margin_s")]
    assert margin.outcome == "passed" and margin.value in (0.05, 0.15)
    xml = JUnitXml.fromfile(str(tmp_path / "junit.xml"))
    cases = [case for suite in xml for case in suite]
    assert len(cases) == 3 * 3 + 1  # (case x criterion) and the group's margin
    assert xml.tests == len(result.judgments)
    failing = {(c.classname, c.name) for c in cases
               if any(isinstance(r, Failure | Error) for r in c.result)}
    assert failing == {(f"small.{j.subject}", j.criterion) for j in result.judgments
                       if j.outcome in ("failed", "error")}
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["passed"] == result.passed and results["law"] == "pi+st"
    again = run_campaign(spec, "pi+st", tmp_path, engine=ONE_WORKER, say=lambda _: None)
    assert again.ran == 0
    assert [j.value for j in again.judgments] == [j.value for j in result.judgments]
    table = compare([tmp_path])
    passed = sum(j.outcome == "passed" for j in result.judgments
                 if j.criterion == "damping_ratio")
    assert f"| damping_ratio | batch | damping_ratio >= 0.05 | {passed}/3, worst " in table


def test_a_bad_law_fails_its_criteria_and_the_junit_file_names_the_case(tmp_path):
    law = tmp_path / "raising.py"
    law.write_text(RAISING_LAW)
    campaign = tmp_path / "c.toml"
    campaign.write_text(
        'name = "bad"\nduration_s = 10.0\n[cases]\nconditions = ["II"]\n'
        'disturbances = ["A"]\n[modes.batch]\n[criteria]\ndamping_ratio = {min = 0.03}\n'
        'law_failures = {max = 0}\n')
    code = main(["campaign", str(campaign), "--law", f"{law}:make", "--out",
                 str(tmp_path / "out"), "--workers", "1", "--quiet"])
    assert code == 1
    xml = JUnitXml.fromfile(str(tmp_path / "out" / "junit.xml"))
    failed = {(c.classname, c.name): c for suite in xml for c in suite
              if any(isinstance(r, Failure) for r in c.result)}
    assert set(failed) == {("bad.batch.II.A.clean", "law_failures"),
                           ("bad.batch.II.A.clean", "damping_ratio")}
    (failure,) = failed[("bad.batch.II.A.clean", "law_failures")].result
    assert "law_failures = 500" in failure.message  # every sample of 10 s raised
    report = (tmp_path / "out" / "report.html").read_text()
    assert "FAIL: bad under" in report and "batch.II.A.clean" in report


def test_a_setting_without_a_law_is_not_applicable_in_lockstep(tmp_path):
    spec = parse_campaign({**SMALL, "modes": {"lockstep": {"impairments": ["clean"]}},
                           "criteria": {"damping_ratio": {"min": 0.0}}})
    result = run_campaign(spec, "pi", tmp_path, engine=ONE_WORKER, say=lambda _: None)
    (judgment,) = result.judgments
    assert judgment.outcome == "skipped" and "no law for a controller process" in \
        judgment.message
    xml = JUnitXml.fromfile(str(tmp_path / "junit.xml"))
    (case,) = [c for suite in xml for c in suite]
    assert isinstance(case.result[0], Skipped)


@pytest.mark.slow
def test_lockstep_cases_equal_their_batch_runs(tmp_path):
    """The same case in batch and as the two processes in lockstep: the same figures (the
    emulator's trajectory is batch's bit for bit), at 1 % loss on both paths too."""
    spec = parse_campaign({
        **SMALL, "duration_s": 8.0,
        "impairments": {"clean": {}, "loss": {"loss": 0.01, "meas_loss": 0.01, "seed": 3}},
        "modes": {"batch": {}, "lockstep": {}}, "criteria": {"damping_ratio": {"min": 0.0}}})
    result = run_campaign(spec, "pi+pod", tmp_path, engine=ONE_WORKER, say=lambda _: None)
    rows = {name: result.rows[key] for name, key in result.keys.items()}
    for impairment in ("clean", "loss"):
        batch, lockstep = rows[f"batch.I.A.{impairment}"], rows[f"lockstep.I.A.{impairment}"]
        assert lockstep["status"] == "ok", lockstep["reason"]
        for column in ("p78_mw", "u"):
            np.testing.assert_array_equal(lockstep["signals"][column], batch["signals"][column])
        # the emulator's clock and batch's time column differ in the last bit (1e-15 s), which
        # the mode's fit over time carries into the figures' last digits
        for name in ("damping_ratio", "p78_rms_mw", "control_effort", "settling_s"):
            assert lockstep[name] == pytest.approx(batch[name], rel=1e-9), (impairment, name)
        assert (Path(lockstep["folder"]) / "emulator.rrd").exists()
    assert rows["batch.I.A.loss"]["p78_rms_mw"] != rows["batch.I.A.clean"]["p78_rms_mw"]


def test_the_example_acceptance_tests_run_under_pytest(tmp_path):
    """examples/test_my_law.py through the upfc_case fixture of the installed plugin."""
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(ROOT / "examples" / "test_my_law.py"), "--basetemp",
                           str(tmp_path / "t")], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 passed" in done.stdout


def test_a_campaign_stopped_by_sigterm_leaves_its_reports_and_resumes(tmp_path):
    """SIGTERM while the batch cases run: exit 130, the reports written from what finished,
    and the same command then runs only the cases not done."""
    campaign = tmp_path / "c.toml"
    campaign.write_text(
        'name = "stopped"\nduration_s = 10.0\n[cases]\nconditions = ["I", "II", "III", "IV"]\n'
        'disturbances = ["A", "B", "C", "D", "E", "F", "G"]\n[modes.batch]\n'
        '[criteria]\ndamping_ratio = {min = 0.0}\n')
    out = tmp_path / "out"
    command = [sys.executable, "-m", "tools.cli", "campaign", str(campaign), "--law", "pi+pod",
               "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        journal = out / "journal.jsonl"
        deadline = time.monotonic() + 120
        while not (journal.exists() and journal.read_text().count("\n") >= 2):
            assert time.monotonic() < deadline and proc.poll() is None, "no case finished"
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    results = json.loads((out / "results.json").read_text())
    assert results["interrupted"] and not results["passed"]
    done = results["ran"]
    assert 2 <= done < 28 * 2  # 28 cases and their 28 baseline runs
    assert JUnitXml.fromfile(str(out / "junit.xml")).tests == 28
    assert (out / "report.html").read_text().startswith("<!DOCTYPE html>")
    finished = {json.loads(line)["key"] for line in journal.read_text().splitlines()}
    assert len(finished) == done
    again = run_campaign(load_campaign(campaign), "pi+pod", out, engine=ONE_WORKER,
                         say=lambda _: None)
    assert again.ran == 56 - done
    assert not again.interrupted and len(again.judgments) == 28

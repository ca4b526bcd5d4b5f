"""A run that explains itself: durations in their units, the verdict on hand-made stats (healthy,
each problem, no floor, the floor's margin), this machine's floor file (always the temporary
one: UPFC_HIL_FLOOR_FILE), the summary's figures, the live status line, run-summary.json and
``upfc-hil stats`` on a folder of hand-written stats files."""

import copy
import io
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from bridge.floor import FLOOR_FILE_ENV, first_floor, floor_path, last_floor, record_floor
from bridge.run_folder import RUN_SUMMARY
from bridge.summary import (
    SUPERVISED_ENV,
    duration_text,
    print_summary,
    status_line,
    supervised,
    verdict,
)
from tools.cli import main
from tools.drivers.pair import LiveStatus, report

ROOT = Path(__file__).resolve().parents[1]
FLOOR = {"cpu": 0, "seconds": 30.0, "period_s": 0.001, "wakeups": 30000, "late_over_500_us": 6,
         "wake_late_us": {"p99_us": 0.5, "p99.9_us": 18.0, "max_us": 978.2},
         "steal_ms": {"cpu0": 10.0}, "realtime_warnings": []}
"""12 late wake-ups a minute: a one-minute run may have 3 x 12 + 6 = 42 overruns."""


@pytest.fixture(autouse=True)
def floor_file(tmp_path, monkeypatch) -> Path:
    """Never the real cache in the home folder."""
    path = tmp_path / "floor" / "platform-floor.json"
    monkeypatch.setenv(FLOOR_FILE_ENV, str(path))
    return path


def _series(p50: float, p99: float, p999: float, top: float) -> dict:
    return {"count": 100, "mean_us": p50, "max_us": top, "p50_us": p50, "p90_us": p50,
            "p99_us": p99, "p99.9_us": p999}


def _frames(**rejected: int) -> dict:
    reasons = {"size": 0, "magic": 0, "duplicate": 0, "out_of_order": 0, **rejected}
    return {"accepted": 3000, "gaps": 0, "rejected": reasons,
            "rejected_total": sum(reasons.values()), "stale": 2}


def _stats() -> dict[str, dict]:
    """A healthy one-minute real-time I-A run."""
    emulator = {
        "role": "emulator", "run_id": "hand", "scenario": "I-A", "mode": "realtime",
        "dt_s": 0.001, "steps_planned": 60000, "steps": 60000, "plant_time_s": 60.0,
        "controls_applied": 2990, "measurements_published": 60000,
        "deadline": {"cycles": 60000, "misses": 42, "miss_rate": 42 / 60000,
                     "longest_miss_run": 3},
        "overrun_policy": {"max_catchup_steps": 5, "reanchors": 0, "steps_skipped": 0},
        "watchdog": {"periods": 3, "trips": 0},
        "last_output": {"name": "P78 (MW)", "value": 412.3},
        "timing": {"wake_jitter": _series(0.2, 27.0, 1200.0, 4463.0),
                   "compute": _series(215.0, 297.0, 507.0, 5425.0),
                   "loop_latency": _series(1092.0, 3170.0, 9757.0, 1_200_000.0),
                   "control_age": _series(812.0, 926.0, 1680.0, 2160.0)},
        "frames": _frames(), "stopped_by": "end", "realtime_warnings": []}
    controller = {
        "role": "controller", "run_id": "hand", "mode": "realtime", "ts_s": 0.02,
        "deadline_s": 0.002, "cycles": 3000, "controls_published": 2995,
        "deadline": {"cycles": 3000, "misses": 1, "miss_rate": 1 / 3000,
                     "longest_miss_run": 1},
        "timing": {"wake_jitter": _series(11.0, 54.0, 345.0, 432.0),
                   "compute": _series(84.0, 117.0, 161.0, 375.0),
                   "measurement_age": _series(291.0, 514.0, 1960.0, 2880.0)},
        "frames": {**_frames(), "late_samples": 6}, "rephases": 10, "stopped_by": "end",
        "realtime_warnings": []}
    return {"emulator": emulator, "controller": controller}


@pytest.mark.parametrize(("us", "text"), [
    (0.219, "0.2 us"), (27.0, "27 us"), (812.4, "812 us"), (999.7, "1.00 ms"),
    (3170.0, "3.17 ms"), (97_570.0, "97.6 ms"), (1_200_000.0, "1.20 s"), (None, "-"),
    (float("nan"), "-")])
def test_durations_take_the_unit_their_magnitude_asks_for(us, text):
    assert duration_text(us) == text


def test_a_run_within_the_floor_is_healthy():
    judged = verdict(_stats(), FLOOR)
    assert judged.healthy and judged.timing_judged and not judged.problems
    assert judged.line() == "healthy"
    assert judged.figures["floor_late_wakeups_per_minute"] == 12.0
    assert judged.figures["emulator"]["overruns_per_minute"] == 42.0
    assert judged.figures["emulator"]["allowed_per_minute"] == 42.0


def _set(path: str, value):
    """A change to the healthy stats: ``role.key.key`` set to ``value``."""
    def change(stats: dict[str, dict]) -> None:
        *keys, last = path.split(".")
        target = stats
        for key in keys:
            target = target[key]
        target[last] = value
    return change


@pytest.mark.parametrize(("change", "what", "fix"), [
    (_set("emulator.deadline.misses", 43), "emulator overruns: 43/min", "--rt-priority 80"),
    (_set("controller.deadline.misses", 300), "controller deadline misses: 300/min",
     "--pin --mlock"),
    (_set("emulator.watchdog.trips", 2), "the watchdog tripped 2 times", "check the link"),
    (_set("emulator.frames", _frames(magic=3, size=1)), "rejected 4 frames (size 1, magic 3)",
     "another process is publishing on this prefix"),
    (_set("controller.frames", _frames(duplicate=2)), "the controller rejected 2 frames",
     "the link repeats or reorders frames"),
    (_set("emulator.overrun_policy", {"max_catchup_steps": 5, "reanchors": 2,
                                      "steps_skipped": 17}),
     "re-anchored 2 times, skipping 17 steps", "--rt-priority 80"),
    (_set("emulator.last_output", {"name": "P78 (MW)", "value": float("nan")}),
     "the plant diverged: last P78 (MW) = nan", "--controller pi"),
    (_set("emulator.last_output", {"name": "y", "value": -3e4}), "the plant diverged",
     "--controller pi"),
    (_set("emulator.steps", 1234), "the emulator stopped at step 1234 of 60000",
     "ended early"),
    (_set("controller.controls_published", 2800), "the controller answered 93.3 % of 3000",
     "--rt-priority 80"),
])
def test_each_problem_is_named_with_its_fix(change, what, fix):
    stats = _stats()
    change(stats)
    judged = verdict(stats, FLOOR)
    assert not judged.healthy
    assert len(judged.problems) == 1, judged.problems
    found_what, found_fix = judged.problems[0]
    assert what in found_what and fix in found_fix
    assert what in judged.line() and fix in judged.line()


@pytest.mark.parametrize(("code", "fix"), [(1, "see its error above"), (3, "--wait-peer"),
                                           (4, "full disk"), (-9, "killed")])
def test_a_child_that_exited_non_zero_is_a_problem(code, fix):
    judged = verdict(_stats(), FLOOR, exit_codes={"emulator": 0, "controller": code})
    (what, found_fix), = judged.problems
    assert what == f"the controller exited with code {code}" and fix in found_fix
    assert verdict(_stats(), FLOOR, exit_codes={"emulator": 0, "controller": -2}).healthy


def test_what_is_not_a_problem():
    stats = _stats()
    # stopped by Ctrl-C: fewer steps than planned is no early end
    _set("emulator.steps", 1234)(stats)
    _set("emulator.stopped_by", "SIGINT")(stats)
    # a plant that never catches up re-anchors at each overrun: judged as overruns
    _set("emulator.overrun_policy", {"max_catchup_steps": 0, "reanchors": 5,
                                     "steps_skipped": 5})(stats)
    del stats["emulator"]["last_output"]  # older stats: no divergence check, no failure
    assert verdict(stats, FLOOR).healthy


def test_refused_real_time_set_up_is_the_fix_for_overruns():
    stats = _stats()
    _set("emulator.deadline.misses", 500)(stats)
    _set("emulator.realtime_warnings", ["SCHED_FIXO 80 refused (denied)"])(stats)
    (_, fix), = verdict(stats, FLOOR).problems
    assert "SCHED_FIXO 80 refused" in fix and "privileges" in fix


def test_the_allowance_keeps_one_stall_from_failing_a_short_run():
    stats = _stats()
    _set("emulator.deadline", {"cycles": 5000, "misses": 6, "miss_rate": 6 / 5000,
                               "longest_miss_run": 6})(stats)  # 5 s, one stall: 72/min
    assert verdict(stats, FLOOR).healthy
    _set("emulator.deadline.misses", 10)(stats)
    assert not verdict(stats, FLOOR).healthy


def test_without_a_floor_timing_is_not_judged_but_the_rest_is():
    stats = _stats()
    _set("emulator.deadline.misses", 5000)(stats)
    judged = verdict(stats, None)
    assert judged.healthy and not judged.timing_judged
    assert "timing not judged: no platform floor recorded" in judged.line()
    _set("emulator.watchdog.trips", 1)(stats)
    judged = verdict(stats, None)
    assert not judged.healthy and not judged.timing_judged
    assert [what for what, _ in judged.problems] == [
        "the watchdog tripped once (no valid control for 3 controller periods: PI alone "
        "meanwhile)"]
    assert not verdict(_stats(), {"seconds": 30.0}).timing_judged  # a floor without counts


def test_lockstep_and_missing_stats():
    stats = copy.deepcopy(_stats())
    for s in stats.values():
        s["mode"] = "lockstep"
    stats["emulator"]["deadline"]["misses"] = 5000
    judged = verdict(stats, FLOOR)
    assert judged.healthy and not judged.timing_judged and "lockstep" in judged.timing_note
    empty = verdict({}, FLOOR, exit_codes={"emulator": 1, "controller": 0})
    assert [what for what, _ in empty.problems] == ["no stats file was written",
                                                    "the emulator exited with code 1"]


def test_one_process_alone_is_judged_on_what_it_has():
    stats = _stats()
    assert verdict({"emulator": stats["emulator"]}, FLOOR).healthy
    controller = stats["controller"]
    assert verdict({"controller": controller}, FLOOR).figures["controller"][
        "answered_share"] == 2995 / 3000


def test_the_floor_is_kept_per_machine(floor_file, monkeypatch, tmp_path):
    assert last_floor() is None
    assert record_floor(FLOOR) == floor_file
    found = last_floor()
    assert found is not None
    assert {k: found[k] for k in FLOOR} == FLOOR
    assert found["hostname"] == socket.gethostname() and found["recorded_at"]
    floor_file.write_text(json.dumps({**found, "hostname": "another-host"}))
    assert last_floor() is None  # a shared home: another machine's floor
    floor_file.write_text("{not json")
    assert last_floor() is None
    monkeypatch.delenv(FLOOR_FILE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert floor_path() == (tmp_path / "cache" / "upfc-hil"
                            / f"platform-floor-{socket.gethostname()}.json")


def test_a_first_run_measures_and_records_a_short_floor_that_its_verdict_names(floor_file):
    measured: list[float] = []

    def measure(seconds: float) -> dict:
        measured.append(seconds)
        return {**FLOOR, "seconds": seconds}

    said: list[str] = []
    assert first_floor(0.0, measure, said.append) is None and not measured  # 0: not
    floor = first_floor(5.0, measure, said.append)
    assert measured == [5.0] and "measuring one for 5 s" in said[0]
    assert floor is not None and last_floor() is not None  # recorded for the next runs
    assert first_floor(5.0, measure, said.append) == last_floor() and measured == [5.0]
    judged = verdict(_stats(), floor)
    assert judged.timing_judged and judged.healthy
    assert "timing judged against a 5 s platform floor this machine's first run measured" \
        in judged.headline()
    assert "timing judged" not in verdict(_stats(), FLOOR).headline()  # make bench's


def test_a_floor_that_cannot_be_recorded_still_serves_its_run(floor_file):
    floor_file.parent.write_text("a file where the folder would be")  # mkdir fails, as root too
    said: list[str] = []
    floor = first_floor(2.0, lambda s: {**FLOOR, "seconds": s}, said.append)
    assert "the floor holds for this run only" in said[-1] and last_floor() is None
    assert floor is not None and verdict(_stats(), floor).timing_judged


def test_a_floor_that_cannot_be_measured_leaves_the_run_unjudged(floor_file):
    def broken(seconds: float) -> dict:
        raise subprocess.CalledProcessError(1, ["python", "-m", "tools.bench.floor"])

    said: list[str] = []
    assert first_floor(5.0, broken, said.append) is None and last_floor() is None
    assert "the floor could not be measured" in said[-1] and "not judged" in said[-1]


def test_the_summary_shows_the_figures_and_the_verdict():
    stats = _stats()
    _set("emulator.watchdog.trips", 2)(stats)
    out = io.StringIO()
    print_summary(stats, verdict(stats, FLOOR), file=out)
    text = out.getvalue()
    for figure in ("60000 of 60000", "42 (0.07 %)", "2990 of 3000", "2995 of 3000",
                   "P78 (MW) 412.3", "812 us", "3.17 ms", "1.20 s", "9.76 ms", "0.2 us",
                   "controller measurement age", "verdict: 1 problem",
                   "the watchdog tripped 2 times", "fix: check the link"):
        assert figure in text, figure
    assert "e+0" not in text
    assert text.count("\n") < 40
    alone = io.StringIO()
    controller = {"controller": stats["controller"]}
    print_summary(controller, verdict(controller, None), file=alone)
    assert "emulator" not in alone.getvalue() and "2995 of 3000" in alone.getvalue()


def test_the_status_line_uses_what_there_is():
    stats = _stats()
    line = status_line(stats, 60.0)
    assert line == ("plant 60.0 / 60 s  overruns 42  misses 1  watchdog trips 0  "
                    "P78 (MW) 412.3")
    assert status_line({"emulator": {"plant_time_s": 1.5, "deadline": {}}}, 5.0) == (
        "plant 1.5 / 5 s")


def test_the_live_line_reads_this_runs_files_only(tmp_path):
    stream = io.StringIO()
    live = LiveStatus(tmp_path, "hand", 60.0, stream)
    live.refresh(100.0)
    assert stream.getvalue() == ""  # not started yet: nothing shown
    stats = _stats()
    (tmp_path / "emulator-stats.json").write_text(json.dumps(stats["emulator"]))
    (tmp_path / "controller-stats.json").write_text('{"role": "contr')  # unreadable
    live.refresh(100.5)
    assert stream.getvalue() == ""  # within the second: not read again
    live.refresh(101.0)
    assert stream.getvalue().startswith("\rplant 60.0 / 60 s  overruns 42  watchdog")
    live.clear()
    assert stream.getvalue().endswith("\r\x1b[K")
    other = io.StringIO()
    LiveStatus(tmp_path, "another-run", 60.0, other).refresh(100.0)
    assert other.getvalue() == ""  # an earlier run's files are not this run's


def test_the_supervisor_flag(monkeypatch):
    monkeypatch.setenv(SUPERVISED_ENV, "1")
    assert supervised()
    monkeypatch.delenv(SUPERVISED_ENV)
    assert not supervised()


def _write_run(folder: Path, roles=("emulator", "controller")) -> dict[str, dict]:
    folder.mkdir(parents=True, exist_ok=True)
    stats = _stats()
    for role in roles:
        (folder / f"{role}-stats.json").write_text(json.dumps(stats[role]))
    return stats


def test_the_supervisor_writes_the_verdict_beside_the_stats(tmp_path, capsys):
    _write_run(tmp_path)
    record_floor(FLOOR)
    report(tmp_path, "hand", {"emulator": 0, "controller": 3}, quiet=True)
    assert capsys.readouterr().out == ""
    written = json.loads((tmp_path / RUN_SUMMARY).read_text())
    assert written["exit_codes"] == {"emulator": 0, "controller": 3}
    assert written["floor"]["late_over_500_us"] == 6
    assert not written["verdict"]["healthy"] and written["verdict"]["timing_judged"]
    assert written["verdict"]["problems"][0]["what"] == "the controller exited with code 3"
    report(tmp_path, "another-run", {"emulator": 0, "controller": 0}, quiet=False)
    assert "no stats files in" in capsys.readouterr().out  # an earlier run's files: not its


def _stats_command(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", "stats", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, env=os.environ.copy())


def test_stats_command_prints_the_summary_and_the_verdict(tmp_path):
    _write_run(tmp_path)
    (tmp_path / RUN_SUMMARY).write_text(json.dumps({"run_id": "hand", "floor": FLOOR,
                                                    "exit_codes": {"emulator": 0,
                                                                   "controller": 1}}))
    done = _stats_command(str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "812 us" in done.stdout and "verdict: 1 problem" in done.stdout
    assert "the controller exited with code 1" in done.stdout  # as the supervisor judged
    done = _stats_command(str(tmp_path), "--json")
    assert done.returncode == 0, done.stderr
    printed = json.loads(done.stdout)
    assert set(printed) == {"emulator", "controller", "verdict", "addon"}
    assert printed["verdict"]["timing_judged"] and not printed["verdict"]["healthy"]


def test_stats_command_on_one_stats_file_or_none(tmp_path, capsys):
    alone, empty = tmp_path / "alone", tmp_path / "empty"
    _write_run(alone, roles=("controller",))
    empty.mkdir()
    assert main(["stats", str(alone)]) == 0
    assert "verdict: healthy; timing not judged: no platform floor" in capsys.readouterr().out
    assert main(["stats", str(alone), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"]["healthy"]
    assert main(["stats", str(empty)]) == 2
    assert "no emulator-stats.json or controller-stats.json" in capsys.readouterr().err

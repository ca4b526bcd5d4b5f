"""Sweeps: the spec, the points and their identity, a point against its Table II row, failure
rows, resume, Ctrl-C, and the same sweep on a separate Dask scheduler with two workers."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tools.studies import sweep as sweep_module
from tools.studies.engine import EngineSpec
from tools.studies.runs import StudyRun, study_row
from tools.studies.sweep import evaluate_point, read_journal, run_sweep
from tools.studies.sweep_spec import (
    DEFAULT_PARAMS,
    SweepPoint,
    SweepSpecError,
    cases,
    parse_spec,
    point_key,
    points,
)

SMALL = {"name": "small", "baseline": "pi",
         "axes": {"p78_mw": [210, 400], "tie_km": [250, 600], "setting": ["pi", "pi+st-warm"]},
         "run": {"window_s": 4.0}}
"""Eight points, two of which (400 MW over 600 km) have no power-flow solution."""
FIGURES = ("status", "reason", "freq_hz", "damping_ratio", "snr_db", "p78_rms_mw",
           "rms_ratio", "saturated_share", "simulated_s")


def _point(**params) -> SweepPoint:
    full = {**DEFAULT_PARAMS, **params}
    run = {"dt": 1e-3, "window_delay_s": 0.5, "window_s": 4.0}
    return SweepPoint(tuple(full.items()), tuple(run.items()), point_key(full, run, "test"))


@pytest.mark.parametrize(("change", "message"), [
    ({"axes": {"p78": [1]}}, "unknown axes"),
    ({"axes": {"p78_mw": [-5]}}, "out of range"),
    ({"axes": {"disturbance": ["Z"]}}, "is not one of"),
    ({"axes": {"setting": ["pi", "pi+magic"]}}, "law 'magic'"),
    ({"axes": {"setting": ["pi", "magic"]}}, "is not one of"),
    ({"axes": {"tie_km": {"min": 300, "max": 200, "num": 3}}}, "must be below"),
    ({"axes": {"tie_km": {"min": 200, "max": 300}}}, "needs num"),
    ({"sampling": "lhs"}, "needs points"),
    ({"sampling": "sobol"}, "grid' or 'lhs"),
    ({"baseline": "none"}, "not one of the settings"),
    ({"run": {"window_s": 1.0}}, "at least 2 s"),
    ({"figures": {"value": "speed"}}, "value must be one of"),
    ({"extra": 1}, "unknown sweep fields"),
])
def test_a_bad_spec_is_refused_with_the_field_named(change, message):
    with pytest.raises(SweepSpecError, match=message):
        parse_spec({**SMALL, **change})


def test_grid_and_latin_hypercube_point_counts():
    grid = parse_spec({"axes": {"p78_mw": {"min": 200, "max": 400, "num": 3},
                                "disturbance": ["A", "G"], "seed": [1, 2],
                                "setting": ["pi", "pi+st-warm", "pi+pod"]}})
    assert len(cases(grid)) == 3 * 2 * 2
    assert len(points(grid, "v")) == 12 * 3
    lhs = parse_spec({"sampling": "lhs", "points": 50, "lhs_seed": 4,
                      "axes": {"p78_mw": {"min": 200, "max": 400}, "tie_km": [250, 400],
                               "setting": ["pi", "pi+st-warm"]}})
    drawn = cases(lhs)
    assert len(drawn) == 50
    p78 = sorted(c["p78_mw"] for c in drawn)
    # one draw in each of the 50 strata of [200, 400]
    assert all(200 + 4 * k <= v < 200 + 4 * (k + 1) for k, v in enumerate(p78))
    assert {c["tie_km"] for c in drawn} == {250.0, 400.0}
    assert cases(lhs) == drawn, "the sample is the seed's"


def test_a_point_is_identified_by_its_parameters_run_settings_and_version():
    spec = parse_spec(SMALL)
    keys = [p.key for p in points(spec, "1.0")]
    assert len(set(keys)) == len(keys) == 8
    assert keys == [p.key for p in points(spec, "1.0")]
    assert not set(keys) & {p.key for p in points(spec, "1.1")}
    longer = parse_spec({**SMALL, "run": {"window_s": 5.0}})
    assert not set(keys) & {p.key for p in points(longer, "1.0")}


@pytest.mark.parametrize(("setting", "sweep_setting"),
                         [("pi", "pi"), ("pi+st", "pi+st-warm"), ("pi+st-fixed", "pi+st-fixed"),
                          ("pi+pod", "pi+pod")])
def test_a_point_gives_its_table_ii_row(setting, sweep_setting):
    """I-A as a sweep point whose window ends at 20 s: the lean stepping takes the same steps
    as the batch run behind Table II, so the mode estimate is the same."""
    row = study_row(StudyRun("I-A", setting, setting, warm=setting == "pi+st"))
    window = 20.0 - (1.0 + 4 / 60) - 0.5
    full = {**DEFAULT_PARAMS, "p78_mw": 400.0, "tie_km": 250.0, "setting": sweep_setting}
    run = {"dt": 1e-3, "window_delay_s": 0.5, "window_s": window}
    point = evaluate_point(SweepPoint(tuple(full.items()), tuple(run.items()), "k"))
    assert point["status"] == "ok"
    assert point["damping_ratio"] == pytest.approx(row["damping_ratio"], rel=1e-9)
    assert point["freq_hz"] == pytest.approx(row["freq_hz"], rel=1e-9)


def test_failing_points_are_rows_with_their_reason(monkeypatch):
    no_flow = evaluate_point(_point(p78_mw=400.0, tie_km=600.0))
    assert no_flow["status"] == "failed"
    assert no_flow["reason"].startswith("no power-flow solution")
    raised = evaluate_point(_point(disturbance="Z"))
    assert raised["status"] == "failed" and "unknown disturbance 'Z'" in raised["reason"]
    ok = evaluate_point(_point(seed=3, setting="pi+st-warm"))
    assert ok["status"] == "ok" and 0.2 < ok["freq_hz"] < 0.8
    assert 0.0 <= ok["saturated_share"] <= 1.0
    monkeypatch.setattr(sweep_module, "advance", lambda plant, ctl, until, rec: False)
    diverged = evaluate_point(_point())
    assert diverged["status"] == "failed" and diverged["reason"].startswith("diverged")


def _figures(rows):
    return {r["key"]: tuple(r[c] for c in FIGURES) for r in rows}


def test_a_sweep_writes_its_table_and_resumes(tmp_path):
    spec = parse_spec(SMALL)
    first = run_sweep(spec, tmp_path, EngineSpec(workers=2, progress=False))
    assert first.ran == 8 and not first.interrupted
    table = pq.read_table(tmp_path / "sweep.parquet").to_pylist()
    assert [r["key"] for r in table] == [p.key for p in points(spec, table[0]["version"])]
    assert sum(r["status"] == "failed" for r in table) == 2
    baseline = {(r["p78_mw"], r["tie_km"]): r["p78_rms_mw"] for r in table
                if r["setting"] == "pi" and r["status"] == "ok"}
    for r in table:
        if r["status"] == "ok":
            assert r["rms_ratio"] == pytest.approx(
                r["p78_rms_mw"] / baseline[(r["p78_mw"], r["tie_km"])])
    assert (tmp_path / "sweep.csv").read_text().count("\n") == 9
    assert (tmp_path / "figures" / "heatmap-damping_ratio-pi.png").stat().st_size > 0
    again = run_sweep(spec, tmp_path, EngineSpec(workers=2, progress=False))
    assert again.ran == 0
    assert _figures(again.rows) == _figures(first.rows)
    wider = parse_spec({**SMALL, "axes": {**SMALL["axes"], "tie_km": [250, 400, 600]}})
    resumed = run_sweep(wider, tmp_path, EngineSpec(workers=2, progress=False))
    assert resumed.ran == 4 and len(resumed.rows) == 12
    assert {k: v for k, v in _figures(resumed.rows).items() if k in _figures(first.rows)} \
        == _figures(first.rows)


def test_a_lost_point_is_run_again(tmp_path):
    spec = parse_spec({**SMALL, "axes": {"setting": ["pi"]}})
    (point,) = points(spec, sweep_module.package_version())
    (tmp_path / "points.jsonl").write_text(
        json.dumps({"key": point.key, "status": "lost", "reason": "KilledWorker"}) + "\n"
        + '{"key": "cut sh')
    assert run_sweep(spec, tmp_path, EngineSpec(workers=1, progress=False)).ran == 1
    assert read_journal(tmp_path)[point.key]["status"] == "ok"


def _upfc_hil() -> str:
    return str(Path(sys.executable).with_name("upfc-hil"))


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_points_and_the_next_call_runs_the_rest(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('[axes]\np78_mw = {min = 200, max = 400, num = 12}\n'
                    'setting = ["pi", "pi+st-warm"]\n[run]\nwindow_s = 20.0\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([_upfc_hil(), "study", "sweep", "--spec", str(spec), "--out",
                             str(out), "--workers", "2", "--quiet"], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 180
        journal = out / "points.jsonl"
        while time.monotonic() < deadline and proc.poll() is None and (
                not journal.exists() or journal.read_text().count("\n") < 3):
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()[0]
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
        output, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, output
    assert "interrupted" in output
    kept = pq.read_table(out / "sweep.parquet").to_pylist()
    assert 3 <= len(kept) < 24
    assert {r["key"] for r in kept} == {k for k, r in read_journal(out).items()
                                        if r["status"] in ("ok", "failed")}
    rest = run_sweep(parse_spec({"axes": {"p78_mw": {"min": 200, "max": 400, "num": 12},
                                          "setting": ["pi", "pi+st-warm"]},
                                 "run": {"window_s": 20.0}}), out,
                     EngineSpec(workers=2, progress=False))
    assert rest.ran == 24 - len(kept)
    assert len(rest.rows) == 24
    assert {r["key"]: r["wall_s"] for r in rest.rows if r["key"] in {k["key"] for k in kept}} \
        == {r["key"]: r["wall_s"] for r in kept}, "the kept points were not run again"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_sweep_on_a_separate_scheduler_gives_the_embedded_results(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, as on a cluster."""
    from distributed import Client

    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for name in ("w1", "w2"):
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--nworkers", "1", "--name", name,
                 "--no-dashboard", "--host", "127.0.0.1"], env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        spec = parse_spec(SMALL)
        remote = run_sweep(spec, tmp_path / "remote",
                           EngineSpec(scheduler=address, progress=False))
        embedded = run_sweep(spec, tmp_path / "embedded", EngineSpec(workers=2, progress=False))
        assert remote.ran == embedded.ran == 8
        assert _figures(remote.rows) == _figures(embedded.rows)
        assert len({r["worker"] for r in remote.rows}) == 2, "both workers took points"
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_a_worker_of_another_version_is_refused():
    from tools.studies import engine

    with pytest.raises(engine.VersionMismatchError, match=r"the client 0\.0\.0-other"):
        engine.check_version("0.0.0-other")
    client_side = engine.Engine(engine.EngineSpec(workers=1, progress=False))
    client_side.version = "0.0.0-other"  # the workers run the installed version
    with pytest.raises(engine.VersionMismatchError, match="1 of 1 workers run another"):
        client_side.__enter__()
    assert client_side._client is None, "the refused cluster is closed"


def test_dry_run_prints_the_count_and_an_estimate(tmp_path, capsys):
    from tools.cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text('sampling = "lhs"\npoints = 40\n[axes]\np78_mw = {min = 200, max = 400}\n'
                    'setting = ["pi", "pi+st-warm", "none"]\n')
    assert main(["study", "sweep", "--spec", str(spec), "--out", str(tmp_path / "o"),
                 "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "120 points (40 cases x 3 settings: pi, pi+st-warm, none); 0 done, 120 to run" in out
    assert "one point per setting evaluated now" in out
    assert not (tmp_path / "o" / "points.jsonl").exists(), "a dry run runs nothing"
    spec.write_text("[axes]\nsetting = ['pi']\nseed = [1, 'two']\n")
    assert main(["study", "sweep", "--spec", str(spec), "--out", str(tmp_path / "o")]) != 0
    assert "ambient seeds are integers" in capsys.readouterr().err

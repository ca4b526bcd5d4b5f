"""The benchmark runs and reports what the issues ask for (no timing assertions here)."""

import pytest

from tools.bench.suite import run_bench


def test_bench_reports_percentiles_and_speedup():
    result = run_bench(repeats=1, jit=False)
    ctl = result["controller"]
    for part in ("step", "identifier", "pole_shift", "numpy_step"):
        assert ctl[part]["n"] > 1000
        assert 0 < ctl[part]["p50_us"] <= ctl[part]["p99_us"] <= ctl[part]["max_us"]
    assert ctl["speedup_p50_vs_numpy"] > 0
    assert isinstance(ctl["step_p99_within_target"], bool)
    plant = result["plant"]
    assert plant["step"]["n"] == 20_000
    assert 0 < plant["step"]["p50_us"] <= plant["step"]["p99_us"]
    assert plant["batch_20s_pi_st_wall_s"]["median"] > 0


def test_platform_floor_counts_every_wakeup_of_the_bare_loop():
    from tools.bench.floor import FLOOR_LATE_US, platform_floor

    floor = platform_floor(0.5, cpu=0)
    assert floor["wakeups"] == 500
    assert 0 <= floor[f"late_over_{FLOOR_LATE_US:g}_us"] <= floor["wakeups"]
    late = floor["wake_late_us"]
    assert 0 <= late["p99_us"] <= late["p99.9_us"] <= late["max_us"]
    assert set(floor["steal_ms"]) >= {"cpu0"}


def test_paced_pingpong_sleeps_between_round_trips():
    import time

    from tools.harness.pingpong import zenoh_pingpong

    started = time.monotonic()
    paced = zenoh_pingpong(count=20, interval_s=0.02)
    assert time.monotonic() - started >= 19 * 0.02  # the pacing really waited
    assert paced["n"] == 20 and paced["interval_s"] == 0.02
    assert 0 < paced["p50_us"] <= paced["p99_us"] <= paced["max_us"]


@pytest.mark.slow
def test_stress_runs_a_hil_case_under_a_hog_on_every_core_and_stops_them(tmp_path):
    import os

    from tools.bench.stress import cpu_hogs, stress_run

    with cpu_hogs(30) as hogs:
        assert len(hogs) == len(os.sched_getaffinity(0))
        assert all(h.poll() is None for h in hogs)
    assert all(h.poll() is not None for h in hogs)  # stopped on the way out
    run = stress_run("siso", 3.0, "default", tmp_path / "siso")
    assert run["exit_code"] == 0 and run["steps"] == run["steps_planned"] == 150
    assert 0 <= run["answered_share"] <= 1 and isinstance(run["holds"], bool)


@pytest.mark.slow
def test_the_pmu_cost_bench_alternates_runs_and_counts_every_clients_frames():
    from tools.bench.pmu_cost import CLIENTS, pmu_bench

    result = pmu_bench(3.0, 1)
    assert [run["case"] for run in result["runs"]] == ["plain", "pmu"]
    plain, pmu = result["runs"]
    assert plain["exit_code"] == pmu["exit_code"] == 0 and plain["steps"] == pmu["steps"]
    assert plain["pmu"] is None and pmu["pmu"]["clients_accepted"] == CLIENTS
    assert len(pmu["clients"]) == CLIENTS
    for client in pmu["clients"]:  # every frame the server sent to it (150 in 3 s)
        assert client["data_frames"] == pmu["pmu"]["frames_sent"]["data"] // CLIENTS
        assert client["data_frames"] >= 100
    assert isinstance(result["targets"]["within_1_1"], bool)

"""The benchmark runs and reports what the issues ask for (no timing assertions here)."""

from tools.bench import run_bench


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

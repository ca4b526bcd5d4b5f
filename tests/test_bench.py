"""The benchmark runs and reports what the issue asks for (no timing assertions here)."""

from tools.bench import run_bench


def test_bench_reports_percentiles_and_speedup():
    result = run_bench(repeats=1)
    for part in ("step", "identifier", "pole_shift", "numpy_step"):
        assert result[part]["n"] > 1000
        assert 0 < result[part]["p50_us"] <= result[part]["p99_us"] <= result[part]["max_us"]
    assert result["speedup_p50_vs_numpy"] > 0
    assert isinstance(result["step_p99_within_target"], bool)

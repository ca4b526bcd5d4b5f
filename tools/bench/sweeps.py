"""The sweeps' costs (``upfc-hil bench --sweep N``): what one point costs against a Table II run
of the same case, and the throughput of an N-point sweep on the embedded Dask cluster against
what the cores could give (2 / the single-point time on this 2-core machine), all measured in
the same run."""

import os
import statistics
import tempfile
import time
from pathlib import Path

from tools.studies.engine import Engine, EngineSpec, package_version, warm_kernels
from tools.studies.runs import StudyRun, study_row
from tools.studies.sweep import evaluate_point, run_sweep
from tools.studies.sweep_spec import DEFAULT_PARAMS, SweepPoint, parse_spec, points

POINT_TARGET_RATIO = 2.0
"""A sweep point at least this much cheaper than a Table II run of the same case today."""
THROUGHPUT_TARGET = 0.8
"""Sweep throughput at least this share of cores / single-point time."""
TABLE_II_WINDOW_S = 20.0 - (1.0 + 4 / 60) - 0.5
"""I-A's analysis window in Table II: from the fault cleared + 0.5 s to the end at 20 s."""


def _median_wall(call, repeats: int) -> tuple[float, list[float]]:
    walls = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        walls.append(time.perf_counter() - started)
    return statistics.median(walls), walls


def point_cost(repeats: int = 5) -> dict:
    """I-A under pi+st (warm) as a Table II run (simulate, write run.csv/.rrd/.json, mode)
    and as a sweep point (lean stepping to the same 20 s, mode, no files), warm, medians."""
    warm_kernels()
    run = {"dt": 1e-3, "window_delay_s": 0.5, "window_s": TABLE_II_WINDOW_S}
    params = {**DEFAULT_PARAMS, "p78_mw": 400.0, "tie_km": 250.0, "setting": "pi+st-warm"}
    point = SweepPoint(tuple(params.items()), tuple(run.items()), "bench")
    with tempfile.TemporaryDirectory() as scratch:
        table2_run = StudyRun("I-A", "pi+st", "pi+st", warm=True, out=str(Path(scratch) / "r"))
        table2_s, table2_all = _median_wall(lambda: study_row(table2_run), repeats)
    unwritten_s, _ = _median_wall(
        lambda: study_row(StudyRun("I-A", "pi+st", "pi+st", warm=True)), repeats)
    point_s, point_all = _median_wall(lambda: evaluate_point(point), repeats)
    ratio = table2_s / point_s
    return {"case": "I-A, pi+st warm (the sweep's pi+st-warm), 20 s at dt = 1 ms",
            "table2_run_s": table2_s, "table2_run_all_s": table2_all,
            "table2_run_without_files_s": unwritten_s, "point_s": point_s,
            "point_all_s": point_all, "ratio": ratio, "target_ratio": POINT_TARGET_RATIO,
            "meets_target": ratio >= POINT_TARGET_RATIO}


def bench_spec(n_points: int) -> dict:
    """A Latin hypercube of n_points / 2 cases over transfer, tie length and disturbance,
    each under pi and the warm self-tuning add-on, where the power flow solves."""
    return {"name": "bench", "sampling": "lhs", "points": max(1, n_points // 2),
            "lhs_seed": 1,
            "axes": {"p78_mw": {"min": 150.0, "max": 330.0},
                     "tie_km": {"min": 250.0, "max": 400.0},
                     "disturbance": ["A", "C", "E", "F", "G"],
                     "setting": ["pi", "pi+st-warm"]},
            "run": {"window_s": 15.0}}


def sweep_throughput(n_points: int = 300, single_repeats: int = 12) -> dict:
    """The single-point time (median over ``single_repeats`` points of the sweep itself, one
    after the other on a cluster of one worker: one thread, as every worker runs them; numpy's
    BLAS here would use every core), then the whole sweep on the embedded cluster, timed from
    the call (cluster start and its workers' warm-up included) to its table written."""
    spec = parse_spec(bench_spec(n_points))
    every = points(spec, package_version())
    step = max(1, len(every) // single_repeats)
    sample = every[::step][:single_repeats]
    with Engine(EngineSpec(workers=1, progress=False)) as one:
        singles = [r["wall_s"] for r in one.map(evaluate_point, sample, "single points")]
    single_s = statistics.median(singles)
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as scratch:
        result = run_sweep(spec, Path(scratch), EngineSpec(progress=False))
    walls = [r["wall_s"] for r in result.rows]
    throughput = len(result.rows) / result.wall_s
    bound = cores / single_s
    return {"points": len(result.rows), "failed": sum(r["status"] != "ok" for r in result.rows),
            "workers": cores, "single_point_s": single_s, "single_point_all_s": singles,
            "point_wall_median_s": statistics.median(walls), "sweep_wall_s": result.wall_s,
            "throughput_points_per_s": throughput, "cores_over_single_s": bound,
            "throughput_share": throughput / bound, "target_share": THROUGHPUT_TARGET,
            "meets_target": throughput >= THROUGHPUT_TARGET * bound}


def sweep_bench(n_points: int) -> dict:
    return {"point_cost": point_cost(), "throughput": sweep_throughput(n_points)}

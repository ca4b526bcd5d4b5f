"""The 68-bus benchmark and the wide-area loop's delay margin (``tools.studies.grid_benchmark``):
a control delay in the eigenvalues is the law a sample late, the eigenvalues with a delay are
what a delayed batch loop rings down at, and the table's runs come back from Dask."""

import json

import numpy as np
import pytest

from controller.pod import load_params, save_params
from tools.analysis.closed_loop import (
    closed_loop,
    damping_ratio,
    delayed_plant,
    discrete_plant,
    inter_area,
    linearise_case,
)
from tools.studies.engine import EngineSpec
from tools.studies.grid_benchmark import (
    IEEE68_DISTURBANCES,
    case_delay_margin,
    grid_benchmark,
)
from tools.studies.tune_pod import tune_pod_on_case

CASE, UPFC, SIGNAL = "ieee68", "50-52-1", "angle:66-68"


def test_a_delay_of_one_sample_is_the_law_a_sample_late():
    """A plant without feedthrough: delaying the control by Ts in the plant is the same loop
    as a law whose output passes one unit delay."""
    rng = np.random.default_rng(3)
    n = 5
    A = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
    lin = {"A": A, "B": rng.normal(size=n), "C": rng.normal(size=n), "D": 0.0}
    ts = 0.02
    law = (np.array([[0.5]]), np.array([1.0]), np.array([0.3]), 0.2)
    late = closed_loop(lin, delayed_plant(lin, ts, ts), law)
    Ap, Bp, Cp, Dp = law
    delayed_law = (np.array([[Ap[0, 0], 0.0], [Cp[0], 0.0]]), np.array([Bp[0], Dp]),
                   np.array([0.0, 1.0]), 0.0)
    one = closed_loop(lin, discrete_plant(lin, ts), delayed_law)
    ours = np.sort_complex(late[np.abs(late) > 1e-12])
    theirs = np.sort_complex(one[np.abs(one) > 1e-12])
    np.testing.assert_allclose(ours, theirs, atol=1e-10)
    # and no delay is the loop as it was
    np.testing.assert_array_equal(closed_loop(lin, delayed_plant(lin, ts, 0.0), law),
                                  closed_loop(lin, discrete_plant(lin, ts), law))


@pytest.fixture(scope="module")
def pod_file(tmp_path_factory):
    result = tune_pod_on_case(CASE, UPFC, SIGNAL)
    return save_params(result.params, tmp_path_factory.mktemp("pod") / "pod.json")


def test_the_wide_area_loop_with_a_delay_rings_down_as_its_eigenvalues_say(tmp_path,
                                                                              pod_file):
    margin = case_delay_margin(tmp_path, CASE, UPFC, SIGNAL, pod_file, [0.0, 0.05, 0.15, 0.6],
                               checks=(0.15,), engine=EngineSpec(workers=1, progress=False))
    rows = {r["delay_s"]: r for r in margin.rows}
    assert rows[0.0]["damping_ratio"] > rows[0.05]["damping_ratio"] > \
        rows[0.15]["damping_ratio"] > margin.pi_damping_ratio
    assert not rows[0.6]["stable"] and margin.margin_s == 0.15
    check = margin.checked[0]
    assert check["damping_ratio"] == pytest.approx(check["eigen_damping_ratio"], abs=0.005)
    assert check["freq_hz"] == pytest.approx(check["eigen_freq_hz"], abs=0.005)
    lin = linearise_case(CASE, UPFC, SIGNAL)
    pod = load_params(pod_file)
    from controller.pod import pod_state_space

    s = inter_area(closed_loop(lin, delayed_plant(lin, pod.ts, 0.15), pod_state_space(pod)),
                   lin, pod.ts)
    assert damping_ratio(s) == pytest.approx(rows[0.15]["damping_ratio"], abs=1e-12)
    assert json.loads((tmp_path / "delay-margin.json").read_text())["margin_s"] == 0.15


def test_the_benchmark_table_comes_back_from_dask(tmp_path, pod_file):
    bench = grid_benchmark(tmp_path, CASE, UPFC, SIGNAL, pod_file,
                           {"pulse-41": IEEE68_DISTURBANCES["pulse-41"]}, scales=(1.0,),
                           settings=("pi", "pi+pod"),
                           engine=EngineSpec(workers=2, progress=False))
    runs = {r["setting"]: r for r in bench.runs}
    tuned = next(r for r in bench.eigen if r["tuned_for"])
    # the small pulse stays linear: its ringdown is the eigenvalue, with and without the POD
    assert runs["pi"]["damping_ratio"] == pytest.approx(tuned["pi_damping_ratio"], abs=0.005)
    assert runs["pi+pod"]["damping_ratio"] == pytest.approx(tuned["pod_damping_ratio"],
                                                            abs=0.005)
    assert tuned["pod_damping_ratio"] > 0.15 > 0.04 > tuned["pi_damping_ratio"]
    table = (tmp_path / "benchmark.md").read_text()
    assert "| 1 | pulse-41 |" in table and "(tuned for)" in table

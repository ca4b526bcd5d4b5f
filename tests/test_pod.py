"""The lead-lag POD: its kernel against its state-space form and its continuous design, the
residue tuning against the packaged parameters and the nonlinear plant."""

import cmath
import math
from dataclasses import asdict

import numpy as np
import pytest

from controller.laws import LawError, guarded
from controller.pod import PodParams, load_params, pod_state_space, pod_step, section_coefficients
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.studies.runs import StudyRun, inter_area_row
from tools.studies.tune_pod import DEFAULT_TARGET, tune_pod

PARAMS = PodParams(k=0.8, t_w=10.0, t1=0.5, t2=0.2)


def test_the_kernel_runs_its_state_space_form():
    x = np.random.default_rng(3).normal(size=400) * 0.01
    state = np.zeros(3)
    kernel = [pod_step(section_coefficients(PARAMS), state, v, PARAMS.k, 10.0) for v in x]
    A, B, C, D = pod_state_space(PARAMS)
    z = np.zeros(3)
    space = []
    for v in x:
        space.append(C @ z + D * v)
        z = A @ z + B * v
    np.testing.assert_allclose(kernel, space, rtol=1e-12, atol=1e-15)


def test_the_discrete_pod_is_the_continuous_design_at_the_inter_area_frequency():
    """Bilinear transform: the frequency response at 0.47 Hz is the continuous one's to the
    transform's warping (well under 1 % at 50 samples per second)."""
    w = 2 * math.pi * 0.47
    s = 1j * w
    p = PARAMS
    continuous = p.k * (s * p.t_w / (1 + s * p.t_w)) * ((1 + s * p.t1) / (1 + s * p.t2)) ** 2
    A, B, C, D = pod_state_space(p)
    zeta = cmath.exp(s * p.ts)
    discrete = C @ np.linalg.solve(zeta * np.eye(3) - A, B) + D
    assert abs(discrete) == pytest.approx(abs(continuous), rel=0.01)
    assert cmath.phase(discrete) == pytest.approx(cmath.phase(continuous), abs=0.01)


def test_the_limit_holds():
    state = np.zeros(3)
    coef = section_coefficients(PARAMS)
    assert max(abs(pod_step(coef, state, 10.0, 100.0, 0.55)) for _ in range(50)) == 0.55


def test_tune_pod_is_the_packaged_pod_and_says_whether_it_reached_the_target():
    """On the Table IV plant the residue method's best stable POD at II damps 14.6 % by the
    eigenvalues, short of the 15 % target: the tuning says so and picks that POD."""
    result = tune_pod("II")
    damping = result.closed_loop["damping_ratio"]
    assert result.target_met == (damping >= DEFAULT_TARGET)
    assert damping > 0.14 and result.closed_loop["max_abs_z"] < 1.0
    assert result.open_loop["damping_ratio"] < 0.08, "pi alone damps the mode little"
    packaged = load_params()
    for name, value in asdict(result.params).items():
        assert getattr(packaged, name) == pytest.approx(value, rel=1e-9), name


def test_an_unreachable_target_gives_the_best_stable_pod_and_says_so():
    result = tune_pod("II", target=0.9)
    assert not result.target_met
    best = result.closed_loop["damping_ratio"]
    assert 0.14 < best < 0.9 and result.closed_loop["max_abs_z"] < 1.0
    assert result.params.k >= load_params().k


def test_the_tuned_pod_damps_the_nonlinear_plant_as_its_eigenvalues_say():
    """II-C, 20 s: the matrix pencil on P78 finds the damping the linear design gave."""
    scenario = builtin("II-C")
    result = simulate(scenario, "pi+pod", duration=20.0)
    row = inter_area_row(StudyRun("II-C", "pi+pod", "pi+pod"), scenario, result)
    assert row["damping_ratio"] == pytest.approx(tune_pod("II").closed_loop["damping_ratio"],
                                                 abs=0.01)
    assert result.summary["st_counters"]["law_failures"] == {"raised": 0, "non_finite": 0,
                                                             "slow": 0}


def test_pod_parameters_by_flag():
    law = guarded("pod", {"k": 0.0})
    assert all(law.step(0.1, 0.0, 0.0, np.zeros(1)) == 0.0 for _ in range(5))
    with pytest.raises(LawError, match="refused"):
        guarded("pod", {"gain": 1.0})
    with pytest.raises(ValueError, match="positive"):
        PodParams(k=1.0, t_w=-1.0, t1=0.5, t2=0.2)

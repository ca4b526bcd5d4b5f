"""The composed controller: contract, bad input, limits, and closed-loop behaviour."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

from controller import SelfTuningController
from controller.identifier import BETA_CAPPED, identify_sequence
from controller.self_tuning import PARAMS, KernelParams, STConfig, prefilter_coefficients, st_step
from emulator import ArmaPlant
from tools.harness.numpy_reference import NumpySelfTuning
from tools.studies.siso import SisoCase, run_siso


@pytest.fixture(scope="module")
def siso_seed1():
    return run_siso(SisoCase(seed=1))


@pytest.mark.parametrize("kwargs, message", [
    ({"na": 0}, "na must be an integer"),
    ({"nb": 11}, "nb must be an integer"),
    ({"na": 2.5}, "na must be an integer"),
    ({"u_min": 0.5, "u_max": 0.5}, "u_min must be below u_max"),
    ({"u_min": np.nan}, "u_min must be a finite number"),
    ({"beta0": 1.0}, "beta0 must lie in"),
    ({"beta0": 0.0}, "beta0 must lie in"),
    ({"rho0": 1.0}, "rho0 must lie in"),
    ({"rho0": -0.1}, "rho0 must lie in"),
    ({"rho_init": 0.0}, "rho_init must lie in"),
    ({"p0": -1.0}, "p0 must be positive"),
    ({"p0": np.inf}, "p0 must be a finite number"),
    ({"alpha_min": 0.9, "alpha_max": 0.5}, "alpha_min <= alpha_max"),
    ({"washout_s": -1.0}, "washout_s must be >= 0"),
    ({"lowpass_hz": 25.0}, "lowpass_hz must lie in"),
    ({"ts": 0.0}, "ts must be positive"),
    ({"freeze_ratio": -1.0}, "freeze_ratio must be >= 0"),
    ({"freeze_hold": 1.5}, "freeze_hold must be a non-negative integer"),
    ({"beta_mode": "loose"}, "beta_mode must be one of"),
    ({"tie_break": "min"}, "tie_break must be one of"),
    ({"t_on": -1}, "t_on must be a non-negative integer"),
    ({"theta0": [1.0, 2.0]}, "theta0 must hold 6"),
    ({"trace_max": 0.0}, "trace_max must be None or a positive"),
    ({"cond_max": 0.5}, "cond_max must exceed 1"),
])
def test_bad_parameters_raise_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SelfTuningController(**kwargs)


def test_unknown_parameter_is_a_type_error():
    with pytest.raises(TypeError):
        SelfTuningController(beta=0.5)


def _internal_state(ctl):
    return [a.copy() for a in ctl._arrays[:5]]


@pytest.mark.parametrize("bad", [
    {"y": np.nan}, {"y": np.inf}, {"y_ref": -np.inf}, {"u_applied": np.nan},
])
def test_non_finite_sample_is_rejected_counted_and_never_reaches_the_state(bad, siso_seed1):
    ctl = SelfTuningController(alpha_min=-1.0)
    for k in range(200):
        ctl.step(siso_seed1.y[k], siso_seed1.y_ref[k])
    before = _internal_state(ctl)
    u_before = ctl.u
    sample = {"y": 0.01, "y_ref": 0.1, "u_applied": 0.0} | bad
    assert ctl.step(**sample) == u_before
    assert ctl.status == "rejected"
    assert ctl.counters["rejected"] == 1
    after = _internal_state(ctl)
    for b, a in zip(before[:3], after[:3], strict=True):  # theta, P, histories untouched
        np.testing.assert_array_equal(a, b)
    # and the run goes on as if the sample never came
    reference = SelfTuningController(alpha_min=-1.0)
    for k in range(200):
        reference.step(siso_seed1.y[k], siso_seed1.y_ref[k])
    for k in range(200, 260):
        assert ctl.step(siso_seed1.y[k], siso_seed1.y_ref[k]) == reference.step(
            siso_seed1.y[k], siso_seed1.y_ref[k])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=20, max_size=120),
       st.floats(-2.0, 0.0, exclude_max=True), st.floats(0.01, 2.0))
def test_output_never_leaves_the_limits(ys, u_min, u_max):
    ctl = SelfTuningController(u_min=u_min, u_max=u_max, t_on=2)
    for y in ys:
        u = ctl.step(y, 0.0)
        assert u_min <= u <= u_max
        assert np.all(np.isfinite(ctl.theta))


def test_reset_replays_identically(siso_seed1):
    ctl = SelfTuningController(alpha_min=-1.0)
    first = [ctl.step(y, r) for y, r in zip(siso_seed1.y[:500], siso_seed1.y_ref[:500],
                                            strict=True)]
    ctl.reset()
    second = [ctl.step(y, r) for y, r in zip(siso_seed1.y[:500], siso_seed1.y_ref[:500],
                                             strict=True)]
    assert first == second
    np.testing.assert_array_equal(first, siso_seed1.u[:500])


def test_matches_the_independent_numpy_implementation(siso_seed1):
    """Same data, same parameters: np.linalg/np.roots version agrees to 1e-9."""
    ref = NumpySelfTuning(SelfTuningController(alpha_min=-1.0).config)
    u = np.array([ref.step(y, r) for y, r in zip(siso_seed1.y, siso_seed1.y_ref, strict=True)])
    np.testing.assert_allclose(u, siso_seed1.u, atol=1e-9)
    np.testing.assert_allclose(ref.theta, siso_seed1.theta[-1], atol=1e-9)


def test_singular_design_holds_and_dithers():
    """theta0 = 0 and no warm-up: B = 0, M singular from the first sample."""
    ctl = SelfTuningController(t_on=0, dither_amp=0.01)
    u = ctl.step(0.0, 0.0)
    assert ctl.status == "singular" and ctl.counters["singular"] == 1
    assert abs(u) == pytest.approx(0.01)


def test_u_applied_feeds_the_identifier():
    """Plant input = controller output + a known dither: the estimate still converges."""
    rng = np.random.default_rng(3)
    plant = ArmaPlant(noise=0.001 * rng.normal(size=1000))
    ctl = SelfTuningController(alpha_min=-1.0)
    u_applied = None
    for k in range(1000):
        y = plant.measurement()[0]
        u = ctl.step(y, 0.1 if (k // 50) % 2 == 0 else -0.1, u_applied=u_applied)
        u_applied = plant.u = u + 0.02 * rng.choice([-1.0, 1.0])
        plant.step()
    error = np.linalg.norm(ctl.theta - plant.theta) / np.linalg.norm(plant.theta)
    assert error < 0.01


def _lightly_damped_plant():
    """A 0.5 Hz mode at 3 % damping and a real pole at 0.95, sampled at 20 ms."""
    ts, f, zeta = 0.02, 0.5, 0.03
    w = 2 * np.pi * f
    p = np.exp(complex(-zeta * w, w * np.sqrt(1 - zeta**2)) * ts)
    a = np.real(np.poly([p, p.conjugate(), 0.95]))[1:]
    return tuple(a), (0.5, 0.25, 0.125)


def _regulate(closed: bool, kick_len: int, seed: int, **params):
    a, b = _lightly_damped_plant()
    n, kick_at = 1500, 50
    plant = ArmaPlant(a, b, noise=1e-4 * np.random.default_rng(seed).normal(size=n))
    ctl = SelfTuningController(u_min=-0.55, u_max=0.55, **params)
    y = np.zeros(n)
    u_ctl = np.zeros(n)
    for k in range(n):
        y[k] = plant.measurement()[0]
        u_ctl[k] = ctl.step(y[k], 0.0, u_applied=plant.u) if closed else 0.0
        plant.u = u_ctl[k] + (0.5 if kick_at <= k < kick_at + kick_len else 0.0)
        plant.step()
    rms = float(np.sqrt(np.mean(y[kick_at:] ** 2)))
    return rms, u_ctl


@pytest.mark.parametrize("kick_len, params", [
    (1, {}),                    # a one-sample 0.5 kick, the default alpha_min = 0.5
    (5, {"alpha_min": 0.8}),    # a five-sample kick saturates: alpha_min 0.5 limit-cycles
])
@pytest.mark.parametrize("seed", [1, 2])
def test_regulates_a_lightly_damped_mode(kick_len, params, seed):
    open_rms, _ = _regulate(False, kick_len, seed)
    closed_rms, u = _regulate(True, kick_len, seed, **params)
    assert closed_rms <= 0.5 * open_rms
    assert np.all(np.abs(u) <= 0.55)


@pytest.mark.parametrize("amp", [0.5, 1.0, 5.0])
def test_crls_limits_the_parameter_jump_of_a_large_transient(amp, siso_seed1):
    """docs/CONTROLLER-SPEC.md 10: a 5-sample pulse on y at t = 1025 of the recorded seed-1 data."""
    y = siso_seed1.y.copy()
    y[1025:1030] += amp
    jumps = {}
    for constrained in (False, True):
        theta = np.zeros((y.size, 6))
        identify_sequence(y, siso_seed1.u, 3, 3, np.zeros(6), 1e6, 0.95, 0.99, 1.0,
                          constrained, 0.5, BETA_CAPPED, 1e-12, 12, np.inf, theta)
        jumps[constrained] = np.linalg.norm(np.diff(theta, axis=0), axis=1)[1024:].max()
    assert jumps[False] >= 2.0 * jumps[True]


@pytest.mark.parametrize("freq_hz", [0.05, 0.5, 1.5, 5.0])
def test_prefilter_has_the_bilinear_response_of_washout_times_lowpass(freq_hz):
    """A sinusoid through the kernel's prefilter (seen as the identifier's y through theta's
    a-priori error with theta = 0) against T s/(1+T s) w/(s+w) at the warped frequency."""
    ts, washout, corner = 0.02, 3.0, 1.5
    b0, b1, b2, a1, a2 = prefilter_coefficients(washout, corner, ts)
    z = np.exp(-1j * 2 * np.pi * freq_hz * ts)
    response = (b0 + b1 * z + b2 * z**2) / (1 + a1 * z + a2 * z**2)
    s = 2 / ts * 1j * np.tan(np.pi * freq_hz * ts)  # the bilinear map of this frequency
    w = 2 * np.pi * corner
    assert response == pytest.approx(washout * s / (1 + washout * s) * w / (s + w), rel=1e-9)
    ctl = SelfTuningController(washout_s=washout, lowpass_hz=corner, ts=ts, t_on=10**6,
                               dither_amp=0.0)
    n = 4000
    t = np.arange(n) * ts
    filtered = []
    for value in np.sin(2 * np.pi * freq_hz * t):
        ctl.step(value)
        filtered.append(ctl._past[0])  # y(t) as the identifier stores it: the filtered sample
    expected = np.abs(response) * np.sin(2 * np.pi * freq_hz * t + np.angle(response))
    tail = t > t[-1] - 20.0 / freq_hz if freq_hz > 0.1 else t > 40.0
    assert np.max(np.abs(np.array(filtered)[tail] - expected[tail])) < 1e-6


def test_prefilter_off_is_the_identity():
    assert prefilter_coefficients(0.0, 0.0, 0.02).tolist() == [1.0, 0.0, 0.0, 0.0, 0.0]


def test_freeze_guard_holds_the_estimate_through_a_spike():
    """A large spike in y: the estimate is not updated on it nor for freeze_hold samples after;
    without the guard the same spike moves it. A stable plant driven open loop by a PRBS."""
    u_in = np.random.default_rng(4).choice([-0.1, 0.1], 600)

    def run(**guard):
        plant = ArmaPlant(a=(-1.5, 0.7, 0.0), b=(0.5, 0.1, 0.0),
                          noise=np.random.default_rng(3).normal(0.0, 0.001, 601))
        plant.reset()
        ctl = SelfTuningController(t_on=600, dither_amp=0.0, **guard)
        thetas = []
        for k in range(600):
            y = plant.measurement()[0] + (50.0 if k == 400 else 0.0)
            ctl.step(y, 0.0, u_in[k - 1] if k else 0.0)
            thetas.append(ctl.theta)
            plant.u = u_in[k]
            plant.step()
        return np.array(thetas), ctl.counters

    guarded, counters = run(freeze_ratio=4.0, freeze_floor=0.01, freeze_hold=20)
    # the spike triggers at 400 and again at 401 (it is y(t-1) there): held through 421
    assert counters["frozen"] == 22
    np.testing.assert_array_equal(guarded[399], guarded[421])
    assert not np.array_equal(guarded[421], guarded[422])
    free, free_counters = run()
    assert free_counters["frozen"] == 0
    assert np.linalg.norm(free[400] - free[399]) > 0.1
    assert np.linalg.norm(guarded[-1] - free[-1]) > 0.01  # the spike left its mark unguarded


def test_equal_alpha_bounds_fix_alpha():
    ctl = SelfTuningController(alpha_min=0.9, alpha_max=0.9, t_on=0, theta0=(
        -1.5, 0.7, -0.1, 0.5, 0.1, 0.05))
    for y in (0.1, -0.05, 0.02, 0.0):
        ctl.step(y)
        assert ctl.alpha == 0.9 and ctl.status == "active"


def test_kernel_params_are_the_config_in_kernel_units():
    cfg = STConfig(trace_max=None, beta_mode="relative", tie_break="prev", washout_s=3.0,
                   lowpass_hz=1.5, freeze_hold=7)
    par = KernelParams.of(cfg)
    assert par.trace_max == np.inf and par.beta_mode == 2 and par.tie_break == 1
    assert par.freeze_hold == 7 and par.u_max == cfg.u_max and par.constrained is True
    np.testing.assert_array_equal([par.f_b0, par.f_b1, par.f_b2, par.f_a1, par.f_a2],
                                  prefilter_coefficients(3.0, 1.5, cfg.ts))
    assert PARAMS.names == tuple(KernelParams.__dataclass_fields__)


@njit
def _steps(arrays, ys):
    theta, P, past, state, params, work, mwork, pwork, zwork = arrays
    u = 0.0
    for k in range(ys.shape[0]):
        u = st_step(theta, P, past, state, params, work, mwork, pwork, zwork, ys[k], 0.0, u,
                    True)
    return u


def test_the_kernel_does_not_allocate(siso_seed1):
    """The NRT allocation count of 1 sample and of the rest of the run (warm-up, designed
    steps) inside one compiled loop is the same."""
    ctl = SelfTuningController(alpha_min=-1.0)
    _steps(ctl._arrays, siso_seed1.y[:1])
    ctl.reset()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        _steps(ctl._arrays, siso_seed1.y[:1])
        one = rtsys.get_allocation_stats().alloc - before
        before = rtsys.get_allocation_stats().alloc
        _steps(ctl._arrays, siso_seed1.y[1:])
        many = rtsys.get_allocation_stats().alloc - before
    finally:
        _nrt_python.memsys_disable_stats()
    assert many == one
    assert ctl.status == "active" and ctl.counters["samples"] == siso_seed1.y.size

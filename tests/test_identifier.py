"""The CRLS identifier against least squares and the spec's constraint rule."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.identifier import (
    BETA_CAPPED,
    BETA_PAPER,
    BETA_RELATIVE,
    UPDATE_CONSTRAINED,
    UPDATE_OK,
    UPDATE_RESET,
    crls_update,
    identify_sequence,
    next_forgetting_factor,
)


def _regression_data(seed: int, n_samples: int = 300):
    """An ARMA(3, 3) plant driven by white noise: y and u, plus the regressor rows."""
    rng = np.random.default_rng(seed)
    a = np.array([-1.5, 0.7, -0.1])
    b = np.array([1.0, 0.5, 0.2])
    u = rng.normal(size=n_samples)
    y = np.zeros(n_samples)
    for t in range(n_samples):
        y[t] = 0.05 * rng.normal()
        for i in range(1, 4):
            if t - i >= 0:
                y[t] += -a[i - 1] * y[t - i] + b[i - 1] * u[t - i]
    phi = np.zeros((n_samples, 6))
    for t in range(n_samples):
        for i in range(1, 4):
            if t - i >= 0:
                phi[t, i - 1] = -y[t - i]
                phi[t, 2 + i] = u[t - i]
    return y, u, phi


def _rls(y, u, p0, **overrides):
    params = {"theta0": np.zeros(6), "p0": p0, "rho_init": 1.0, "rho0": 0.5, "rho_inf": 1.0,
              "constrained": False, "beta0": 0.5, "beta_mode": BETA_CAPPED, "n1_floor": 1e-12,
              "constrain_after": 0, "trace_max": np.inf}
    params.update(overrides)
    out = np.zeros((y.size, 6))
    identify_sequence(y, u, 3, 3, **params, theta_out=out)
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rls_equals_batch_least_squares(seed):
    """rho = 1, no constraint: theta(t) is the LS solution of the data so far (prior included)."""
    y, u, phi = _regression_data(seed)
    p0 = 1e6
    theta = _rls(y, u, p0)
    for t in (20, 100, y.size - 1):
        rows = np.vstack([phi[: t + 1], np.eye(6) / np.sqrt(p0)])
        target = np.r_[y[: t + 1], np.zeros(6)]
        exact = np.linalg.lstsq(rows, target, rcond=None)[0]
        np.testing.assert_allclose(theta[t], exact, atol=1e-8)
    plain = np.linalg.lstsq(phi, y, rcond=None)[0]
    theta_wide = _rls(y, u, 1e10)
    np.testing.assert_allclose(theta_wide[-1], plain, atol=1e-8)


def test_forgetting_factor_recursion():
    rho = 0.95
    for t in range(1, 200):
        rho = next_forgetting_factor(rho, 0.99, 1.0)
        assert 1.0 - rho == pytest.approx(0.05 * 0.99**t, rel=1e-9)


def _one_update(theta, P, phi, y, constrain=True, beta0=0.5, mode=BETA_CAPPED, trace_max=np.inf):
    theta = theta.copy()
    P = P.copy()
    eps, beta, outcome = crls_update(theta, P, phi, y, 0.98, constrain, beta0, mode, 1e-12, 1e6,
                                     trace_max, np.zeros(3 * theta.size))
    return theta, P, eps, beta, outcome


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 10_000), st.floats(1e-3, 20.0), st.sampled_from(
    [BETA_PAPER, BETA_CAPPED, BETA_RELATIVE]), st.floats(0.05, 0.95))
def test_beta_limits_exactly_as_specified(seed, scale, mode, beta0):
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=6)
    A = rng.normal(size=(6, 6))
    P = A @ A.T + 0.1 * np.eye(6)
    phi = rng.normal(size=6)
    y = theta @ phi + scale * rng.normal()
    free, _, _, _, outcome_free = _one_update(theta, P, phi, y, constrain=False)
    assert outcome_free == UPDATE_OK
    step = free - theta
    n1 = np.linalg.norm(theta)
    n2 = np.linalg.norm(step)
    new, P_new, _, beta, outcome = _one_update(theta, P, phi, y, beta0=beta0, mode=mode)
    P_free = _one_update(theta, P, phi, y, constrain=False)[1]
    np.testing.assert_array_equal(P_new, P_free)  # P is updated without beta
    if n2 <= beta0 * n1:
        assert outcome == UPDATE_OK and beta == 1.0
        np.testing.assert_array_equal(new, free)
    else:
        assert outcome == UPDATE_CONSTRAINED
        expected = {BETA_PAPER: beta0 / n2, BETA_CAPPED: min(1.0, beta0 / n2),
                    BETA_RELATIVE: beta0 * n1 / n2}[mode]
        assert beta == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(new - theta, expected * step, rtol=1e-9, atol=1e-14)
        if mode == BETA_PAPER:
            assert np.linalg.norm(new - theta) == pytest.approx(beta0, rel=1e-9)
        if mode == BETA_RELATIVE:
            assert np.linalg.norm(new - theta) == pytest.approx(beta0 * n1, rel=1e-9)


def test_paper_rule_amplifies_small_steps_capped_does_not():
    """docs/CONTROLLER-SPEC.md 5.2: from theta = 0 the literal rule pushes a tiny step to norm
    beta0."""
    theta = np.zeros(6)
    P = np.eye(6) * 1e6
    phi = np.r_[np.zeros(3), 1e-2, 0.0, 0.0]
    paper, _, _, beta_paper, _ = _one_update(theta, P, phi, 1e-6, mode=BETA_PAPER)
    _, _, _, beta_capped, _ = _one_update(theta, P, phi, 1e-6, mode=BETA_CAPPED)
    assert beta_paper > 1.0 and np.linalg.norm(paper) == pytest.approx(0.5)
    assert beta_capped == 1.0


def test_non_finite_update_keeps_theta_and_resets_covariance():
    theta = np.arange(6.0)
    P = np.eye(6)
    phi = np.r_[np.inf, np.zeros(5)]
    new, P_new, _, _, outcome = _one_update(theta, P, phi, 1.0)
    assert outcome == UPDATE_RESET
    np.testing.assert_array_equal(new, theta)
    np.testing.assert_array_equal(P_new, np.eye(6) * 1e6)
    huge = np.full(6, 1e200)
    new, P_new, _, _, outcome = _one_update(theta, np.eye(6) * 1e200, huge, 1.0)
    assert outcome == UPDATE_RESET and np.all(np.isfinite(P_new))
    np.testing.assert_array_equal(new, theta)


def test_trace_clamp():
    theta = np.zeros(6)
    P = np.eye(6) * 100.0
    _, P_new, _, _, _ = _one_update(theta, P, np.zeros(6), 0.0, trace_max=60.0)
    assert np.trace(P_new) == pytest.approx(60.0)

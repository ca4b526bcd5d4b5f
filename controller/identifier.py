"""Constrained recursive least squares (CRLS) identifier of an ARMA(na, nb) model.

docs/CONTROLLER-SPEC.md section 5: RLS with the varying forgetting factor of eq. (8d) and the
paper's constraint beta(t) of eqs. (9)-(10) on the parameter step; ``crls_pem_update`` is the
same step in its recursive prediction-error form (the gain along a filtered regressor), which
the two-area add-on's ARMAX identifier uses. Pure kernels over caller-owned
arrays; the only state is theta, P and the forgetting factor.
"""

import numpy as np
from numba import njit

BETA_PAPER = 0
"""beta = beta0 / N2, the literal eq. (10): also scales small steps up to norm beta0."""
BETA_CAPPED = 1
"""beta = min(1, beta0 / N2): a pure limiter (the default)."""
BETA_RELATIVE = 2
"""beta = beta0 N1 / N2: the step norm is clamped to beta0 ||theta||, continuous at the trigger."""

BETA_MODES = {"paper": BETA_PAPER, "capped": BETA_CAPPED, "relative": BETA_RELATIVE}

UPDATE_OK = 0
UPDATE_CONSTRAINED = 1
"""The constraint fired: the step was scaled by beta != 1."""
UPDATE_RESET = 2
"""theta or P went non-finite (or the gain denominator non-positive): theta kept, P reset."""


@njit(cache=True, nogil=True)
def next_forgetting_factor(rho: float, rho0: float, rho_inf: float) -> float:
    """Eq. (8d) generalised: rho(t) = rho0 rho(t-1) + (1 - rho0) rho_inf."""
    return rho0 * rho + (1.0 - rho0) * rho_inf


@njit(cache=True, nogil=True)
def push_history(past: np.ndarray, value: float) -> None:
    """Shift a newest-first history by one sample and store ``value`` as the newest."""
    for i in range(past.shape[0] - 1, 0, -1):
        past[i] = past[i - 1]
    if past.shape[0] > 0:
        past[0] = value


@njit(cache=True, nogil=True)
def fill_regressor(phi: np.ndarray, y_past: np.ndarray, u_past: np.ndarray) -> None:
    """phi = [-y(t-1) .. -y(t-na), u(t-1) .. u(t-nb)] (eq. 5), newest first in each history."""
    na = y_past.shape[0]
    for i in range(na):
        phi[i] = -y_past[i]
    for i in range(u_past.shape[0]):
        phi[na + i] = u_past[i]


@njit(cache=True, nogil=True)
def crls_update(
    theta: np.ndarray, P: np.ndarray, phi: np.ndarray, y: float, rho: float, constrain: bool,
    beta0: float, beta_mode: int, n1_floor: float, p0: float, trace_max: float,
    work: np.ndarray,
):
    """One CRLS step in place on theta and P; returns (prediction error, beta, outcome).

    ``work`` holds at least 3 n floats (P phi, the gain K and a copy of theta for rollback).
    ``trace_max`` <= 0 or inf disables the covariance clamp.
    """
    return crls_pem_update(theta, P, phi, phi, y, rho, constrain, beta0, beta_mode, n1_floor,
                           p0, trace_max, work)


@njit(cache=True, nogil=True)
def crls_pem_update(
    theta: np.ndarray, P: np.ndarray, phi: np.ndarray, psi: np.ndarray, y: float, rho: float,
    constrain: bool, beta0: float, beta_mode: int, n1_floor: float, p0: float,
    trace_max: float, work: np.ndarray,
):
    """``crls_update`` with the gain taken along ``psi`` instead of ``phi``: the recursive
    prediction-error (maximum-likelihood) form, where phi predicts y (eps = y - theta^T phi)
    and psi is the gradient of the prediction (phi filtered by 1 / C for an ARMAX model).
    psi = phi is plain (C)RLS, bit for bit. The constraint of eqs. (9)-(10) acts on the step
    K eps as in ``crls_update``."""
    n = theta.shape[0]
    p_phi = work[:n]
    gain = work[n : 2 * n]
    theta_old = work[2 * n : 3 * n]
    eps = y
    for i in range(n):
        eps -= theta[i] * phi[i]
        theta_old[i] = theta[i]
    denom = rho
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * psi[j]
        p_phi[i] = acc
        denom += psi[i] * acc
    if not (denom > 0.0) or not np.isfinite(denom):
        _reset_covariance(P, p0)
        return eps, 1.0, UPDATE_RESET
    step_sq = 0.0
    theta_sq = 0.0
    for i in range(n):
        gain[i] = p_phi[i] / denom
        step_sq += (gain[i] * eps) ** 2
        theta_sq += theta[i] ** 2
    n2 = np.sqrt(step_sq)
    n1 = max(np.sqrt(theta_sq), n1_floor)
    beta = 1.0
    outcome = UPDATE_OK
    if constrain and n2 > beta0 * n1:
        if beta_mode == BETA_PAPER:
            beta = beta0 / n2
        elif beta_mode == BETA_CAPPED:
            beta = min(1.0, beta0 / n2)
        else:
            beta = beta0 * n1 / n2
        outcome = UPDATE_CONSTRAINED
    finite = True
    for i in range(n):
        theta[i] += beta * gain[i] * eps
        finite = finite and np.isfinite(theta[i])
    inv_rho = 1.0 / rho
    trace = 0.0
    for i in range(n):
        for j in range(i, n):
            value = 0.5 * ((P[i, j] - gain[i] * p_phi[j]) + (P[j, i] - gain[j] * p_phi[i]))
            value *= inv_rho
            P[i, j] = value
            P[j, i] = value
            finite = finite and np.isfinite(value)
        trace += P[i, i]
    if not finite:
        for i in range(n):
            theta[i] = theta_old[i]
        _reset_covariance(P, p0)
        return eps, beta, UPDATE_RESET
    if trace_max > 0.0 and trace > trace_max:
        scale = trace_max / trace
        for i in range(n):
            for j in range(n):
                P[i, j] *= scale
    return eps, beta, outcome


@njit(cache=True, nogil=True)
def _reset_covariance(P, p0):
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.0
        P[i, i] = p0


@njit(cache=True, nogil=True)
def identify_sequence(
    y: np.ndarray, u: np.ndarray, na: int, nb: int, theta0: np.ndarray, p0: float,
    rho_init: float, rho0: float, rho_inf: float, constrained: bool, beta0: float,
    beta_mode: int, n1_floor: float, constrain_after: int, trace_max: float,
    theta_out: np.ndarray,
) -> int:
    """Run the identifier alone over recorded y(t), u(t); theta_out[t] = theta(t).

    For replays and studies (the paper's Figs. 4-5): u[t] is the input applied during
    [t, t+1). Returns how many samples the constraint fired on.
    """
    n = na + nb
    theta = theta0.copy()
    P = np.zeros((n, n))
    _reset_covariance(P, p0)
    phi = np.zeros(n)
    y_past = np.zeros(na)
    u_past = np.zeros(nb)
    work = np.zeros(3 * n)
    rho = rho_init
    fired = 0
    for t in range(y.shape[0]):
        if t > 0:
            rho = next_forgetting_factor(rho, rho0, rho_inf)
        fill_regressor(phi, y_past, u_past)
        _, _, outcome = crls_update(
            theta, P, phi, y[t], rho, constrained and t >= constrain_after, beta0, beta_mode,
            n1_floor, p0, trace_max, work,
        )
        fired += outcome == UPDATE_CONSTRAINED
        theta_out[t] = theta
        push_history(y_past, y[t])
        push_history(u_past, u[t])
    return fired

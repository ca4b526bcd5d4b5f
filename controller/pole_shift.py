"""Self-optimising pole-shift (PS) control law (docs/CONTROLLER-SPEC.md section 7).

The design A F + B G = A(alpha q^-1) is the linear system M omega = L(alpha) of eq. (14), with M
the Sylvester matrix of A and B. The control u(alpha) = X^T M^-1 L(alpha) is an exact polynomial
of degree na in alpha, so the one-step criterion (20) is minimised exactly by enumerating
candidates (interval ends, J = 0, stationary points, limit crossings) on the pieces where u is
monotone. Everything runs in caller-owned workspaces.
"""

import numpy as np
from numba import njit

from controller.polynomial import (
    bracketed_root,
    max_root_modulus,
    opposite_signs,
    poly_eval,
    real_roots_in,
)

TIE_MAX = 0
"""Among equally good alphas take the largest (the least shift)."""
TIE_PREV = 1
"""Among equally good alphas take the one nearest the previous alpha."""

TIE_BREAKS = {"max": TIE_MAX, "prev": TIE_PREV}


@njit(cache=True, nogil=True)
def fill_design_matrix(a: np.ndarray, b: np.ndarray, M: np.ndarray) -> None:
    """M of eq. (14): column j of f_j holds a_(k-j) (a_0 = 1), column of g_j holds b_(k-j)."""
    na = a.shape[0]
    nb = b.shape[0]
    nf = nb - 1
    m = na + nb - 1
    for k in range(1, m + 1):
        for j in range(1, nf + 1):
            i = k - j
            M[k - 1, j - 1] = 1.0 if i == 0 else (a[i - 1] if 1 <= i <= na else 0.0)
        for j in range(0, na):
            i = k - j
            M[k - 1, nf + j] = b[i - 1] if 1 <= i <= nb else 0.0


@njit(cache=True, nogil=True)
def fill_target(a: np.ndarray, alpha: float, m: int, L: np.ndarray) -> None:
    """L(alpha) of eq. (14): (alpha^k - 1) a_k for k <= na, then zeros."""
    na = a.shape[0]
    power = 1.0
    for k in range(m):
        if k < na:
            power *= alpha
            L[k] = (power - 1.0) * a[k]
        else:
            L[k] = 0.0


@njit(cache=True, nogil=True)
def invert(M: np.ndarray, m: int, inverse: np.ndarray, aug: np.ndarray) -> float:
    """inverse = M^-1 by Gauss-Jordan with partial pivoting; returns the 1-norm condition number.

    Returns inf when a pivot vanishes (M singular: A and B share a root, or B = 0) or the
    inverse overflows.
    ``aug`` is an (m, 2m) workspace.
    """
    norm_m = 0.0
    for j in range(m):
        col = 0.0
        for i in range(m):
            col += abs(M[i, j])
            aug[i, j] = M[i, j]
            aug[i, m + j] = 1.0 if i == j else 0.0
        norm_m = max(norm_m, col)
    for col in range(m):
        pivot_row = col
        pivot = abs(aug[col, col])
        for r in range(col + 1, m):
            if abs(aug[r, col]) > pivot:
                pivot = abs(aug[r, col])
                pivot_row = r
        if not (pivot > 0.0):
            return np.inf
        if pivot_row != col:
            for j in range(2 * m):
                tmp = aug[col, j]
                aug[col, j] = aug[pivot_row, j]
                aug[pivot_row, j] = tmp
        inv_pivot = 1.0 / aug[col, col]
        for j in range(2 * m):
            aug[col, j] *= inv_pivot
        for r in range(m):
            if r != col:
                factor = aug[r, col]
                if factor != 0.0:
                    for j in range(2 * m):
                        aug[r, j] -= factor * aug[col, j]
    norm_inv = 0.0
    finite = True
    for j in range(m):
        col = 0.0
        for i in range(m):
            inverse[i, j] = aug[i, m + j]
            col += abs(inverse[i, j])
        finite = finite and np.isfinite(col)
        norm_inv = max(norm_inv, col)
    cond = norm_m * norm_inv
    return cond if finite and np.isfinite(cond) else np.inf


@njit(cache=True, nogil=True)
def control_polynomial(inverse: np.ndarray, X: np.ndarray, a: np.ndarray, s: np.ndarray) -> None:
    """s[0..na]: u(alpha) = sum s_i alpha^i for the law solved from M^-1 (docs/CONTROLLER-SPEC.md
    7.2).

    With w = M^-T X, u(alpha) = sum_i w_i a_i (alpha^i - 1), so s_i = w_i a_i and
    s_0 = -sum s_i (u(1) = 0: alpha = 1 means no control).
    """
    na = a.shape[0]
    m = X.shape[0]
    s0 = 0.0
    for k in range(na):
        w = 0.0
        for i in range(m):
            w += inverse[i, k] * X[i]
        s[k + 1] = w * a[k]
        s0 -= s[k + 1]
    s[0] = s0


@njit(cache=True, nogil=True)
def gains_from_inverse(inverse: np.ndarray, a: np.ndarray, alpha: float, omega: np.ndarray,
                       L: np.ndarray) -> None:
    """omega(alpha) = M^-1 L(alpha) = [f_1 .. f_nf, g_0 .. g_ng]."""
    m = omega.shape[0]
    fill_target(a, alpha, m, L)
    for i in range(m):
        acc = 0.0
        for k in range(m):
            acc += inverse[i, k] * L[k]
        omega[i] = acc


@njit(cache=True, nogil=True)
def stability_interval(lam: float, alpha_min: float, alpha_max: float, margin: float):
    """Feasible alpha interval [lo, hi]: |alpha| lam <= 1 - margin within the user bounds.

    When the user bounds miss the stable set (alpha_min > (1 - margin)/lam) the interval
    collapses onto the largest stable alpha (docs/CONTROLLER-SPEC.md 7.4a).
    """
    limit = np.inf if lam == 0.0 else (1.0 - margin) / lam
    lo = max(alpha_min, -limit)
    hi = min(alpha_max, limit)
    if lo > hi:
        lo = limit
        hi = limit
    return lo, hi


@njit(cache=True, nogil=True)
def choose_alpha(
    s: np.ndarray, c: float, b1: float, y_ref: float, lo: float, hi: float, u_min: float,
    u_max: float, tie_break: int, alpha_prev: float, breaks: np.ndarray, dwork: np.ndarray,
    rwork: np.ndarray, ds: np.ndarray,
):
    """Exact constrained minimum of J = (c + b1 u(alpha) - y_ref)^2 over alpha in [lo, hi].

    Returns (alpha, u(alpha), feasible). Candidates: the interval ends, the roots of u'
    (pieces where u is monotone), and on each piece the alphas where u meets u_min, u_max or
    the unconstrained minimiser u* = (y_ref - c)/b1. J is monotone between candidates, so the
    best feasible candidate is the constrained minimum; when none meets the limits the least
    violating one is returned (and the caller clips u). ``breaks`` holds >= na + 1 floats,
    ``ds`` >= na, ``dwork`` (na, na), ``rwork`` (2, na).
    """
    na = s.shape[0] - 1
    for i in range(na):
        ds[i] = s[i + 1] * (i + 1)
    n_breaks = 0
    if hi > lo and na >= 2:
        n_breaks = real_roots_in(ds, na - 1, lo, hi, breaks, dwork, rwork)
    u_star = (y_ref - c) / b1 if b1 != 0.0 else np.inf
    scale = abs(c) + abs(y_ref) + abs(b1) * max(abs(u_min), abs(u_max)) + 1e-300
    tol_r = 1e-12 * scale
    tol_u = 1e-12 * (1.0 + max(abs(u_min), abs(u_max)))

    best_alpha = lo
    best_u = 0.0
    best_viol = np.inf
    best_r = np.inf
    a = lo
    ua = poly_eval(s, na, a)
    for piece in range(n_breaks + 1):
        b = breaks[piece] if piece < n_breaks else hi
        ub = poly_eval(s, na, b)
        for k in range(5):
            if k == 0:
                alpha, u = a, ua
            elif k == 1:
                if piece < n_breaks:
                    continue  # interior break: the next piece evaluates it as its start
                alpha, u = b, ub
            else:
                target = u_min if k == 2 else (u_max if k == 3 else u_star)
                if not opposite_signs(ua - target, ub - target):
                    continue
                alpha = bracketed_root(s, na, target, a, b, ua - target)
                u = poly_eval(s, na, alpha)
            viol = max(u_min - u, u - u_max)
            viol = 0.0 if viol <= tol_u else viol
            r = abs(c + b1 * u - y_ref)
            better = False
            if viol < best_viol - tol_u:
                better = True
            elif viol <= best_viol + tol_u:
                if r < best_r - tol_r:
                    better = True
                elif r <= best_r + tol_r:
                    if tie_break == TIE_MAX:
                        better = alpha > best_alpha
                    else:
                        better = abs(alpha - alpha_prev) < abs(best_alpha - alpha_prev)
            if better:
                best_alpha, best_u, best_viol, best_r = alpha, u, viol, r
        a, ua = b, ub
    return best_alpha, best_u, best_viol == 0.0


@njit(cache=True, nogil=True)
def pole_shift_control(
    a: np.ndarray, b: np.ndarray, X: np.ndarray, c: float, y_ref: float, u_min: float,
    u_max: float, alpha_min: float, alpha_max: float, margin: float, cond_max: float,
    tie_break: int, alpha_prev: float, omega: np.ndarray, mwork: np.ndarray,
    pwork: np.ndarray, zwork: np.ndarray, work: np.ndarray,
):
    """Design the law from (a, b) and pick alpha for this sample (docs/CONTROLLER-SPEC.md section
    3, steps 5-6).

    Returns (designed, alpha, u, lambda, lo, hi, feasible). ``designed`` is False when M is
    singular or its condition number exceeds ``cond_max``; omega is then left untouched.
    On success omega holds [f, g] for the chosen alpha. Workspaces: mwork (m, 4m),
    pwork (na + 2, na), zwork complex (na), work >= 3 na + 2 + m floats.
    """
    na = a.shape[0]
    m = X.shape[0]
    M = mwork[:, :m]
    inverse = mwork[:, m : 2 * m]
    aug = mwork[:, 2 * m : 4 * m]
    fill_design_matrix(a, b, M)
    cond = invert(M, m, inverse, aug)
    if not (cond <= cond_max):
        return False, alpha_prev, 0.0, np.nan, np.nan, np.nan, False
    s = work[: na + 1]
    ds = work[na + 1 : 2 * na + 1]
    breaks = work[2 * na + 1 : 3 * na + 2]
    L = work[3 * na + 2 : 3 * na + 2 + m]
    lam = max_root_modulus(a, na, zwork)
    lo, hi = stability_interval(lam, alpha_min, alpha_max, margin)
    control_polynomial(inverse, X, a, s)
    alpha, u, feasible = choose_alpha(s, c, b[0], y_ref, lo, hi, u_min, u_max, tie_break,
                                      alpha_prev, breaks, pwork[:na, :], pwork[na:, :], ds)
    gains_from_inverse(inverse, a, alpha, omega, L)
    return True, alpha, u, lam, lo, hi, feasible


def pole_shift_gains(a: np.ndarray, b: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Design F and G for A F + B G = A(alpha q^-1): returns (f_1..f_nf, g_0..g_ng).

    A convenience for studies and tests (it allocates); raises ValueError when M is singular.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    m = a.size + b.size - 1
    M = np.empty((m, m))
    inverse = np.empty((m, m))
    fill_design_matrix(a, b, M)
    if not np.isfinite(invert(M, m, inverse, np.empty((m, 2 * m)))):
        raise ValueError("A and B share a root (or B = 0): the pole-shift design is singular")
    omega = np.empty(m)
    gains_from_inverse(inverse, a, float(alpha), omega, np.empty(m))
    nf = b.size - 1
    return omega[:nf].copy(), omega[nf:].copy()

"""Allocation-free polynomial kernels for the pole-shift law.

Coefficients are stored in ascending powers, ``p(x) = c[0] + c[1] x + ... + c[deg] x^deg``,
in caller-owned arrays, so the controller's hot loop never touches the heap.
"""

import numpy as np
from numba import njit

_MAX_BRACKET_ITER = 200
_MAX_ABERTH_ITER = 200


@njit(cache=True, nogil=True)
def poly_eval(c: np.ndarray, deg: int, x: float) -> float:
    """Horner evaluation of p(x)."""
    acc = c[deg]
    for i in range(deg - 1, -1, -1):
        acc = acc * x + c[i]
    return acc


@njit(cache=True, nogil=True)
def _eval_with_derivative(c, deg, x):
    p = c[deg]
    dp = 0.0
    for i in range(deg - 1, -1, -1):
        dp = dp * x + p
        p = p * x + c[i]
    return p, dp


@njit(cache=True, nogil=True)
def opposite_signs(fa: float, fb: float) -> bool:
    """fa and fb are non-zero with opposite signs (no product: it can underflow to zero)."""
    return (fa < 0.0 and fb > 0.0) or (fa > 0.0 and fb < 0.0)


@njit(cache=True, nogil=True)
def bracketed_root(c, deg, target, a, b, fa):
    """Root of p(x) - target in [a, b] where it changes sign once (safeguarded Newton).

    ``fa`` is p(a) - target. Newton steps are taken while they stay inside the bracket and
    shrink it; otherwise the step bisects, so convergence is guaranteed.
    """
    x = 0.5 * (a + b)
    for _ in range(_MAX_BRACKET_ITER):
        fx, dfx = _eval_with_derivative(c, deg, x)
        fx -= target
        if fx == 0.0:
            return x
        if (fx < 0.0) == (fa < 0.0):
            a, fa = x, fx
        else:
            b = x
        if b - a <= 4e-16 * max(abs(a), abs(b)) or b - a < 1e-300:
            break
        x_new = x - fx / dfx if dfx != 0.0 else a - 1.0
        if not (a < x_new < b) or abs(x_new - x) > 0.5 * (b - a):
            x_new = 0.5 * (a + b)
        x = x_new
    return x


@njit(cache=True, nogil=True)
def effective_degree(c: np.ndarray, deg: int) -> int:
    """Degree after dropping exactly-zero leading coefficients."""
    while deg > 0 and c[deg] == 0.0:
        deg -= 1
    return deg


@njit(cache=True, nogil=True)
def real_roots_in(
    c: np.ndarray, deg: int, lo: float, hi: float, out: np.ndarray, dwork: np.ndarray,
    rwork: np.ndarray,
) -> int:
    """All real roots of p in [lo, hi], ascending, written to ``out``; returns their count.

    Isolation by the derivative chain: the roots of p^(k+1) split [lo, hi] into pieces on which
    p^(k) is monotone, so each piece holds at most one root of p^(k), found by a bracketed solve.
    Working from the linear p^(deg-1) down to p itself is exact up to rounding and needs no
    iteration count guess. ``dwork`` is at least (deg+1, deg+1); ``rwork`` at least (2, deg+1).
    A polynomial that is identically zero is reported as having no roots.
    """
    deg = effective_degree(c, deg)
    if deg == 0 or lo > hi:
        return 0
    for i in range(deg + 1):
        dwork[0, i] = c[i]
    for k in range(1, deg):
        for i in range(deg - k + 1):
            dwork[k, i] = dwork[k - 1, i + 1] * (i + 1)
    top = deg - 1
    n = 0
    root = -dwork[top, 0] / dwork[top, 1]
    src = 0
    if top == 0:
        if lo <= root <= hi:
            out[0] = root
            return 1
        return 0
    if lo < root < hi:
        rwork[src, 0] = root
        n = 1
    for k in range(top - 1, -1, -1):
        d = deg - k
        dst = 1 - src
        m = 0
        a = lo
        fa = poly_eval(dwork[k], d, a)
        last = -np.inf
        for j in range(n + 1):
            b = rwork[src, j] if j < n else hi
            fb = poly_eval(dwork[k], d, b)
            r = np.nan
            if fa == 0.0:
                r = a
            elif opposite_signs(fa, fb):
                r = bracketed_root(dwork[k], d, 0.0, a, b, fa)
            if r == r and r > last:
                if k == 0:
                    out[m] = r
                else:
                    rwork[dst, m] = r
                m += 1
                last = r
            a, fa = b, fb
        if fa == 0.0 and a > last:
            if k == 0:
                out[m] = a
            else:
                rwork[dst, m] = a
            m += 1
        if k > 0:
            # roots at the interval ends do not split it further
            n = 0
            for j in range(m):
                if lo < rwork[dst, j] < hi:
                    rwork[dst, n] = rwork[dst, j]
                    n += 1
            src = dst
        else:
            n = m
    return n


@njit(cache=True, nogil=True)
def max_root_modulus(a: np.ndarray, na: int, z: np.ndarray) -> float:
    """Largest |root| of the monic z^na + a[0] z^(na-1) + ... + a[na-1] (Aberth-Ehrlich).

    ``z`` is a complex workspace of length >= na; it holds the roots on return. Simple roots
    converge cubically; a repeated root converges linearly, which still bounds the modulus far
    more tightly than the stability margin needs.
    """
    if na == 0:
        return 0.0
    bound = 0.0
    for i in range(na):
        bound = max(bound, abs(a[i]) ** (1.0 / (i + 1)))
    if bound == 0.0:
        for i in range(na):
            z[i] = 0.0
        return 0.0
    if na == 1:
        z[0] = -a[0]
        return abs(a[0])
    radius = bound  # Fujiwara: every root lies within 2 * bound
    for k in range(na):
        angle = 2.0 * np.pi * k / na + 0.4
        z[k] = radius * (np.cos(angle) + 1j * np.sin(angle))
    return _aberth(a, na, z)


@njit(cache=True, nogil=True)
def roots_inside(a: np.ndarray, na: int, radius: float, work: np.ndarray) -> bool:
    """Whether every root of the monic z^na + a[0] z^(na-1) + ... + a[na-1] lies inside
    |z| < radius: the Schur-Cohn step-down recursion on the polynomial scaled to the unit
    circle (every reflection coefficient below 1 in modulus), na^2 / 2 operations and no
    iteration, where a root finding converges slowly on clustered roots. ``work``: 2 (na + 1)
    floats."""
    q = work[: na + 1]
    r = work[na + 1 : 2 * na + 2]
    q[0] = 1.0
    scale = 1.0
    for i in range(na):
        scale /= radius
        q[i + 1] = a[i] * scale
    for k in range(na, 0, -1):
        kappa = q[k]
        if not abs(kappa) < 1.0:
            return False
        denominator = 1.0 - kappa * kappa
        for i in range(k):
            r[i] = (q[i] - kappa * q[k - i]) / denominator
        for i in range(k):
            q[i] = r[i]
    return True


@njit(cache=True, nogil=True)
def max_root_modulus_from(a: np.ndarray, na: int, z: np.ndarray) -> float:
    """``max_root_modulus`` started from the roots ``z`` already holds (those of a nearby
    polynomial: a running estimate's last roots), which a few iterations polish; a cold start
    when they are not na finite, well separated values (a repeated root, such as the zeros
    of trailing zero coefficients, converges linearly and is no start to polish from)."""
    if na <= 1:
        return max_root_modulus(a, na, z)
    scale = 0.0
    for i in range(na):
        scale = max(scale, abs(a[i]) ** (1.0 / (i + 1)))  # the roots' size (Fujiwara)
    for k in range(na):
        if not np.isfinite(z[k].real) or not np.isfinite(z[k].imag):
            return max_root_modulus(a, na, z)
        scale = max(scale, abs(z[k]))
    for k in range(na):
        for j in range(k):
            if abs(z[j] - z[k]) <= 1e-6 * scale:
                return max_root_modulus(a, na, z)
    for k in range(na):
        # real coefficients keep real starts real: nudge them off the axis, so that two
        # real roots can become a complex pair
        if abs(z[k].imag) <= 1e-9 * scale:
            z[k] += 1j * 1e-3 * scale * (k + 1) / na
    return _aberth(a, na, z)


@njit(cache=True, nogil=True)
def _aberth(a: np.ndarray, na: int, z: np.ndarray) -> float:
    """Aberth-Ehrlich iterations on the roots of the monic polynomial from the guesses in z;
    the largest modulus."""
    for _ in range(_MAX_ABERTH_ITER):
        largest_step = 0.0
        for k in range(na):
            zk = z[k]
            p = 1.0 + 0.0j
            dp = 0.0 + 0.0j
            for i in range(na):
                dp = dp * zk + p
                p = p * zk + a[i]
            if p == 0.0:
                continue
            if dp == 0.0:
                step = 1e-8 * (1.0 + abs(zk)) + 0.0j
            else:
                ratio = p / dp
                repulsion = 0.0 + 0.0j
                for j in range(na):
                    if j != k:
                        diff = zk - z[j]
                        if diff != 0.0:
                            repulsion += 1.0 / diff
                denominator = 1.0 - ratio * repulsion
                step = ratio / denominator if denominator != 0.0 else ratio
            z[k] = zk - step
            largest_step = max(largest_step, abs(step) / (1.0 + abs(zk)))
        if largest_step <= 1e-15:
            break
    lam = 0.0
    for k in range(na):
        lam = max(lam, abs(z[k]))
    return lam

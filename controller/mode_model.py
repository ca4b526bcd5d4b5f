"""The dominant-mode model the self-tuning add-on designs its pole-shift law on.

The identifier fits an ARX(n, n) model at a slow rate (100 ms), where the inter-area dynamics
are well conditioned. Designing the pole-shift law on that whole model failed on the two-area
plant (measured, docs/ARCHITECTURE.md): at 20 ms the design matrix of an 8th-order model has a
condition number of 1e13-1e16, and shifting every pole, including the near-cancelled ones, asks
for gains that saturate the add-on. The law is therefore designed on what it is meant to move:

1. ``dominant_mode``: the oscillatory pole pair of the identified model in the inter-area band
   with the largest peak gain |r| / (1 - |p|), and its residue r (G(z) ~ r/(z - p) + conj);
2. ``to_control_rate``: the same continuous mode sampled at the control rate (zero-order hold
   on both sides: p' = p^(1/k), r' = r (p' - 1)/(p - 1));
3. ``mode_polynomials``, ``design_mode_law``: the second-order model of that mode as the law
   sees it through the add-on's own output low-pass (known: the residue at p of the cascade,
   r H(p)), and its pole-shift design A F + B G = A(alpha q^-1), whose two poles move
   radially by alpha. With L(alpha) = (alpha - 1) a1 e1 + (alpha^2 - 1) a2 e2 the control is
   u(alpha) = (alpha - 1) X^T P1 + (alpha^2 - 1) X^T P2, so the design is solved once per
   model and every sample costs two dot products.

All kernels work in caller-owned arrays; nothing allocates.
"""

import numpy as np
from numba import njit

from controller.pole_shift import fill_design_matrix, invert
from controller.polynomial import max_root_modulus, max_root_modulus_from


@njit(cache=True, nogil=True)
def _monic_eval(a: np.ndarray, n: int, z: complex) -> tuple[complex, complex]:
    """A(z) = z^n + a1 z^(n-1) + ... + a_n and A'(z), by Horner."""
    p = 1.0 + 0.0j
    dp = 0.0 + 0.0j
    for i in range(n):
        dp = dp * z + p
        p = p * z + a[i]
    return p, dp


@njit(cache=True, nogil=True)
def _numerator_eval(b: np.ndarray, n: int, z: complex) -> complex:
    """B(z) = b1 z^(n-1) + ... + b_n (B(q^-1) = b1 q^-1 + ... over A's z^n)."""
    acc = 0.0 + 0.0j
    for i in range(n):
        acc = acc * z + b[i]
    return acc


@njit(cache=True, nogil=True)
def dominant_mode(a: np.ndarray, b: np.ndarray, ts: float, f_lo: float, f_hi: float,
                  roots: np.ndarray, warm: bool = False) -> tuple[bool, complex, complex]:
    """(found, pole, residue) of the oscillatory pole of B/A (sampled at ``ts``) with a
    frequency in [f_lo, f_hi] Hz and the largest peak gain |r| / max(1 - |p|, 1e-6).

    ``a`` = [a1..an], ``b`` = [b1..bn] of A(q^-1) = 1 + a1 q^-1 + ..., B(q^-1) = b1 q^-1 + ...;
    ``roots`` is a complex workspace of n (it holds every pole on return); ``warm``: its
    content is the poles of a nearby model to start the root finding from."""
    n = a.shape[0]
    if warm:
        max_root_modulus_from(a, n, roots)
    else:
        max_root_modulus(a, n, roots)
    found = False
    best_p = 0.0j
    best_r = 0.0j
    best_peak = -1.0
    for k in range(n):
        p = roots[k]
        if p.imag <= 1e-9 or abs(p) == 0.0:
            continue
        f = np.arctan2(p.imag, p.real) / (2.0 * np.pi * ts)
        if f < f_lo or f > f_hi:
            continue
        _, dA = _monic_eval(a, n, p)
        if dA == 0.0:
            continue
        r = _numerator_eval(b, n, p) / dA
        peak = abs(r) / max(1.0 - abs(p), 1e-6)
        if np.isfinite(peak) and peak > best_peak:
            found = True
            best_peak = peak
            best_p = p
            best_r = r
    return found, best_p, best_r


@njit(cache=True, nogil=True)
def polish_mode(a: np.ndarray, b: np.ndarray, ts: float, f_lo: float, f_hi: float,
                p: complex) -> tuple[bool, complex, complex]:
    """(found, pole, residue) of the pole of B/A that Newton's iteration on A reaches from
    ``p`` (the dominant pole of a nearby model: a running estimate one sample older), a few
    Horner evaluations instead of every root; not found when it does not converge, leaves
    the band or the upper half-plane (the caller then finds every root)."""
    n = a.shape[0]
    z = p
    converged = False
    for _ in range(8):
        value, slope = _monic_eval(a, n, z)
        if slope == 0.0:
            return False, p, 0.0j
        step = value / slope
        z -= step
        if abs(step) <= 1e-13 * (1.0 + abs(z)):
            converged = True
            break
    f = np.arctan2(z.imag, z.real) / (2.0 * np.pi * ts)
    if not converged or z.imag <= 1e-9 or f < f_lo or f > f_hi:
        return False, p, 0.0j
    _, slope = _monic_eval(a, n, z)
    return True, z, _numerator_eval(b, n, z) / slope


@njit(cache=True, nogil=True)
def to_control_rate(p: complex, r: complex, k: int) -> tuple[complex, complex]:
    """The mode (p, r) identified at k times the control period, sampled at the control period:
    the same continuous pole s = ln(p)/T, and the residue of the zero-order-hold model."""
    pk = np.exp(np.log(p) / k)
    if abs(p - 1.0) < 1e-12:
        return pk, r / k
    return pk, r * (pk - 1.0) / (p - 1.0)


@njit(cache=True, nogil=True)
def lowpass_gain(z: complex, lp_pole: float, lp_order: int) -> complex:
    """H(z) = ((1 - lp) / (1 - lp z^-1))^lp_order, the add-on's output low-pass."""
    stage = (1.0 - lp_pole) / (1.0 - lp_pole / z)
    h = 1.0 + 0.0j
    for _ in range(lp_order):
        h *= stage
    return h


@njit(cache=True, nogil=True)
def mode_polynomials(p: complex, r: complex, lp_pole: float, lp_order: int,
                     a_mode: np.ndarray, b_mode: np.ndarray) -> None:
    """A and B (q^-1 coefficients without A's leading 1) of the mode's second-order model
    r' / (z - p) + conj, seen through the output low-pass: r' = r H(p), the exact residue at
    p of the mode in series with the filter (whose own poles are left out: designing on them
    too put B's zero next to a filter pole, a near-singular design)."""
    r_eff = r * lowpass_gain(p, lp_pole, lp_order)
    a_mode[0] = -2.0 * p.real
    a_mode[1] = abs(p) ** 2
    b_mode[0] = 2.0 * r_eff.real
    b_mode[1] = -2.0 * (r_eff * np.conj(p)).real


@njit(cache=True, nogil=True)
def design_mode_law(a_mode: np.ndarray, b_mode: np.ndarray, mwork: np.ndarray,
                    p1: np.ndarray, p2: np.ndarray) -> float:
    """Solve the mode's pole-shift design once: A F + B G = A(alpha q^-1) with
    L(alpha) = (alpha - 1) a1 e_1 + (alpha^2 - 1) a2 e_2, so P1 = a1 M^-1 e_1 and
    P2 = a2 M^-1 e_2 (m = 3: F = 1 + f1 q^-1, G = g0 + g1 q^-1); returns the 1-norm condition
    number of M (inf when singular). ``mwork`` is (3, 12)."""
    m = 3
    M = mwork[:, :m]
    inverse = mwork[:, m : 2 * m]
    aug = mwork[:, 2 * m : 4 * m]
    fill_design_matrix(a_mode, b_mode, M)
    cond = invert(M, m, inverse, aug)
    for i in range(m):
        p1[i] = a_mode[0] * inverse[i, 0]
        p2[i] = a_mode[1] * inverse[i, 1]
    return cond

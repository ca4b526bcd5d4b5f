"""The pole-shift design and the exact alpha choice, against mathematics and the spec's vectors."""

import numpy as np
import pytest
from conftest import closed_loop_polynomial, match_roots, poly_roots_with_exact_zeros
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controller.pole_shift import (
    TIE_MAX,
    TIE_PREV,
    choose_alpha,
    control_polynomial,
    fill_design_matrix,
    fill_target,
    invert,
    pole_shift_gains,
    stability_interval,
)
from controller.polynomial import poly_eval


def _inverse(a, b):
    m = a.size + b.size - 1
    M = np.zeros((m, m))
    fill_design_matrix(a, b, M)
    inverse = np.zeros((m, m))
    cond = invert(M, m, inverse, np.zeros((m, 2 * m)))
    return M, inverse, cond


def test_design_vectors(pole_shift_cases):
    for case in pole_shift_cases:
        a, b, alpha = np.array(case["a"]), np.array(case["b"]), case["alpha"]
        M, inverse, _ = _inverse(a, b)
        np.testing.assert_allclose(M, case["M"], atol=1e-12, err_msg=case["name"])
        L = np.zeros(M.shape[0])
        fill_target(a, alpha, M.shape[0], L)
        np.testing.assert_allclose(L, case["L"], atol=1e-9, err_msg=case["name"])
        f, g = pole_shift_gains(a, b, alpha)
        np.testing.assert_allclose(f, case["f"], atol=1e-9, err_msg=case["name"])
        np.testing.assert_allclose(g, case["g"], atol=1e-9, err_msg=case["name"])
        T = closed_loop_polynomial(a, b, f, g)
        np.testing.assert_allclose(T, case["T"], atol=1e-9, err_msg=case["name"])
        expected = np.array([complex(re, im) for re, im in case["closed_loop_poles"]])
        assert match_roots(poly_roots_with_exact_zeros(T), expected) < 1e-9, case["name"]
        s = np.zeros(a.size + 1)
        control_polynomial(inverse, np.array(case["X"]), a, s)
        assert s[0] == pytest.approx(case["u_poly_s0"], abs=1e-9)
        np.testing.assert_allclose(s[1:], case["u_poly_s"], atol=1e-9, err_msg=case["name"])
        assert poly_eval(s, a.size, alpha) == pytest.approx(case["u_at_alpha"], abs=1e-9)


def test_alpha_one_gives_no_control(pole_shift_cases):
    case = next(c for c in pole_shift_cases if c["alpha"] == 1.0)
    f, g = pole_shift_gains(np.array(case["a"]), np.array(case["b"]), 1.0)
    assert np.all(np.abs(f) < 1e-12) and np.all(np.abs(g) < 1e-12)


@st.composite
def plants(draw):
    na = draw(st.integers(1, 4))
    nb = draw(st.integers(1, 4))
    pole = st.floats(0.1, 1.3)
    # A from random stable-or-not roots (real or conjugate pairs), B random
    roots = []
    while len(roots) < na:
        r = draw(pole)
        if na - len(roots) >= 2 and draw(st.booleans()):
            angle = draw(st.floats(0.05, 3.0))
            roots += [r * np.exp(1j * angle), r * np.exp(-1j * angle)]
        else:
            roots.append(r * draw(st.sampled_from([-1.0, 1.0])))
    # distinct roots: a repeated root is only defined to sqrt(eps) by any root finder
    gaps = [abs(p - q) for i, p in enumerate(roots) for q in roots[i + 1 :]]
    assume(not gaps or min(gaps) > 0.1)
    a = np.real(np.poly(roots))[1:]
    b = np.array(draw(st.lists(st.floats(-2, 2).filter(lambda v: v == 0 or abs(v) > 1e-100),
                               min_size=nb, max_size=nb)))
    alpha = draw(st.floats(-1.0, 1.0))
    return a, b, alpha


@settings(max_examples=300, deadline=None)
@given(plants())
def test_radial_shift_of_random_plants(plant):
    """Roots of A F + B G are alpha times the roots of A, plus nb - 1 at the origin."""
    a, b, alpha = plant
    _, _, cond = _inverse(a, b)
    assume(cond < 1e4)  # near pole-zero cancellation no design is accurate to 1e-9
    f, g = pole_shift_gains(a, b, alpha)
    T = closed_loop_polynomial(a, b, f, g)
    target = np.r_[1.0, a * alpha ** np.arange(1, a.size + 1), np.zeros(b.size - 1)]
    np.testing.assert_allclose(T, target, atol=1e-9)
    expected = np.r_[alpha * np.roots(np.r_[1.0, a]), np.zeros(b.size - 1)]
    if abs(alpha) >= 0.3:  # below, alpha packs the roots so close that no root finder gets 1e-9
        assert match_roots(poly_roots_with_exact_zeros(T), expected) < 1e-9


def test_common_factor_is_singular():
    # A = (1 - 0.5 q^-1)(1 - 0.3 q^-1), B = q^-1 (1 - 0.5 q^-1): shared root 0.5
    a = np.polymul([1, -0.5], [1, -0.3])[1:]
    b = np.array([1.0, -0.5])
    _, _, cond = _inverse(a, b)
    assert cond > 1e10
    _, _, cond0 = _inverse(a, np.zeros(2))
    assert cond0 == np.inf
    with pytest.raises(ValueError, match="singular"):
        pole_shift_gains(a, np.zeros(2), 0.5)


def test_stability_interval():
    assert stability_interval(1.13066, -1.0, 1.0, 1e-3) == pytest.approx((-0.999 / 1.13066,
                                                                          0.999 / 1.13066))
    assert stability_interval(0.5, 0.5, 1.0, 1e-3) == (0.5, 1.0)
    assert stability_interval(0.0, 0.5, 1.0, 1e-3) == (0.5, 1.0)
    # alpha_min above the stable bound: collapse onto the largest stable alpha
    lo, hi = stability_interval(2.5, 0.5, 1.0, 1e-3)
    assert lo == hi == pytest.approx(0.999 / 2.5)


def _choose(s, c, b1, y_ref, lo, hi, u_min, u_max, tie=TIE_MAX, prev=1.0):
    na = s.size - 1
    return choose_alpha(s, c, b1, y_ref, lo, hi, u_min, u_max, tie, prev, np.zeros(na + 1),
                        np.zeros((na, na)), np.zeros((2, na)), np.zeros(na))


@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=1, max_size=5),
    st.floats(-1, 1), st.floats(-1, 1), st.floats(-0.3, 0.3),
    st.floats(-1.0, 0.9), st.floats(0.05, 1.0), st.floats(0.05, 1.5), st.floats(0.05, 1.5),
    st.sampled_from([TIE_MAX, TIE_PREV]),
)
def test_exact_alpha_never_worse_than_dense_grid(si, c, b1, y_ref, lo, width, umin, umax, tie):
    s = np.r_[-np.sum(si), si]
    hi = min(lo + width, 1.0)
    alpha, u, feasible = _choose(s, c, b1, y_ref, lo, hi, -umin, umax, tie, prev=0.3)
    assert lo <= alpha <= hi
    assert u == pytest.approx(np.polyval(s[::-1], alpha), abs=1e-12)
    grid = np.linspace(lo, hi, 4001)
    u_grid = np.polyval(s[::-1], grid)
    ok = (u_grid >= -umin) & (u_grid <= umax)
    if ok.any():
        assert feasible
        # |r| = sqrt(J); alphas within 1e-12 of the problem's scale in |r| count as ties
        scale = abs(c) + abs(y_ref) + abs(b1) * max(umin, umax)
        r_exact = abs(c + b1 * u - y_ref)
        r_grid = np.min(np.abs(c + b1 * u_grid[ok] - y_ref))
        assert r_exact <= r_grid + 1e-12 * scale + 1e-300
    elif not feasible:
        viol_grid = np.min(np.maximum(-umin - u_grid, u_grid - umax))
        assert max(-umin - u, u - umax) <= viol_grid + 1e-12


def test_tie_break_rules():
    # u(alpha) = 2 alpha^2 - 2 alpha reaches u* at 0.3 and 0.7: J = 0 twice
    s = np.polynomial.polynomial.polyfromroots([0.2, 0.8]) * 2.0
    s = s - np.array([s.sum(), 0, 0])  # shift so that u(1) = 0
    u_star = np.polyval(s[::-1], 0.3)  # both 0.3 and 0.7 reach it (symmetric about 0.5)
    alpha_max, _, _ = _choose(s, 0.0, 1.0, u_star, 0.0, 1.0, -10.0, 10.0, TIE_MAX)
    alpha_prev, _, _ = _choose(s, 0.0, 1.0, u_star, 0.0, 1.0, -10.0, 10.0, TIE_PREV, prev=0.25)
    assert alpha_max == pytest.approx(0.7, abs=1e-12)
    assert alpha_prev == pytest.approx(0.3, abs=1e-12)


def test_flat_criterion_with_zero_b1_takes_largest_alpha():
    s = np.array([-0.3, 0.1, 0.2])
    alpha, _, feasible = _choose(s, 0.1, 0.0, 0.0, -0.5, 0.9, -1.0, 1.0)
    assert feasible and alpha == 0.9


def test_no_feasible_alpha_returns_least_violation():
    s = np.array([2.0, -1.0])  # u = 2 - alpha, in [1, 3] over [-1, 1]: above u_max = 0.5
    alpha, u, feasible = _choose(s, 0.0, 1.0, 0.0, -1.0, 1.0, -0.5, 0.5)
    assert not feasible and alpha == 1.0 and u == pytest.approx(1.0)

"""Root kernels against numpy's companion-matrix roots."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.polynomial import max_root_modulus, poly_eval, real_roots_in

# numpy's companion-matrix roots, the reference here, are meaningless for coefficients near
# the underflow range; the kernel itself is exercised on those in the degenerate-case test
coefficient = st.floats(-5.0, 5.0).filter(lambda v: v == 0.0 or abs(v) > 1e-6)


def _workspaces(deg: int):
    return np.zeros(deg + 1), np.zeros((deg + 1, deg + 1)), np.zeros((2, deg + 1))


@settings(max_examples=300, deadline=None)
@given(st.lists(coefficient, min_size=2, max_size=8), st.floats(-3, 0), st.floats(0, 3))
def test_real_roots_in_interval_match_numpy(coefs, lo, hi):
    c = np.array(coefs)
    deg = c.size - 1
    if abs(c[-1]) < 1e-3:
        c[-1] = 1.0
    out, dwork, rwork = _workspaces(deg)
    count = real_roots_in(c, deg, lo, hi, out, dwork, rwork)
    found = out[:count]
    assert np.all(np.diff(found) > 0), "roots are ascending and distinct"
    assert np.all((found >= lo) & (found <= hi))
    scale = np.sum(np.abs(c))
    for r in found:
        assert abs(poly_eval(c, deg, r)) <= 1e-9 * scale
    reference = np.polynomial.Polynomial(c).trim().roots()
    real = reference[np.abs(reference.imag) < 1e-7].real
    # every clearly simple real root of numpy's inside the interval is found
    derivative = np.polynomial.Polynomial(c).deriv()
    for r in real[(real > lo + 1e-6) & (real < hi - 1e-6)]:
        if abs(derivative(r)) > 1e-3 * scale:
            assert np.min(np.abs(found - r)) < 1e-8


def test_real_roots_known_cubic_and_degenerate_cases():
    # (x - 0.2)(x + 0.5)(x - 0.9) expanded, ascending
    c = np.polynomial.polynomial.polyfromroots([0.2, -0.5, 0.9])
    out, dwork, rwork = _workspaces(3)
    n = real_roots_in(c, 3, -1.0, 1.0, out, dwork, rwork)
    assert n == 3
    np.testing.assert_allclose(out[:3], [-0.5, 0.2, 0.9], atol=1e-14)
    assert real_roots_in(c, 3, 0.3, 0.8, out, dwork, rwork) == 0
    zero_leading = np.array([0.5, -1.0, 0.0, 0.0])
    assert real_roots_in(zero_leading, 3, -1.0, 1.0, out, dwork, rwork) == 1
    assert out[0] == pytest.approx(0.5, abs=1e-15)
    assert real_roots_in(np.zeros(4), 3, -1.0, 1.0, out, dwork, rwork) == 0
    # a coefficient near underflow: p'(x) changes sign across x = 0 by values whose product
    # underflows; the roots +-0.5 of 1/16 - x^4 must still be found
    tiny = np.array([0.0625, 0.0, 6e-237, 0.0, -1.0])
    out, dwork, rwork = _workspaces(4)
    assert real_roots_in(tiny, 4, -1.0, 1.0, out, dwork, rwork) == 2
    np.testing.assert_allclose(out[:2], [-0.5, 0.5], atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(st.lists(coefficient, min_size=1, max_size=10))
def test_max_root_modulus_matches_numpy(coefs):
    a = np.array(coefs)
    z = np.zeros(a.size, dtype=complex)
    reference = np.max(np.abs(np.roots(np.r_[1.0, a])))
    assert max_root_modulus(a, a.size, z) == pytest.approx(reference, rel=1e-6, abs=1e-9)


def test_max_root_modulus_paper_plant_to_1e9():
    a = np.array([-2.54, 2.69, -1.05])
    assert max_root_modulus(a, 3, np.zeros(3, dtype=complex)) == pytest.approx(1.130660, abs=1e-6)
    reference = np.max(np.abs(np.roots(np.r_[1.0, a])))
    assert abs(max_root_modulus(a, 3, np.zeros(3, dtype=complex)) - reference) < 1e-9
    assert max_root_modulus(np.zeros(3), 3, np.zeros(3, dtype=complex)) == 0.0

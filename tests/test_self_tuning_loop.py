"""The self-tuning add-on as the paper has it: a constrained RLS identifier in its
prediction-error form (an ARMAX model), its law re-designed from the running estimate at every
sample, and the law's small-signal form against the kernel."""

import copy
import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_addon import ModePlant, run_loop

from bridge.wire import LAYOUT_TWO_AREA
from controller.addon import SelfTuningAddon
from controller.identifier import BETA_CAPPED, UPDATE_CONSTRAINED, crls_pem_update, crls_update
from controller.polynomial import max_root_modulus, max_root_modulus_from, roots_inside
from controller.profiles import FROZEN_ADDON, make_addon, warm_model

TS = 0.02


def _identify(y: np.ndarray, u: np.ndarray, e_order: int, pem: bool, forgetting: float = 1.0
              ) -> np.ndarray:
    """theta = [a1, a2, b1, b2, c1..] of an ARMAX(2, 2, e_order) fitted recursively: the
    regressor with the a-posteriori residuals, the gain along it filtered by 1 / C (pem)."""
    n = 4 + e_order
    theta, P = np.zeros(n), np.eye(n) * 1e4
    eh, psih = np.zeros(len(y)), np.zeros((len(y), n))
    work = np.zeros(3 * n)
    for t in range(3, len(y)):
        phi = np.r_[-y[t - 1], -y[t - 2], u[t - 1], u[t - 2],
                    [eh[t - 1 - j] for j in range(e_order)]]
        psi = phi.copy()
        if pem and e_order and max_root_modulus(theta[4:].copy(), e_order,
                                                np.zeros(e_order, complex)) < 0.98:
            for j in range(e_order):
                psi -= theta[4 + j] * psih[t - 1 - j]
        crls_pem_update(theta, P, phi, psi, y[t], forgetting, False, 0.5, BETA_CAPPED, 1e-12,
                        1e4, 0.0, work)
        eh[t] = y[t] - theta @ phi
        psih[t] = psi
    return theta


def test_the_prediction_error_form_removes_the_bias_a_coloured_noise_gives_rls():
    """y = B/A u + C/A e with C = 1 + 0.8 q^-1: least squares of the ARX model is biased
    (the equation error is coloured), the ARMAX model by recursive prediction error is not."""
    rng = np.random.default_rng(3)
    a, b, c = (-1.5, 0.7), (1.0, 0.5), 0.8
    n = 6000
    u = rng.choice((-1.0, 1.0), n)
    e = 0.5 * rng.standard_normal(n)
    y = np.zeros(n)
    for t in range(2, n):
        y[t] = -a[0] * y[t - 1] - a[1] * y[t - 2] + b[0] * u[t - 1] + b[1] * u[t - 2] \
            + e[t] + c * e[t - 1]
    truth = np.array([*a, *b])
    arx = _identify(y, u, 0, False)
    rml = _identify(y, u, 1, True)
    assert np.linalg.norm(arx[:4] - truth) > 0.05
    assert np.linalg.norm(rml[:4] - truth) < 0.02
    assert rml[4] == pytest.approx(c, abs=0.05)


def test_the_gain_along_phi_is_plain_crls_bit_for_bit():
    rng = np.random.default_rng(1)
    n = 6
    results = []
    for pem in (False, True):
        theta, P = rng.standard_normal(n) * 0 + 0.1, np.eye(n) * 10.0
        r = np.random.default_rng(2)
        for _ in range(50):
            phi = r.standard_normal(n)
            y = float(r.standard_normal())
            if pem:
                crls_pem_update(theta, P, phi, phi, y, 0.99, True, 0.5, BETA_CAPPED, 1e-12,
                                1e6, 0.0, np.zeros(3 * n))
            else:
                crls_update(theta, P, phi, y, 0.99, True, 0.5, BETA_CAPPED, 1e-12, 1e6, 0.0,
                            np.zeros(3 * n))
        results.append((theta.copy(), P.copy()))
    assert np.array_equal(results[0][0], results[1][0])
    assert np.array_equal(results[0][1], results[1][1])


def test_the_constraint_caps_a_large_step():
    theta, P = np.full(4, 0.2), np.eye(4) * 1e6
    phi = np.array([1.0, -1.0, 0.5, 0.2])
    before = theta.copy()
    _, beta, outcome = crls_pem_update(theta, P, phi, phi, 50.0, 1.0, True, 0.5, BETA_CAPPED,
                                       1e-12, 1e6, 0.0, np.zeros(12))
    assert outcome == UPDATE_CONSTRAINED and beta < 1.0
    assert np.linalg.norm(theta - before) == pytest.approx(0.5)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.95, 0.95), min_size=4, max_size=8),
       st.floats(1e-4, 1e-2))
def test_warm_started_roots_are_the_roots(roots, drift):
    """max_root_modulus_from, started from the roots of a nearby polynomial (a running
    estimate's last ones), finds the same largest modulus as numpy."""
    z0 = np.array(roots, dtype=complex)
    a0 = np.poly(z0).real[1:]
    work = np.zeros(len(roots), dtype=complex)
    max_root_modulus(a0, len(roots), work)
    a1 = a0 + drift * np.linspace(1.0, -1.0, len(roots))
    expected = np.max(np.abs(np.roots(np.r_[1.0, a1])))
    assert max_root_modulus_from(a1, len(roots), work) == pytest.approx(expected, abs=1e-7)


def test_the_law_is_re_designed_from_the_running_estimate_every_sample():
    """In service the default add-on re-designs its law at every sample the guard lets the
    identifier update, its mode moving with the estimate; the frozen variant keeps its
    commissioned model."""
    results = {}
    for variant in ("pi+st", "pi+st-frozen"):
        addon = make_addon(LAYOUT_TWO_AREA, variant)
        plant = ModePlant(noise=0.02, seed=5)
        u, modes = 0.0, []
        for k in range(round(60.0 / TS)):
            u = addon.step(plant.step(u), 0.0, u)
            if k >= round(50.0 / TS) and k % 100 == 0:
                modes.append(addon.mode)
        results[variant] = (addon.counters, modes)
    counters, modes = results["pi+st"]
    in_service = counters["t"] - round(40.0 / TS) - counters["frozen_updates"]
    assert counters["redesigns"] >= 0.9 * in_service
    assert len(set(modes)) == len(modes)  # the law's mode moves between looks
    frozen, frozen_modes = results["pi+st-frozen"]
    assert frozen["redesigns"] == 0 and len(set(frozen_modes)) == 1


def test_the_law_follows_a_changed_plant_without_probing_again():
    """The mode moves from 0.45 to 0.35 Hz with a kick: the law follows the estimate in
    closed loop and never stops to re-identify (the frozen variant's way). Slowly on this
    lone mode: 90 s later it is nearer the new mode than the old (the line-out cases of the
    adaptive study measure how fast on the plant)."""
    addon = SelfTuningAddon()
    run = run_loop(ModePlant(noise=0.02, seed=4), addon, 160.0, change_at=70.0,
                   new_mode=(0.35, 0.05))
    assert addon.counters["reidentifications"] == 0
    assert "reidentifying" not in run["status"]
    assert abs(addon.mode[0] - 0.35) < abs(addon.mode[0] - 0.45)


def test_the_state_space_form_is_the_kernels_small_signal_law():
    """Warm, with the design held (follow off) and inputs far from the limit and the fault
    hold, the kernel's outputs are the state-space form's, sample for sample."""
    addon = SelfTuningAddon(model=warm_model(), follow=False)
    A, B, C, D = addon.state_space()
    rng = np.random.default_rng(7)
    y = 1e-4 * np.cumsum(rng.standard_normal(400)) * 0.05
    z = np.zeros(A.shape[0])
    ours, kernel = [], []
    for value in y:
        ours.append(C @ z + D * value)
        z = A @ z + B * value
        kernel.append(addon.step(float(value), 0.0, kernel[-1] if kernel else 0.0))
    assert addon.counters["limited"] == 0 and addon.counters["jumps"] == 0
    assert np.max(np.abs(np.array(ours) - np.array(kernel))) < 1e-12 + 1e-9 * np.max(
        np.abs(kernel))


def test_the_frozen_variant_is_the_earlier_add_on():
    frozen = make_addon(LAYOUT_TWO_AREA, "pi+st-frozen")
    assert isinstance(frozen, SelfTuningAddon)
    for key, value in FROZEN_ADDON.items():
        assert getattr(frozen.config, key) == value
    assert frozen.config.follow is False and SelfTuningAddon().config.follow is True
    assert len(frozen.theta) == 2 * frozen.config.order
    assert math.isclose(frozen.config.forgetting, 0.999)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(-1.2, 1.2), min_size=1, max_size=8), st.floats(0.5, 1.2))
def test_the_schur_cohn_test_says_what_the_roots_say(values, radius):
    roots = np.array(values)
    a = np.poly(roots)[1:]
    largest = np.max(np.abs(np.roots(np.r_[1.0, a]))) if len(a) else 0.0
    if abs(largest - radius) < 1e-6:
        return  # on the circle: either answer
    assert roots_inside(a, len(a), radius, np.zeros(2 * (len(a) + 1))) == (largest < radius)


def test_an_add_on_pickles_and_copies_with_its_state():
    """Its compiled step (looked up once, not per call) is looked up again on unpickling."""
    addon = SelfTuningAddon()
    for k in range(300):
        addon.step(0.01 * math.sin(0.1 * k), 0.0, 0.0)
    expected = copy.deepcopy(addon).step(0.02, 0.0, 0.0)
    for twin in (pickle.loads(pickle.dumps(addon)), copy.deepcopy(addon)):
        assert twin.step(0.02, 0.0, 0.0) == expected

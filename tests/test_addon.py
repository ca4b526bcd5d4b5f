"""The self-tuning add-on: its dominant-mode design against mathematics, its state machine
against a plant whose mode is known exactly."""

import json
import math

import numpy as np
import pytest
from conftest import closed_loop_polynomial, match_roots
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from numba.core.runtime import _nrt_python, rtsys
from scipy.linalg import expm

from bridge.wire import CONTROL_STATUS
from controller.addon import AddonConfig, ModelError, SelfTuningAddon, load_model, save_model
from controller.addon_kernel import _alpha_within_limit, addon_step
from controller.mode_model import (
    design_mode_law,
    dominant_mode,
    lowpass_gain,
    mode_polynomials,
    to_control_rate,
)
from controller.profiles import FROZEN_ADDON

TS = 0.02


class ModePlant:
    """An inter-area-like mode sampled exactly (zero-order hold) at 20 ms:
    x' = A x + B u + E w, y = C x, with w an Ornstein-Uhlenbeck load noise (tau 0.5 s)."""

    def __init__(self, freq_hz=0.45, damping=0.05, gain=0.3, noise=0.0, seed=1) -> None:
        self.rng = np.random.default_rng(seed)
        self.noise = noise
        self.set_mode(freq_hz, damping, gain)
        self.x = np.zeros(3)

    def set_mode(self, freq_hz: float, damping: float, gain: float = 0.3) -> None:
        wn = 2 * math.pi * freq_hz / math.sqrt(1 - damping ** 2)
        A = np.array([[0.0, 1.0, 0.0], [-wn ** 2, -2 * damping * wn, wn ** 2],
                      [0.0, 0.0, -2.0]])  # third state: the load noise (OU, tau 0.5 s)
        B = np.array([0.0, gain * wn ** 2, 0.0])
        M = expm(np.block([[A, B[:, None]], [np.zeros((1, 4))]]) * TS)
        self.Ad, self.Bd = M[:3, :3], M[:3, 3]
        self.freq_hz, self.damping = freq_hz, damping

    def step(self, u: float) -> float:
        self.x = self.Ad @ self.x + self.Bd * u
        self.x[2] += self.noise * math.sqrt(2 * TS / 0.5) * self.rng.standard_normal()
        return float(self.x[0])


def run_loop(plant: ModePlant, addon: SelfTuningAddon | None, seconds: float,
             change_at: float | None = None, new_mode=(0.35, 0.05)) -> dict:
    """``change_at``: the mode changes with a kick (as a line opening would change it)."""
    n = round(seconds / TS)
    y = np.empty(n)
    u_out = np.zeros(n)
    status = []
    u = 0.0
    value = 0.0
    for k in range(n):
        if change_at is not None and k == round(change_at / TS):
            plant.set_mode(*new_mode)
            plant.x[0] += 0.3
        if addon is not None:
            u = addon.step(value, 0.0, u)
            status.append(addon.status)
        value = plant.step(u)
        y[k] = value
        u_out[k] = u
    return {"y": y, "u": u_out, "status": status}


def _mode_of(addon: SelfTuningAddon) -> tuple[float, float]:
    return addon.mode


# --- the dominant-mode model and its design ---------------------------------------------

def test_dominant_mode_is_the_pole_and_residue_numpy_finds():
    rng = np.random.default_rng(3)
    poles = np.array([0.95 * np.exp(0.27j), 0.95 * np.exp(-0.27j), 0.6 * np.exp(1.4j),
                      0.6 * np.exp(-1.4j), 0.8, -0.3])
    a = np.real(np.poly(poles))[1:]
    b = rng.normal(size=6) * 0.1
    found, p, r = dominant_mode(a, b, 0.1, 0.2, 1.0, np.zeros(6, dtype=complex))
    assert found
    assert abs(p - poles[0]) < 1e-10  # 0.27 rad at 100 ms = 0.43 Hz; 1.4 rad is 2.2 Hz
    dA = np.polyder(np.r_[1.0, a])
    np.testing.assert_allclose(r, np.polyval(b, p) / np.polyval(dA, p), rtol=1e-9)
    assert not dominant_mode(a, b, 0.1, 1.0, 1.5, np.zeros(6, dtype=complex))[0]


@settings(deadline=None)
@given(st.floats(0.2, 1.0), st.floats(0.0, 0.3), st.floats(-np.pi, np.pi))
def test_to_control_rate_is_the_same_continuous_mode_sampled_faster(freq, zeta, angle):
    """For r/(s - lam) held and sampled at T the residue is r (e^{lam T} - 1)/lam: the 100 ms
    mode converted must be the 20 ms one exactly."""
    w = 2 * np.pi * freq
    lam = complex(-zeta * w, w * math.sqrt(1 - zeta ** 2))
    r = 0.01 * np.exp(1j * angle)
    p100, r100 = np.exp(lam * 0.1), r * (np.exp(lam * 0.1) - 1) / lam
    p20, r20 = to_control_rate(p100, r100, 5)
    assert abs(p20 - np.exp(lam * TS)) < 1e-12
    assert abs(r20 - r * (np.exp(lam * TS) - 1) / lam) < 1e-12 * abs(r) + 1e-15


@settings(deadline=None)
@given(st.floats(0.9, 0.999), st.floats(0.01, 0.2), st.floats(-np.pi, np.pi),
       st.floats(0.85, 0.999))
def test_the_mode_law_moves_the_mode_radially_by_alpha(radius, angle, phase, alpha):
    p = radius * np.exp(1j * angle)
    r = 0.004 * np.exp(1j * phase)
    lp = math.exp(-2 * math.pi * 1.0 * TS)
    a, b = np.zeros(2), np.zeros(2)
    mode_polynomials(p, r, lp, 2, a, b)
    p1, p2, mwork = np.zeros(3), np.zeros(3), np.zeros((3, 12))
    cond = design_mode_law(a, b, mwork, p1, p2)
    assert math.isfinite(cond)
    # omega(alpha) = (alpha - 1) P1 + (alpha^2 - 1) P2 are the gains [f1, g0, g1]
    omega = (alpha - 1) * p1 + (alpha ** 2 - 1) * p2
    T = closed_loop_polynomial(a, b, omega[:1], omega[1:])
    assert match_roots(np.roots(T), [alpha * p, alpha * np.conj(p), 0.0]) < 1e-6


def test_the_law_sees_the_mode_through_its_output_filter():
    """B/A of the design is the residue at p of mode x filter: r H(p)."""
    p = 0.99 * np.exp(0.06j)
    r = 0.003 - 0.002j
    lp = math.exp(-2 * math.pi * TS)
    a, b = np.zeros(2), np.zeros(2)
    mode_polynomials(p, r, lp, 2, a, b)
    # residue of (b1 z + b2)/(z^2 + a1 z + a2) at p
    residue = (b[0] * p + b[1]) / (2 * p + a[0])
    h = ((1 - lp) / (1 - lp / p)) ** 2
    assert abs(residue - r * h) < 1e-14
    assert abs(lowpass_gain(p, lp, 2) - h) < 1e-15


@settings(deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-0.3, 0.3), st.floats(0.9, 0.999),
       st.floats(0.05, 0.6))
def test_alpha_within_limit_is_the_nearest_admissible_alpha(s1, s2, c0, alpha_t, u_max):
    def u(a):
        return c0 + s1 * (a - 1) + s2 * (a * a - 1)
    alpha = _alpha_within_limit(c0, s1, s2, alpha_t, u_max)
    assert alpha_t <= alpha <= 1.0
    grid = np.linspace(alpha_t, 1.0, 2001)
    admissible = grid[np.abs(u(grid)) <= u_max]
    if admissible.size:
        assert abs(u(alpha)) <= u_max + 1e-9
        assert alpha <= admissible[0] + 1e-3
    else:
        assert alpha == 1.0


# --- the add-on on a known plant ---------------------------------------------------------

@pytest.fixture(scope="module")
def commissioned():
    """The add-on from no model on a 0.45 Hz, 5 % mode with load noise: 100 s."""
    plant = ModePlant(noise=0.02, seed=1)
    addon = SelfTuningAddon()
    run = run_loop(plant, addon, 100.0)
    return addon, run


def test_it_probes_then_puts_its_model_in_service(commissioned):
    addon, run = commissioned
    n_probe = round(addon.config.commission_s / TS)
    assert set(run["status"][:n_probe - 1]) == {"probing"}
    assert run["status"][-1] == "in service"
    probe = run["u"][5:n_probe - 1]
    assert np.allclose(np.abs(probe), addon.config.probe_amplitude)  # +-0.06 PRBS
    assert np.all(np.abs(run["u"]) <= 0.55 + 1e-12)
    assert addon.counters["commissions"] == 1
    freq, damping = addon.mode
    assert freq == pytest.approx(0.45, rel=0.05)
    assert abs(damping - 0.05) < 0.05


def test_in_service_it_damps_the_mode(commissioned):
    addon, run = commissioned
    alone = run_loop(ModePlant(noise=0.02, seed=1), None, 100.0)
    late = slice(round(60 / TS), None)
    assert np.std(run["y"][late]) < 0.7 * np.std(alone["y"][late])
    assert addon.alpha < 1.0  # the law is shifting


def test_a_damped_ringdown_after_a_kick():
    addon = SelfTuningAddon()
    plant = ModePlant(noise=0.02, seed=2)
    run_loop(plant, addon, 60.0)
    plant.x[0] += 0.5  # a disturbance: the guard holds the identifier, the law damps it
    with_addon = run_loop(plant, addon, 20.0)
    reference = ModePlant(noise=0.02, seed=2)
    run_loop(reference, None, 60.0)
    reference.x[0] += 0.5
    alone = run_loop(reference, None, 20.0)
    assert np.sqrt(np.mean(with_addon["y"] ** 2)) < 0.6 * np.sqrt(np.mean(alone["y"] ** 2))
    assert "frozen" in with_addon["status"]
    assert addon.counters["reidentifications"] == 0  # a ringdown is not a new plant


def test_without_probing_it_never_excites_the_plant(commissioned):
    """From no model, forbidden to probe, the add-on waits: data in which its input never
    moves say nothing about how that input acts (B), however much the loads excite the
    mode. Started warm it goes in service at once, and never probes either."""
    addon = SelfTuningAddon(probe=False)
    run = run_loop(ModePlant(noise=0.03, seed=3), addon, 120.0)
    assert set(run["status"]) == {"waiting"}
    assert np.all(run["u"] == 0.0)
    assert not addon.in_service
    warm = SelfTuningAddon(probe=False, model=commissioned[0].model())
    run = run_loop(ModePlant(noise=0.02, seed=3), warm, 30.0)
    assert "probing" not in run["status"] and "waiting" not in run["status"]


def test_the_frozen_add_on_reidentifies_when_the_plant_changes():
    """pi+st-frozen, whose model changes only by commissioning. The mode moves from 0.45 Hz
    to 0.30 Hz with a kick (a line opening would): the
    identifier, tracking in closed loop, leaves the model in service behind; the add-on
    stops its law, probes again and puts the new mode in service (here 75 s after the
    change: closed-loop data say little, so it is slow)."""
    addon = SelfTuningAddon(**FROZEN_ADDON)
    run = run_loop(ModePlant(noise=0.02, seed=4), addon, 240.0, change_at=70.0,
                   new_mode=(0.30, 0.03))
    assert addon.counters["reidentifications"] == 1
    assert "reidentifying" in run["status"][round(70 / TS):]
    assert addon.mode[0] == pytest.approx(0.30, rel=0.05)
    assert run["status"][-1] == "in service"


def test_a_faults_step_is_held_from_the_law_an_oscillation_is_not(commissioned):
    """A fault applied for 3 samples: the law sees the sample before it instead (its output
    equals that of a twin fed the held value); a large smooth swing is never held; a lasting
    step (a new operating point) is taken after jump_max_s."""
    model = commissioned[0].model()
    swing = 0.6 * np.sin(2 * np.pi * 0.45 * TS * np.arange(500))
    pulse = swing.copy()
    pulse[300:303] -= 1.2
    held = swing.copy()
    held[300:303] = swing[299]
    outputs = {}
    for name, ys in (("swing", swing), ("pulse", pulse), ("held", held)):
        addon = SelfTuningAddon(model=model)
        outputs[name] = np.array([addon.step(y, 0.0) for y in ys])
        outputs[name + " jumps"] = addon.counters["jumps"]
    assert outputs["swing jumps"] == outputs["held jumps"] == 0
    assert outputs["pulse jumps"] == 1
    assert np.array_equal(outputs["pulse"], outputs["held"])
    step = swing.copy()
    step[300:] += 1.2
    addon = SelfTuningAddon(model=model)
    u = np.array([addon.step(y, 0.0) for y in step])
    n_hold = round(addon.config.jump_max_s / TS)
    twin = SelfTuningAddon(model=model)
    u_twin = [twin.step(y, 0.0) for y in np.r_[swing[:300], np.full(n_hold, swing[299])]]
    assert np.array_equal(u[:300 + n_hold], u_twin)
    assert addon._sc("x_held") == step[-1]  # taken: the law follows the new level
    assert addon.counters["jumps"] == 1


def test_covariance_stays_bounded_in_quiet_operation(commissioned):
    addon, _ = commissioned
    for _ in range(30_000):  # ten minutes of nothing at all
        addon.step(0.0, 0.0, 0.0)
    assert np.trace(addon._st.P) <= addon.config.trace_max * (1 + 1e-9)
    assert addon.status == "in service"


def test_the_effort_rule_backs_off_a_law_that_rings():
    """A sustained, large 1.2 Hz swing in quiet operation: the law's output stays large, so
    the rule halves the shift (alpha toward 1) until it is quiet."""
    addon = SelfTuningAddon()
    run_loop(ModePlant(noise=0.02, seed=5), addon, 50.0)
    alphas = []
    for k in range(round(20 / TS)):
        addon.step(0.4 * math.sin(2 * math.pi * 1.2 * k * TS), 0.0, addon.u)
        alphas.append(addon.alpha)
    assert addon.counters["effort_cuts"] >= 1
    assert max(alphas[-100:]) > math.exp(-1.5 * TS * 0.9)


def test_a_model_goes_to_a_file_and_back(tmp_path, commissioned):
    addon, _ = commissioned
    path = save_model(addon.model(), tmp_path / "m.json", note="test")
    warm = SelfTuningAddon(model=load_model(path))
    assert warm.status == "in service" and warm.in_service
    assert warm.mode == pytest.approx(addon.mode, rel=1e-12)
    run = run_loop(ModePlant(noise=0.02, seed=6), warm, 5.0)
    assert "probing" not in run["status"]
    bad = json.loads(path.read_text())
    for change, message in ((("order", 6), "order"), (("kind", "x"), "not a"),
                            (("theta", [math.nan] * 16), "finite"),
                            (("validity", -1), "validity"), (("version", 9), "version")):
        with pytest.raises(ModelError, match=message):
            SelfTuningAddon(model={**bad, change[0]: change[1]})
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ModelError, match="not valid JSON"):
        load_model(tmp_path / "broken.json")
    with pytest.raises(ModelError, match="still commissioning"):
        SelfTuningAddon().model()


def test_a_non_finite_sample_is_rejected_and_changes_nothing(commissioned):
    addon, _ = commissioned
    before = [np.copy(a) for a in addon._st]
    u = addon.u
    assert addon.step(math.nan, 0.0, 0.0) == u
    assert addon.status == "rejected"
    after = list(addon._st)
    for old, new in zip(before[1:], after[1:], strict=True):
        np.testing.assert_array_equal(old, new)
    assert addon.counters["rejected"] == 1
    addon.step(0.0, 0.0, u)
    assert addon.status == "in service"


def test_the_one_step_rule_keeps_alpha_and_u_in_bounds():
    addon = SelfTuningAddon(alpha_rule="one-step", alpha_min=0.95)
    run = run_loop(ModePlant(noise=0.02, seed=7), addon, 60.0)
    assert 0.95 - 1e-12 <= addon.alpha <= 1.0
    assert np.all(np.abs(run["u"]) <= 0.55 + 1e-12)


def test_state_codes_are_the_wire_contracts():
    for name in ("waiting", "probing", "in service", "frozen", "reidentifying", "rejected"):
        assert name in CONTROL_STATUS
    assert CONTROL_STATUS[:4] == ("warmup", "active", "singular", "rejected")


@pytest.mark.parametrize("kwargs, message", [
    ({"u_max": 0.0}, "u_max must be positive"),
    ({"order": 20}, "order must be an integer"),
    ({"probe_amplitude": 0.9}, "probe_amplitude must lie in"),
    ({"band_hz": (0.2, 6.0)}, "band_hz must be"),
    ({"alpha_rule": "best"}, "alpha_rule must be one of"),
    ({"forgetting": 1.5}, "forgetting must lie in"),
    ({"reidentify_ratio": 1.0}, "reidentify_ratio must exceed 1"),
    ({"p0": math.inf}, "p0 must be a finite number"),
])
def test_bad_parameters_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AddonConfig(**kwargs)


@njit
def _samples(params, state, ys):
    u = 0.0
    for k in range(ys.shape[0]):
        u = addon_step(params, state, ys[k], 0.0, u, True)
    return u


def test_the_kernel_does_not_allocate():
    """The NRT allocation count of 1 sample and of 6000 more (probing, commissioning, the law
    in service, a fault held) inside one compiled loop is the same (tests/test_two_area.py
    shows the count catches a kernel that allocates)."""
    addon = SelfTuningAddon()
    rng = np.random.default_rng(1)
    ys = (0.02 * np.sin(2 * math.pi * 0.45 * TS * np.arange(6001))
          + 0.005 * rng.standard_normal(6001))
    ys[4000:4003] -= 1.2
    _samples(addon._par, addon._st, ys[:1])
    addon.reset()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        _samples(addon._par, addon._st, ys[:1])
        one = rtsys.get_allocation_stats().alloc - before
        before = rtsys.get_allocation_stats().alloc
        _samples(addon._par, addon._st, ys[1:])
        many = rtsys.get_allocation_stats().alloc - before
    finally:
        _nrt_python.memsys_disable_stats()
    assert many == one
    assert addon.status == "in service" and addon.counters["jumps"] == 1

"""Commissioning the add-ons: the models they start from.

``commission_addon`` lets a self-tuning add-on commission itself (its own probe, with
ambient excitation) and returns its model: the packaged
``controller/data/two_area_addon_model.json`` that ``pi+st`` starts warm from in Table II (and
``two_area_frozen_model.json``, ``pi+st-frozen``'s).

The rest is the fixed add-on's (``pi+st-fixed``) commissioning:

The self-tuning add-on cannot learn the inter-area dynamics from nothing inside the few seconds
of a fault's ringdown: under its own pole-shift feedback the ARX regressors are linearly
dependent (u(t-1) is a combination of the past filtered y and u the law used), so closed-loop
CRLS drifts along a family of models that all explain the data (docs/ARCHITECTURE.md, measured).
A damping controller is therefore commissioned the way an adaptive PSS is: the plant is probed
open loop with a small PRBS on the add-on input, an ARX model of the conditioned signal is
fitted by least squares, and the controller starts from it, adapting slowly from there.

``commission`` runs that test on the batch plant and writes the model as JSON; the packaged
``controller/data/two_area_model.json`` was made by ``upfc-hil study commission --addon
pi+st-fixed`` with the defaults below, and a test checks that it reproduces.
"""

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import lfilter

from bridge.settings import PLANT_WITH_ADDON
from bridge.wire import LAYOUT_TWO_AREA, SAMPLE_TIME_S
from controller.addon import SelfTuningAddon
from controller.profiles import ADDON_CONDITIONING, make_addon
from controller.self_tuning import prefilter_coefficients
from emulator.ambient import Ambient
from emulator.scenarios import CONDITIONS
from emulator.two_area import TwoAreaPlant
from tools.drivers.stepping import ClosedLoop


@dataclass(frozen=True)
class Probe:
    """The probing test: a PRBS of +-amplitude on the add-on input, each value held ``hold``
    controller samples, on an undisturbed plant at one condition."""

    condition: str = "II"
    amplitude: float = 0.05
    hold: int = 5
    duration_s: float = 18.5
    settle_s: float = 1.0
    """Samples before this are not fitted (the prefilter's start-up)."""
    seed: int = 1
    dt: float = 1e-3


class _Prbs:
    """The probe as the law of the closed loop: a new +-amplitude every ``hold`` samples,
    recording the raw P78 deviation and the applied input it is given at each sample."""

    def __init__(self, probe: Probe, n: int) -> None:
        self.probe = probe
        self.raw = np.empty(n)
        self.applied = np.empty(n)
        self.reset()

    def step(self, y: float, y_ref: float, u_applied: float, measurement: np.ndarray) -> float:
        self.raw[self.j], self.applied[self.j] = y, u_applied
        if self.j % self.probe.hold == 0:
            self.u = self.probe.amplitude * self.rng.choice((-1.0, 1.0))
        self.j += 1
        return self.u

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.probe.seed)
        self.j = 0
        self.u = 0.0


def probe_data(probe: Probe) -> tuple[np.ndarray, np.ndarray]:
    """(y, u) per controller sample: the conditioned P78 deviation, and the add-on input that
    reached the plant over the interval before each sample (the identifier's u(t-1))."""
    if probe.condition not in CONDITIONS:
        raise ValueError(f"unknown condition {probe.condition!r}; use {', '.join(CONDITIONS)}")
    if not (0.0 < probe.amplitude <= 0.55 and probe.hold >= 1
            and probe.duration_s > probe.settle_s + 1.0):
        raise ValueError(f"bad probe {probe}")
    plant = TwoAreaPlant(CONDITIONS[probe.condition], PLANT_WITH_ADDON, probe.dt)
    plant.reset()
    law = _Prbs(probe, round(probe.duration_s / SAMPLE_TIME_S))
    loop = ClosedLoop(plant, law, np.empty((0, 0)), columns=plant.recording(()))
    loop.run(law.raw.size * loop.every)
    raw, applied = law.raw, law.applied
    c = prefilter_coefficients(ADDON_CONDITIONING["washout_s"],
                               ADDON_CONDITIONING["lowpass_hz"], SAMPLE_TIME_S)
    return lfilter(c[:3], np.r_[1.0, c[3:]], raw), applied


def fit_arx(y: np.ndarray, u: np.ndarray, na: int, nb: int, first: int) -> tuple[np.ndarray,
                                                                                 float]:
    """Least-squares theta = [a1..a_na, b1..b_nb] of y(t) = -sum a_i y(t-i) + sum b_i u(t-i)
    (u[t] is the input over [t-1, t), the identifier's layout), and the residual RMS."""
    start = max(first, na, nb - 1)
    rows = [np.r_[-y[t - na:t][::-1], u[t - nb + 1:t + 1][::-1]] for t in range(start, y.size)]
    X = np.array(rows)
    target = y[start:]
    theta, *_ = np.linalg.lstsq(X, target, rcond=None)
    return theta, float(np.sqrt(np.mean((target - X @ theta) ** 2)))


def commission(probe: Probe = Probe()) -> dict:
    """The model for the add-on's profile, with how it was made and how well it fits."""
    # orders: ints in the profile (its dict's values type as float, the filter's being floats)
    na, nb = int(ADDON_CONDITIONING["na"]), int(ADDON_CONDITIONING["nb"])
    y, u = probe_data(probe)
    theta, rms = fit_arx(y, u, na, nb, round(probe.settle_s / SAMPLE_TIME_S))
    a_roots = np.roots(np.r_[1.0, theta[:na]])
    s = np.log(a_roots.astype(complex)) / SAMPLE_TIME_S
    return {"theta": theta.tolist(), "na": na, "nb": nb, "ts": SAMPLE_TIME_S,
            "conditioning": dict(ADDON_CONDITIONING),
            "probe": {k: getattr(probe, k) for k in Probe.__dataclass_fields__},
            "fit_residual_rms": rms, "signal_rms": float(np.std(y)),
            "a_roots": [[float(z.real), float(z.imag)] for z in a_roots],
            "modes": [{"freq_hz": float(abs(v.imag) / (2 * np.pi)),
                       "damping_ratio": float(-v.real / abs(v))}
                      for z, v in zip(a_roots, s, strict=True) if z.imag > 1e-12],
            "made_by": "upfc-hil study commission"}


def write_model(model: dict, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(model, indent=2) + "\n")
    return path


REFINE_S = 60.0
"""How long ``pi+st`` runs in service after its commissioning before its model is taken:
its law follows the estimate, which goes on learning in closed loop (``pi+st-frozen``'s
model changes only by commissioning: it is taken at once)."""


def commission_addon(condition: str = "II", seed: int = 1, probe_amplitude: float | None = None,
                     commission_s: float | None = None, dt: float = 1e-3,
                     variant: str = "pi+st") -> dict:
    """A self-tuning add-on variant commissioning itself: it probes the plant at ``condition``
    with ambient excitation (seed ``seed``) from no model until its model is in service (and
    ``pi+st`` then REFINE_S in service); returns that model with how it was made (what the
    variant starts warm from). The probe's amplitude and duration default to the add-on's
    own."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; use {', '.join(CONDITIONS)}")
    ambient = Ambient(seed=seed)
    overrides: dict[str, Any] = {k: v for k, v in (("probe_amplitude", probe_amplitude),
                                                   ("commission_s", commission_s))
                                 if v is not None}
    addon = make_addon(LAYOUT_TWO_AREA, variant, overrides)
    if not isinstance(addon, SelfTuningAddon):
        raise ValueError(f"{variant} is not a self-tuning add-on (use pi+st or pi+st-frozen)")
    refine_s = REFINE_S if addon.config.follow else 0.0
    probe_amplitude = addon.config.probe_amplitude
    commission_s = addon.config.commission_s
    plant = TwoAreaPlant(CONDITIONS[condition], PLANT_WITH_ADDON, dt, ambient=ambient)
    plant.reset()
    loop = ClosedLoop(plant, addon, np.empty((0, 0)), columns=plant.recording(()))
    for _ in range(round(4 * commission_s / SAMPLE_TIME_S)):
        loop.sample()
        if addon.in_service:
            break
        loop.run(loop.k + loop.every)
    else:
        raise RuntimeError(f"the add-on found no usable mode at condition {condition} in "
                           f"{4 * commission_s:g} s of probing")
    commissioned_at = plant.time
    for _ in range(round(refine_s / SAMPLE_TIME_S)):
        loop.run(loop.k + loop.every)
        loop.sample()
    return {**addon.model(), "condition": condition, "ambient": ambient.as_dict(),
            "probe_amplitude": probe_amplitude, "commission_s": commission_s,
            "commissioned_at_s": commissioned_at, "in_service_s": refine_s,
            "variant": variant, "made_by": "upfc-hil study commission"}

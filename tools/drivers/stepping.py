"""Lean batch stepping of the two-area plant with an add-on: the plant's one-kernel
``run`` between the add-on's samples, recording only P78, the applied add-on input and the
G1 - G3 rotor angle. The studies that need figures rather than full recordings (the
adaptive study, the sweeps) step this way: it costs a fraction of ``batch.simulate``'s
per-step Python work and the plant takes the same steps, bit for bit."""

import math

import numpy as np

from bridge.wire import ADDON_VARIANTS, LAYOUT_TWO_AREA, SAMPLE_TIME_S, WITHOUT_ADDON
from controller.addon import SelfTuningAddon
from controller.laws import GuardedLaw, guarded
from controller.profiles import make_addon, warm_model
from controller.self_tuning import SelfTuningController
from emulator.two_area import TwoAreaPlant

STUDY_SETTINGS = (*WITHOUT_ADDON, *ADDON_VARIANTS, "pi+st-warm", "pi+pod")
"""A study's settings: the plant's PI controls without (none) or with (pi) their add-on
input, an add-on variant (pi+st from no model: it probes, then damps), pi+st started warm
from the model it commissioned itself at condition II (Table II's pi+st column), or a law as
the add-on (pi+pod: the lead-lag POD; pi+LAW: any ``controller.laws`` law)."""


class Recorder:
    """Per step: P78 (pu), the add-on input that reached the plant, the G1 - G3 rotor angle."""

    def __init__(self, n: int, dt: float, t0: float) -> None:
        self.t = t0 + dt * np.arange(n)
        self.data = np.full((n, 3), np.nan)
        self.n = 0

    @property
    def p78(self) -> np.ndarray:
        """MW."""
        return 100.0 * self.data[:, 0]

    @property
    def u(self) -> np.ndarray:
        return self.data[:, 1]


def advance(plant: TwoAreaPlant, ctl, until_s: float, rec: Recorder) -> bool:
    """Step plant and add-on (None: none; any ``controller.laws.Law``-like add-on) to
    ``until_s``; False when synchronism was lost
    (the two areas' machines 180 degrees apart from where they started, or P78 not finite;
    the run stops there)."""
    every = round(SAMPLE_TIME_S / plant.dt)
    k = round(plant.time / plant.dt)
    k_end = round(until_s / plant.dt)
    reference = rec.data[0, 2] if rec.n else None
    while k < k_end:
        if ctl is not None and k % every == 0:
            measured = plant.measurement()
            plant.u = ctl.step(*plant.controller_inputs(measured), measured)
        n = min(k_end - k, every - k % every)
        plant.run(n, rec.data, rec.n)
        chunk = rec.data[rec.n : rec.n + n]
        reference = chunk[0, 2] if reference is None else reference
        rec.n += n
        k += n
        if not (np.all(np.abs(chunk[:, 2] - reference) < math.pi)
                and np.all(np.isfinite(chunk[:, 0]))):
            return False
    return True


def is_law_setting(setting: str) -> bool:
    """pi+LAW: a ``controller.laws`` law as the add-on (not an add-on variant)."""
    return setting.startswith("pi+") and setting not in (*ADDON_VARIANTS, "pi+st-warm")


def study_addon(setting: str, overrides: dict | None = None, warm: dict | None = None
                ) -> SelfTuningAddon | SelfTuningController | GuardedLaw | None:
    """The add-on of a study ``setting`` (None for none and pi); ``overrides`` are the
    self-tuning add-on's parameters (pi+st and its warm start), ``warm`` the warm start's
    model (default: the packaged one)."""
    if setting not in STUDY_SETTINGS and not is_law_setting(setting):
        raise ValueError(f"setting must be one of {STUDY_SETTINGS} or pi+LAW, got "
                         f"{setting!r}")
    if setting in WITHOUT_ADDON:
        return None
    if is_law_setting(setting):
        return guarded(setting[3:])
    if setting == "pi+st-warm":
        return make_addon(LAYOUT_TWO_AREA, "pi+st", overrides,
                          model=warm_model() if warm is None else warm)
    return make_addon(LAYOUT_TWO_AREA, setting, overrides if setting == "pi+st" else None)

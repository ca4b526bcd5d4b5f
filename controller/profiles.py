"""The controllers per plant, keyed by the measurement layout on the wire, and the add-on
variants of the two-area plant.

One table serves the batch studies and the controller process, so that a lockstep run over
Zenoh and a batch run of the same scenario configure the same controller (``make_addon``).

The two-area plant's add-on comes in four variants (``ADDON_VARIANTS``):

- ``pi+st``: the self-tuning add-on (``controller.addon``): it commissions itself online from
  no model (or starts warm from a saved one), identifies an ARMAX model with the paper's
  constrained RLS in its prediction-error form and re-designs its pole-shift law from the
  running estimate every sample;
- ``pi+st-frozen``: the same add-on with the model in service frozen between commissionings
  (plain RLS of an ARX model every 100 ms, the law designed once per commissioned model):
  the ``pi+st`` of the releases before this one, ``FROZEN_ADDON``;
- ``pi+st-fixed``: the add-on of the first round, a pole-shift law with alpha fixed at a decay
  shift of ADDON_DECAY_SHIFT per second on an ARX(4, 4) model commissioned offline at
  condition II (``tools/studies/commission.py``) that adapts slowly from it (docs/ARCHITECTURE.md,
  "The fixed add-on");
- ``pi+st-spec``: the paper's algorithm exactly as docs/CONTROLLER-SPEC.md specifies it
  (``SPEC_ST_ADDON``).
"""

import json
import math
from functools import cache
from importlib import resources

from bridge.wire import ADDON_VARIANTS, LAYOUT_SISO, LAYOUT_TWO_AREA, SAMPLE_TIME_S
from controller.addon import SelfTuningAddon
from controller.self_tuning import SelfTuningController

ADDON_DECAY_SHIFT = 0.4
"""1/s added to the decay rate of every identified pole: alpha = exp(-0.4 Ts)."""
ADDON_CONDITIONING = {"na": 4, "nb": 4, "washout_s": 3.0, "lowpass_hz": 1.5, "ts": SAMPLE_TIME_S}
"""What the commissioned model was fitted with; the controller must condition the same way."""
MODEL_FILE = "two_area_model.json"
"""The fixed add-on's model (``upfc-hil study commission --addon pi+st-fixed``)."""
WARM_MODEL_FILES = {"pi+st": "two_area_addon_model.json",
                    "pi+st-frozen": "two_area_frozen_model.json"}
"""The self-tuning add-ons' own commissionings at condition II (``upfc-hil study commission
--addon VARIANT``): what ``pi+st`` and ``pi+st-frozen`` start warm from in Table II."""
FROZEN_ADDON = {"noise_order": 0, "pem": False, "interleave": False, "constrain": False,
                "follow": False, "effort_rms_max": 0.15}
"""``pi+st-frozen``'s ``AddonConfig`` overrides: the add-on as it was before its law followed
the identifier (docs/ARCHITECTURE.md, "The self-tuning add-on")."""
SELF_TUNING_VARIANTS = {"pi+st": {}, "pi+st-frozen": FROZEN_ADDON}
"""The variants that are a ``SelfTuningAddon``, with their configuration."""

SPEC_ST_ADDON = {"na": 3, "nb": 3, "u_min": -0.55, "u_max": 0.55, "alpha_min": 0.5,
                 "alpha_max": 1.0, "theta0": None, "p0": 1e6, "t_on": 8, "washout_s": 0.0,
                 "lowpass_hz": 0.0, "ts": SAMPLE_TIME_S, "freeze_ratio": 0.0, "freeze_floor": 0.0,
                 "freeze_hold": 0}
"""The add-on as docs/CONTROLLER-SPEC.md section 9 specifies it (every key of the two-area profile,
so that it
replaces the profile when merged over it): ARX(3, 3) from theta = 0, alpha optimised over
[0.5, 1], no conditioning, no guard."""


@cache
def commissioned_model() -> dict:
    """The packaged commissioned model (made by ``upfc-hil study commission --addon
    pi+st-fixed``)."""
    model = json.loads(resources.files("controller").joinpath("data", MODEL_FILE).read_text())
    if model.get("conditioning") != ADDON_CONDITIONING:
        raise ValueError(f"controller/data/{MODEL_FILE} was fitted with "
                         f"{model.get('conditioning')}, the profile conditions with "
                         f"{ADDON_CONDITIONING}: run upfc-hil study commission --addon "
                         "pi+st-fixed again")
    return model


@cache
def warm_model(variant: str = "pi+st") -> dict:
    """The packaged model a self-tuning add-on variant commissioned itself at condition II."""
    return json.loads(resources.files("controller").joinpath("data", WARM_MODEL_FILES[variant])
                      .read_text())


def _two_area_addon() -> dict:
    alpha = math.exp(-ADDON_DECAY_SHIFT * SAMPLE_TIME_S)
    return {**ADDON_CONDITIONING, "u_min": -0.55, "u_max": 0.55,
            "alpha_min": alpha, "alpha_max": alpha,
            "theta0": tuple(commissioned_model()["theta"]), "p0": 1e-3, "t_on": 0,
            "freeze_ratio": 4.0, "freeze_floor": 0.02, "freeze_hold": round(1.0 / SAMPLE_TIME_S)}


def addon_profile(layout: int) -> dict:
    """SelfTuningController keyword arguments for a plant's measurement layout (the two-area
    plant's: the fixed add-on's)."""
    if layout == LAYOUT_SISO:
        # the paper's SISO test: limits +-1 and the full alpha interval (docs/CONTROLLER-SPEC.md 6,
        # 7.4a)
        return {"u_min": -1.0, "u_max": 1.0, "alpha_min": -1.0}
    if layout == LAYOUT_TWO_AREA:
        return _two_area_addon()
    raise ValueError(f"no controller profile for measurement layout {layout}")


def addon_overrides(layout: int, variant: str = "pi+st", u_limit: float | None = None,
                    alpha_min: float | None = None, probe: bool = True) -> dict:
    """The command line's controller settings as ``make_addon`` overrides: a symmetric |u|
    limit, alpha's lower bound (the self-tuning add-on's one-step rule), probing allowed."""
    overrides: dict = {} if alpha_min is None else {"alpha_min": alpha_min}
    self_tuning = layout == LAYOUT_TWO_AREA and variant in SELF_TUNING_VARIANTS
    if u_limit is not None:
        overrides.update({"u_max": u_limit} if self_tuning
                         else {"u_min": -u_limit, "u_max": u_limit})
    if not probe:
        if not self_tuning:
            raise ValueError(f"--no-probe is the self-tuning add-ons' (pi+st, pi+st-frozen), "
                             f"not {variant}'s")
        overrides["probe"] = False
    return overrides


def make_addon(layout: int, variant: str = "pi+st", overrides: dict | None = None,
               model: dict | None = None) -> SelfTuningAddon | SelfTuningController:
    """The controller a plant's measurements are answered by: the SISO test's, or one of the
    two-area add-on ``variant``s. ``overrides`` are the controller's keyword parameters;
    ``model`` starts the self-tuning add-on warm (``controller.addon.load_model``)."""
    overrides = dict(overrides or {})
    if layout == LAYOUT_SISO:
        return SelfTuningController(**{**addon_profile(LAYOUT_SISO), **overrides})
    if layout != LAYOUT_TWO_AREA:
        raise ValueError(f"no controller for measurement layout {layout}")
    if variant not in ADDON_VARIANTS:
        raise ValueError(f"add-on must be one of {ADDON_VARIANTS}, got {variant!r}")
    if variant in SELF_TUNING_VARIANTS:
        return SelfTuningAddon(model=model, **{**SELF_TUNING_VARIANTS[variant], **overrides})
    if model is not None:
        raise ValueError(f"{variant} starts from its packaged model; --model-in is for "
                         f"{' and '.join(SELF_TUNING_VARIANTS)}")
    base = _two_area_addon() if variant == "pi+st-fixed" else {**_two_area_addon(),
                                                               **SPEC_ST_ADDON}
    return SelfTuningController(**{**base, **overrides})

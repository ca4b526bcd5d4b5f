"""The self-tuning add-on of the two-area plant: it commissions itself, identifies the plant
at every sample and re-designs its pole-shift law from that running estimate at every sample
(docs/CONTROLLER-SPEC.md section 13 has the algorithm and the measurements behind each
choice; docs/ARCHITECTURE.md, "The self-tuning add-on", the history).

One 20 ms sample of ``addon_step`` (a numba kernel over the arrays of ``AddonState``):

1. The P78 deviation is conditioned (washout 3 s, low-pass 1.5 Hz) as in every add-on here;
   a step far beyond the signal's sample-to-sample motion (a fault applied) is held until
   the signal comes back more than halfway (the fault cleared), at most ``jump_max_s``.
2. The identifier, the paper's constrained RLS in its recursive prediction-error form, updates
   an ARMAX(n, n, m) model with 100 ms lags (``decimation`` samples) on the conditioned signal
   and the add-on input averaged over each 100 ms: at every sample on that sample's own
   regressor (``interleave``), or every ``decimation``-th; its covariance is bounded
   (``trace_max``: no wind-up in quiet operation); a disturbance guard holds it while the
   a-priori prediction error is far beyond its running RMS (a fault is not the plant to
   identify). It also scores the model in service and its own estimate by their k-step-ahead
   prediction error (``predict_s``) relative to the signal's power (EWMA).
3. The state machine: from no model it probes (a +-``probe_amplitude`` PRBS held 100 ms, the
   law off) for ``commission_s`` and then puts the identified model in service; forbidden to
   probe (``probe=False``) it can only wait (its input never moves, so nothing says how it
   acts) unless started from a model. In service, with ``follow`` the law is re-designed from
   the running estimate at every update (but in a disturbance's settle time); without it
   (``pi+st-frozen``) the model in service changes only by commissioning, and when the
   estimate predicts clearly better and its mode has moved (the plant changed) the model is
   re-identified: the law stops, the covariance opens, the probe returns.
4. The law: the dominant mode of the model (``controller.mode_model``), at 20 ms, seen through
   the add-on's output low-pass; its poles shifted radially by alpha. alpha is chosen every
   sample: the target decay shift ``shift_per_s`` (alpha* = exp(-shift Ts), halved by the
   effort rule while the law's output rings in quiet operation) moved toward 1 just as far as
   keeps |u| within the limit (``alpha_rule="limit"``), or the paper's one-step criterion
   over [alpha_min, 1] (``alpha_rule="one-step"``).

Every state change is visible: the status code travels on the wire with each control
(``bridge.wire.CONTROL_STATUS``), and the drivers turn changes into events for the recording.
The model can be saved and loaded (``model`` / ``save_model`` / ``load_model``) so that a
commissioned add-on starts warm; ``state_space`` is the law's small-signal form.
"""

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numba import typeof

from bridge.records import make_record
from bridge.wire import CONTROL_STATUS, SAMPLE_TIME_S
from controller.addon_kernel import (
    ALPHA_RULES,
    LP_ORDER,
    PARAMS,
    PRBS_SEED,
    PROBING,
    SCALARS,
    WAITING,
    WARM_P,
    AddonState,
    addon_step,
    load_service,
)
from controller.mode_model import (
    dominant_mode,
)
from controller.self_tuning import ERR_MS_WEIGHT, prefilter_coefficients

MODEL_KIND = "upfc-hil self-tuning add-on model"
MODEL_VERSION = 2
"""2 added ``noise_order`` (C of the ARMAX model); a version-1 file is an ARX model (0)."""


@dataclass(frozen=True)
class AddonConfig:
    """Parameters of the self-tuning add-on (defaults: the two-area plant, measured in
    docs/ARCHITECTURE.md, "The self-tuning add-on")."""

    u_max: float = 0.55
    ts: float = SAMPLE_TIME_S
    """The control's sample time (the wire contract's 20 ms)."""
    decimation: int = 5
    """Control samples per identifier lag: the model's lags are 100 ms apart."""
    order: int = 8
    """ARMAX(order, order, noise_order) with 100 ms lags."""
    noise_order: int = 8
    """Order of the noise model C (0: ARX, plain least squares): the ambient load noise
    reaches P78 through the loads' own dynamics and at once, not as white equation error;
    without C the mode's estimate is biased (docs/ARCHITECTURE.md)."""
    pem: bool = True
    """The gain along the regressor filtered by 1 / C (recursive prediction error, RML)
    rather than along the regressor itself (extended least squares)."""
    interleave: bool = True
    """Update every 20 ms sample (on the 100 ms-lag regressor of that sample) rather than
    every ``decimation``-th: the estimate, and with ``follow`` the law, change every sample."""
    constrain: bool = True
    """The paper's CRLS constraint (eqs. 9-10, ``capped``) on each update's step."""
    beta0: float = 0.5
    constrain_after_s: float = 2.0
    """The constraint acts from this long into the identification on (docs/CONTROLLER-SPEC.md
    5.3: from theta = 0 every early step is 'large')."""
    follow: bool = True
    """The law is re-designed from the identifier's running estimate at every update in
    service (the paper's self-tuning); False: the model in service changes only by
    (re-)commissioning (``pi+st-frozen``)."""
    washout_s: float = 3.0
    lowpass_hz: float = 1.5
    probe: bool = True
    """False (``--no-probe``): never excite the plant; wait for natural excitation."""
    probe_amplitude: float = 0.055
    """Of the commissioning PRBS on delta m_se."""
    probe_hold_s: float = 0.1
    commission_s: float = 40.0
    forgetting: float = 0.999
    """Per 100 ms (per update without ``interleave``): a memory of about 100 s."""
    p0: float = 1e6
    trace_max: float = 1e8
    freeze_ratio: float = 4.0
    freeze_floor: float = 0.002
    freeze_hold_s: float = 2.0
    settle_ratio: float = 10.0
    settle_s: float = 15.0
    """After a disturbance (an a-priori error beyond ``settle_ratio`` times its running RMS,
    not a burst of load noise) the validity scores skip this long: its ringdown would
    dominate both their numerator and denominator for minutes."""
    settle_holds: bool = False
    """The identifier is held through the settle time too (not only the guard's hold)."""
    band_hz: tuple[float, float] = (0.2, 1.0)
    """Where the inter-area mode is looked for."""
    shift_per_s: float = 1.5
    """Target decay added to the mode's poles: alpha* = exp(-shift Ts)."""
    effort_rms_max: float = 0.25
    """The effort rule: when the law's output in quiet operation runs above this RMS (a loop
    gain that excites another mode into a limit cycle) the shift is halved ..."""
    effort_tau_s: float = 2.0
    """... judged over about this long, at most once per this long ..."""
    effort_grace_s: float = 6.0
    """A disturbance's ringdown may ask this long for a large output before the rule judges
    it (a limit cycle keeps the guard holding, and would hide from a rule that waited for
    quiet) ..."""
    effort_recover_s: float = 60.0
    """... it creeps back over this long, but only to 3/4 of where it was cut, a ceiling
    that itself rises to the whole target ten times as slowly."""
    shift_scale_min: float = 0.1
    alpha_rule: str = "limit"
    alpha_min: float = 0.9
    """Lower end of alpha's interval for the one-step rule."""
    output_lowpass_hz: float = 1.0
    """Two first-order stages on the law's output (the design sees the mode through them):
    without them the law's derivative-like gain destabilised a 1.2 Hz mode (a saturated
    limit cycle)."""
    predict_s: float = 1.0
    """Horizon of the validity score (about half an inter-area period)."""
    validity_tau_s: float = 20.0
    reidentify_ratio: float = 1.3
    """Re-identify when the model in service predicts this many times worse than the
    identifier's present estimate ..."""
    reidentify_shift: float = 0.12
    """... whose mode frequency differs by more than this share from the law's ..."""
    reidentify_floor: float = 0.3
    """... and worse than this, for reidentify_hold_s."""
    reidentify_hold_s: float = 5.0
    reidentify_p: float = 10.0
    accept_validity: float = 0.6
    """Validity a model must reach on natural excitation to go into service unprobed."""
    min_damping: float = -0.05
    cond_max: float = 1e12
    jump_ratio: float = 10.0
    """A step from one sample to the next beyond this many times the running RMS of such steps
    (and beyond ``jump_floor``, pu) is a fault applied: the law's input is held at the value
    before it until the signal is back more than halfway (the fault cleared), at most
    ``jump_max_s``."""
    jump_floor: float = 0.05
    jump_max_s: float = 0.2
    jump_tau_s: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in (float, "float") and not (isinstance(value, int | float)
                                                   and not isinstance(value, bool)
                                                   and math.isfinite(value)):
                raise ValueError(f"{f.name} must be a finite number, got {value!r}")
        nyquist = 0.5 / self.ts
        checks = (
            ("u_max", self.u_max > 0.0, "must be positive"),
            ("ts", self.ts > 0.0, "must be positive"),
            ("decimation", isinstance(self.decimation, int) and self.decimation >= 1,
             "must be an integer >= 1"),
            ("order", isinstance(self.order, int) and 2 <= self.order <= 16,
             "must be an integer in [2, 16]"),
            ("noise_order", isinstance(self.noise_order, int) and 0 <= self.noise_order <= 16,
             "must be an integer in [0, 16]"),
            ("pem", isinstance(self.pem, bool), "must be True or False"),
            ("interleave", isinstance(self.interleave, bool), "must be True or False"),
            ("constrain", isinstance(self.constrain, bool), "must be True or False"),
            ("beta0", self.beta0 > 0.0, "must be positive"),
            ("constrain_after_s", self.constrain_after_s >= 0.0, "must be >= 0"),
            ("follow", isinstance(self.follow, bool), "must be True or False"),
            ("settle_holds", isinstance(self.settle_holds, bool), "must be True or False"),
            ("washout_s", self.washout_s >= 0.0, "must be >= 0"),
            ("lowpass_hz", 0.0 <= self.lowpass_hz < nyquist, f"must lie in [0, {nyquist:g})"),
            ("probe", isinstance(self.probe, bool), "must be True or False"),
            ("probe_amplitude", 0.0 < self.probe_amplitude <= self.u_max,
             "must lie in (0, u_max]"),
            ("probe_hold_s", self.probe_hold_s >= self.ts, "must be at least ts"),
            ("commission_s", self.commission_s > 0.0, "must be positive"),
            ("forgetting", 0.0 < self.forgetting <= 1.0, "must lie in (0, 1]"),
            ("p0", self.p0 > 0.0, "must be positive"),
            ("trace_max", self.trace_max > 0.0, "must be positive"),
            ("freeze_ratio", self.freeze_ratio >= 0.0, "must be >= 0"),
            ("freeze_floor", self.freeze_floor >= 0.0, "must be >= 0"),
            ("freeze_hold_s", self.freeze_hold_s >= 0.0, "must be >= 0"),
            ("settle_ratio", self.settle_ratio >= self.freeze_ratio,
             "must be at least freeze_ratio"),
            ("settle_s", self.settle_s >= 0.0, "must be >= 0"),
            ("band_hz", len(self.band_hz) == 2 and 0.0 < self.band_hz[0] < self.band_hz[1]
             < 0.5 / (self.ts * self.decimation),
             "must be (low, high) below the identifier's Nyquist frequency"),
            ("shift_per_s", self.shift_per_s >= 0.0, "must be >= 0"),
            ("effort_rms_max", self.effort_rms_max > 0.0, "must be positive"),
            ("effort_tau_s", self.effort_tau_s > 0.0, "must be positive"),
            ("effort_grace_s", self.effort_grace_s >= 0.0, "must be >= 0"),
            ("effort_recover_s", self.effort_recover_s > 0.0, "must be positive"),
            ("shift_scale_min", 0.0 < self.shift_scale_min <= 1.0, "must lie in (0, 1]"),
            ("alpha_rule", self.alpha_rule in ALPHA_RULES,
             f"must be one of {sorted(ALPHA_RULES)}"),
            ("alpha_min", 0.0 < self.alpha_min <= 1.0, "must lie in (0, 1]"),
            ("output_lowpass_hz", 0.0 < self.output_lowpass_hz < nyquist,
             f"must lie in (0, {nyquist:g})"),
            ("predict_s", self.predict_s >= self.ts * self.decimation,
             "must be at least one identifier update"),
            ("validity_tau_s", self.validity_tau_s > 0.0, "must be positive"),
            ("reidentify_ratio", self.reidentify_ratio > 1.0, "must exceed 1"),
            ("reidentify_shift", self.reidentify_shift > 0.0, "must be positive"),
            ("reidentify_floor", self.reidentify_floor >= 0.0, "must be >= 0"),
            ("reidentify_hold_s", self.reidentify_hold_s > 0.0, "must be positive"),
            ("reidentify_p", self.reidentify_p >= 0.0, "must be >= 0"),
            ("accept_validity", self.accept_validity > 0.0, "must be positive"),
            ("cond_max", self.cond_max > 1.0, "must exceed 1"),
            ("jump_ratio", self.jump_ratio > 0.0, "must be positive"),
            ("jump_floor", self.jump_floor >= 0.0, "must be >= 0"),
            ("jump_max_s", self.jump_max_s >= 0.0, "must be >= 0"),
            ("jump_tau_s", self.jump_tau_s > 0.0, "must be positive"),
        )
        for name, ok, message in checks:
            if not ok:
                raise ValueError(f"{name} {message}, got {getattr(self, name)!r}")

    @property
    def update_s(self) -> float:
        """Time between identifier updates."""
        return self.ts * (1 if self.interleave else self.decimation)

    def params(self) -> np.ndarray:
        """The kernel's parameters: one ``PARAMS`` record."""
        update = self.update_s
        lag = self.ts * self.decimation
        f = prefilter_coefficients(self.washout_s, self.lowpass_hz, self.ts)
        return make_record(PARAMS, dict(
            u_max=self.u_max, ts=self.ts, decimation=self.decimation,
            f_b0=f[0], f_b1=f[1], f_b2=f[2], f_a1=f[3], f_a2=f[4],
            probe=self.probe, probe_amplitude=self.probe_amplitude,
            probe_hold=max(1, round(self.probe_hold_s / self.ts)),
            commission_n=max(1, round(self.commission_s / self.ts)),
            forgetting=self.forgetting ** (update / lag),
            p0=self.p0, trace_max=self.trace_max, freeze_ratio=self.freeze_ratio,
            freeze_floor=self.freeze_floor, freeze_hold=round(self.freeze_hold_s / update),
            settle_ratio=self.settle_ratio, settle=round(self.settle_s / update),
            band_lo_hz=self.band_hz[0], band_hi_hz=self.band_hz[1],
            shift=self.shift_per_s * self.ts, effort_max=self.effort_rms_max,
            effort_weight=min(1.0, self.ts / self.effort_tau_s),
            effort_hold=max(1, round(self.effort_tau_s / self.ts)),
            effort_grace=round(self.effort_grace_s / self.ts),
            recover=self.ts / self.effort_recover_s, scale_min=self.shift_scale_min,
            alpha_rule=ALPHA_RULES[self.alpha_rule], alpha_min=self.alpha_min,
            lp_pole=math.exp(-2.0 * math.pi * self.output_lowpass_hz * self.ts),
            predict_updates=max(1, round(self.predict_s / lag)),
            validity_weight=min(1.0, lag / self.validity_tau_s),
            reidentify_ratio=self.reidentify_ratio, reidentify_shift=self.reidentify_shift,
            reidentify_floor=self.reidentify_floor,
            reidentify_hold=max(1, round(self.reidentify_hold_s / update)),
            reidentify_p=self.reidentify_p, accept_validity=self.accept_validity,
            min_damping=self.min_damping, cond_max=self.cond_max,
            jump_ratio=self.jump_ratio, jump_floor=self.jump_floor,
            jump_max=round(self.jump_max_s / self.ts),
            jump_weight=min(1.0, self.ts / self.jump_tau_s),
            noise_order=self.noise_order, pem=self.pem, interleave=self.interleave,
            constrain=self.constrain, beta0=self.beta0,
            constrain_after=round(self.constrain_after_s / update), follow=self.follow,
            arm_updates=round(10.0 / update), err_weight=ERR_MS_WEIGHT * update / lag,
            c_radius=0.98, settle_holds=self.settle_holds))



def addon_config(params: dict[str, Any]) -> AddonConfig:
    """``AddonConfig`` from keyword parameters: an unknown name is a ValueError naming the
    known ones (a study checks its overrides with it before any worker starts)."""
    known = [f.name for f in fields(AddonConfig)]
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ValueError(f"unknown add-on parameters {unknown}; known: {', '.join(known)}")
    return AddonConfig(**params)


def allocate_state(config: AddonConfig) -> AddonState:
    n = config.order
    nc = config.noise_order
    size = 2 * n + nc
    m = 3  # the law: F = 1 + f1 q^-1, G = g0 + g1 q^-1
    k = max(1, round(config.predict_s / (config.ts * config.decimation)))
    ring = config.decimation * max(n + k, nc) + 1
    return AddonState(
        sc=np.zeros(1, dtype=SCALARS), theta=np.zeros(size), P=np.zeros((size, size)),
        theta_s=np.zeros(size), phi=np.zeros(size), psi=np.zeros(size),
        rls_work=np.zeros(4 * size), yh=np.zeros(ring), uh=np.zeros(ring), eh=np.zeros(ring),
        psih=np.zeros((ring, size)), ublk=np.zeros(config.decimation),
        cwork=np.zeros(2 * (nc + 1)),
        yd=np.zeros(n + k + 1), ud=np.zeros(n + k + 1), pred=np.zeros(n + k + 1),
        roots=np.zeros(n, dtype=np.complex128), a_mode=np.zeros(2), b_mode=np.zeros(2),
        mwork=np.zeros((m, 4 * m)), p1=np.zeros(m), p2=np.zeros(m), x=np.zeros(m),
        v_past=np.zeros(1), y_past=np.zeros(1), lp=np.zeros(LP_ORDER),
        s_poly=np.zeros(3), a_work=np.zeros(3), d_work=np.zeros((2, 2)),
        r_work=np.zeros((2, 2)), ds=np.zeros(2))



def compiled(kernel, *args):
    """The compiled entry point of the numba ``kernel`` for the types of ``args``: numba's
    dispatcher types every argument again on each call, and typing the add-on's 31 state
    arrays took 3.7 us of an 8 us step (measured)."""
    return kernel.compile(tuple(typeof(a) for a in args))


class ModelError(ValueError):
    """A model file that cannot be used by this add-on."""


class SelfTuningAddon:
    """The self-tuning add-on behind one ``step(y, y_ref, u_applied) -> u`` call.

    Starts from no model (probing, or waiting with ``probe=False``) unless ``model`` (a
    dict from ``model`` / ``load_model``) is given: then it starts in service with it.
    """

    def __init__(self, model: dict | None = None, **params: Any) -> None:
        self.config = addon_config(params)
        self._par = self.config.params()
        self._st = allocate_state(self.config)
        self._step = compiled(addon_step, self._par, self._st, 0.0, 0.0, 0.0, True)
        self._model = None if model is None else self._checked(model)
        self.reset()

    def __getstate__(self) -> dict:
        # a compiled entry point does not pickle: it is looked up again on the other side
        return {k: v for k, v in self.__dict__.items() if k != "_step"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._step = compiled(addon_step, self._par, self._st, 0.0, 0.0, 0.0, True)

    def reset(self) -> None:
        """Back to the start: no model (or the loaded one), empty histories, zero counters."""
        st = self._st
        for array in st[1:]:
            array[...] = 0
        sc = st.sc
        sc[...] = np.zeros(1, dtype=SCALARS)
        sc["prbs"] = PRBS_SEED
        sc["alpha"] = 1.0
        sc["shift_scale"] = 1.0
        sc["shift_cap"] = 1.0
        st.P[...] = np.eye(st.P.shape[0]) * self.config.p0
        if self._model is not None:
            st.theta_s[:] = self._model["theta"]
            st.theta[:] = self._model["theta"]
            if not load_service(self._par, st, float(self._model["validity"])):
                raise ModelError("the loaded model has no usable inter-area mode")
            st.P[...] = np.eye(st.P.shape[0]) * WARM_P
            # the guard is armed from the first sample: its yardstick comes with the model
            sc["err_ms"] = float(self._model["error_ms"])
        if self._model is None:
            sc["state"] = PROBING if self.config.probe else WAITING
        sc["phase_left"] = self._par["commission_n"][0]
        sc["reported"] = sc["state"]

    def step(self, y: float, y_ref: float = 0.0, u_applied: float | None = None,
             measurement: np.ndarray | None = None) -> float:
        """One sample: returns u within +-u_max. ``u_applied`` is the input that reached the
        plant since the previous call (by default the u last returned); the plant's
        ``measurement`` vector is not used (``controller.laws.Law``)."""
        has = u_applied is not None
        return self._step(self._par, self._st, float(y), float(y_ref),
                          0.0 if u_applied is None else float(u_applied), has)

    # --- what a run records ------------------------------------------------------------
    def _sc(self, name: str):
        return self._st.sc[name][0]

    @property
    def status(self) -> str:
        return CONTROL_STATUS[int(self._sc('reported'))]

    @property
    def status_code(self) -> int:
        return int(self._sc('reported'))

    @property
    def alpha(self) -> float:
        return float(self._sc('alpha'))

    @property
    def u(self) -> float:
        return float(self._sc('u'))

    @property
    def theta(self) -> np.ndarray:
        """The identifier's present estimate [a1..an, b1..bn, c1..cm] at 100 ms lags (a
        copy)."""
        return self._st.theta.copy()

    @property
    def theta_names(self) -> list[str]:
        n = self.config.order
        return ([f"a{i + 1}" for i in range(n)] + [f"b{i + 1}" for i in range(n)]
                + [f"c{i + 1}" for i in range(self.config.noise_order)])

    @property
    def in_service(self) -> bool:
        return bool(self._sc('has_service'))

    @property
    def mode(self) -> tuple[float, float]:
        """(frequency Hz, damping ratio) of the mode the law works on (NaN before any)."""
        if not self.in_service:
            return math.nan, math.nan
        s = np.log(complex(self._sc("mode_p"))) / self.config.ts
        return abs(s.imag) / (2 * math.pi), -s.real / abs(s)

    @property
    def identified_mode(self) -> tuple[float, float]:
        """(frequency Hz, damping ratio) of the identifier's present estimate's dominant
        mode (what it would put in service now; NaN when it has none). Costs a root finding:
        for reports, not for every sample."""
        n = self.config.order
        found, p, _ = dominant_mode(self._st.theta[:n], self._st.theta[n:2 * n],
                                    self.config.ts * self.config.decimation,
                                    *self.config.band_hz, np.zeros(n, dtype=np.complex128))
        if not found:
            return math.nan, math.nan
        s = np.log(p) / (self.config.ts * self.config.decimation)
        return abs(s.imag) / (2 * math.pi), -s.real / abs(s)

    @property
    def validity(self) -> tuple[float, float]:
        """(model in service, identifier's estimate): k-step prediction error power over the
        signal power, recent data (lower is better; NaN until scored)."""
        den = self._sc("v_den")
        if den <= 0.0:
            return math.nan, math.nan
        return (float(self._sc("v_num_s") / den) if self.in_service else math.nan,
                float(self._sc("v_num_i") / den))

    @property
    def counters(self) -> dict[str, int]:
        return {name: int(self._sc(name)) for name in (
            "t", "commissions", "reidentifications", "frozen_updates", "jumps",
            "rejected", "limited", "effort_cuts", "updates", "covariance_resets",
            "constrained", "redesigns", "held")}

    @property
    def largest_step(self) -> float:
        """The norm of the largest parameter step one identifier update took."""
        return float(self._sc("max_step"))

    @property
    def limits(self) -> tuple[float, float]:
        return -self.config.u_max, self.config.u_max

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """The law's small-signal form at its present design (``controller.laws.Law``):
        z[k+1] = A z + B y, u = C z + D y at Ts from the P78 deviation y to u, through the
        conditioning, the pole-shift law at the alpha it takes in linear operation (the
        target shift the effort rule leaves, the last alpha under the one-step rule) and the
        output low-pass; the fault-step hold, the limit and the state machine are left out.
        None before a model is in service. States: the prefilter's two, the law's last
        output and last conditioned input, the low-pass stages."""
        if not self.in_service:
            return None
        cfg = self.config
        par = self._par[0]
        st = self._st
        if cfg.alpha_rule == "limit":
            alpha = math.exp(-par["shift"] * float(self._sc("shift_scale")))
        else:
            alpha = self.alpha
        w = (alpha - 1.0) * st.p1 + (alpha * alpha - 1.0) * st.p2  # v = -w0 v1 - w1 yf - w2 y1
        b0, b1, b2, a1, a2 = (float(par[k]) for k in ("f_b0", "f_b1", "f_b2", "f_a1", "f_a2"))
        lp = float(par["lp_pole"])
        stages = st.lp.shape[0]
        n = 4 + stages
        A = np.zeros((n, n))
        B = np.zeros(n)
        yf_row, yf_d = np.zeros(n), b0  # yf = b0 y + z1
        yf_row[0] = 1.0
        A[0] = -a1 * yf_row
        A[0, 1] += 1.0
        B[0] = b1 - a1 * yf_d
        A[1] = -a2 * yf_row
        B[1] = b2 - a2 * yf_d
        v_row = -w[1] * yf_row
        v_row[2] -= w[0]
        v_row[3] -= w[2]
        v_d = -w[1] * yf_d
        A[2], B[2] = v_row, v_d
        A[3], B[3] = yf_row, yf_d
        row, d = v_row, v_d
        for i in range(stages):
            row = (1.0 - lp) * row
            row[4 + i] += lp
            d = (1.0 - lp) * d
            A[4 + i], B[4 + i] = row, d
        return A, B, row.copy(), float(d)

    def diagnostics(self) -> dict[str, float]:
        """The figures a law reports (``controller.laws.Law``)."""
        freq, damping = self.mode
        return {"alpha": self.alpha, "freq_hz": freq, "damping_ratio": damping,
                "validity": self.validity[0], "state": float(self.status_code)}

    # --- the model as a file -------------------------------------------------------------
    def model(self) -> dict:
        """The model in service (with what made it), for ``load_model`` / ``--model-out``."""
        if not self.in_service:
            raise ModelError("no model in service yet (the add-on is still commissioning)")
        freq, damping = self.mode
        cfg = self.config
        return {"kind": MODEL_KIND, "version": MODEL_VERSION,
                "theta": [float(v) for v in self._st.theta_s], "order": cfg.order,
                "noise_order": cfg.noise_order,
                "ts": cfg.ts, "decimation": cfg.decimation,
                "conditioning": {"washout_s": cfg.washout_s, "lowpass_hz": cfg.lowpass_hz},
                "validity": float(self._sc("v_base")),
                "error_ms": float(self._sc("err_ms")),
                "mode": {"freq_hz": freq, "damping_ratio": damping,
                         "residue": [float(self._sc("mode_r").real),
                                     float(self._sc("mode_r").imag)]}}

    def _checked(self, model: dict) -> dict:
        cfg = self.config
        if not isinstance(model, dict) or model.get("kind") != MODEL_KIND:
            raise ModelError(f"not a {MODEL_KIND} (kind {dict(model).get('kind')!r})"
                             if isinstance(model, dict) else f"not a {MODEL_KIND}: {model!r}")
        if model.get("version") not in (1, MODEL_VERSION):
            raise ModelError(f"model version {model.get('version')}, this add-on reads "
                             f"1 and {MODEL_VERSION}")
        model = {"noise_order": 0, **model}
        expected = {"order": cfg.order, "noise_order": cfg.noise_order, "ts": cfg.ts,
                    "decimation": cfg.decimation,
                    "conditioning": {"washout_s": cfg.washout_s,
                                     "lowpass_hz": cfg.lowpass_hz}}
        for key, value in expected.items():
            if model.get(key) != value:
                raise ModelError(f"the model was made with {key} = {model.get(key)}, this "
                                 f"add-on uses {value}")
        theta = np.asarray(model.get("theta", ()), dtype=float)
        size = 2 * cfg.order + cfg.noise_order
        if theta.shape != (size,) or not np.all(np.isfinite(theta)):
            raise ModelError(f"theta must hold {size} finite numbers")
        for key in ("validity", "error_ms"):
            v = model.get(key)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ModelError(f"{key} must be a positive number, got {v!r}")
        return model


def load_model(path: str | Path) -> dict:
    """A model file written by ``save_model`` (checked when an add-on is built with it)."""
    try:
        return json.loads(Path(path).read_text())
    except OSError as exc:
        raise ModelError(f"cannot read model file {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ModelError(f"model file {path} is not valid JSON: {exc}") from None


def save_model(model: dict, path: str | Path, **provenance: object) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**model, **provenance}, indent=2) + "\n")
    return path


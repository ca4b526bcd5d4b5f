"""The add-on self-tuning controller: CRLS identifier + self-optimising pole shift, one sample.

``st_step`` is the whole per-sample algorithm of docs/CONTROLLER-SPEC.md section 3 as one numba
kernel over preallocated arrays (no allocation, GIL released); ``SelfTuningController`` owns
those arrays, validates its inputs and is what every process and study calls. It knows
nothing of sockets or clocks.
"""

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numba import njit

from bridge.records import make_record, record_bytes, record_dtype
from bridge.wire import SAMPLE_TIME_S
from controller.identifier import (
    BETA_MODES,
    UPDATE_CONSTRAINED,
    UPDATE_RESET,
    crls_update,
    fill_regressor,
    next_forgetting_factor,
    push_history,
)
from controller.mode_model import dominant_mode
from controller.pole_shift import TIE_BREAKS, pole_shift_control

MODE_BAND_HZ = (0.2, 1.0)
"""Where ``mode`` looks for the identified model's oscillatory pole pair."""

ORDER_MAX = 10
"""Largest na and nb accepted: beyond it M (na + nb - 1 square) gets badly conditioned."""

STATUS_WARMUP = 0
"""Identifier warm-up (t < t_on): u is the PRBS dither alone."""
STATUS_ACTIVE = 1
"""Pole-shift law designed and alpha optimised this sample."""
STATUS_SINGULAR = 2
"""M singular or ill-conditioned: previous gains held, dither added."""
STATUS_REJECTED = 3
"""Non-finite input: the sample was dropped and the last output held."""
STATUS_NAMES = ("warmup", "active", "singular", "rejected")

SCALARS = np.dtype([
    # the kernel's state besides theta, P and the histories: one record
    ("rho", np.float64),            # forgetting factor of the last update
    ("alpha", np.float64),          # pole-shift factor of the last step
    ("u", np.float64),              # the output last returned
    ("lam", np.float64),            # largest |pole| of A at the last designed step
    ("lo", np.float64), ("hi", np.float64),  # feasible alpha interval of that step
    ("eps", np.float64),            # a-priori prediction error of the last update
    ("beta", np.float64),           # the CRLS constraint's step scale of the last update
    ("y_pred", np.float64),         # y_hat(t+1) for the output returned
    ("f_z1", np.float64), ("f_z2", np.float64),  # prefilter states
    ("err_ms", np.float64),         # running mean of the squared a-priori error (the guard)
    ("has_gains", np.int64),        # omega holds a designed law
    ("samples", np.int64),          # the counters (COUNTER_NAMES) ...
    ("rejected", np.int64),
    ("constrained", np.int64),
    ("covariance_resets", np.int64),
    ("singular", np.int64),
    ("infeasible", np.int64),
    ("frozen", np.int64),           # ... up to here
    ("status", np.int64),           # STATUS_* of the last step
    ("prbs", np.int64),             # the dither's shift register
    ("freeze_left", np.int64),      # samples the guard still holds the estimate
], align=True)
COUNTER_NAMES = ("samples", "rejected", "constrained", "covariance_resets", "singular",
                 "infeasible", "frozen")
ERR_MS_WEIGHT = 0.02
"""Weight of the newest squared prediction error in its running mean (about 50 samples)."""

_PRBS_SEED = 0xACE1


@njit(cache=True, nogil=True)
def _prbs(sc, amplitude: float) -> float:
    """+-amplitude from a 16-bit maximal-length LFSR (x^16 + x^14 + x^13 + x^11 + 1)."""
    lfsr = sc.prbs
    bit = (lfsr ^ (lfsr >> 2) ^ (lfsr >> 3) ^ (lfsr >> 5)) & 1
    lfsr = (lfsr >> 1) | (bit << 15)
    sc.prbs = lfsr
    return amplitude if lfsr & 1 else -amplitude


@njit(cache=True, nogil=True)
def _frozen(theta, phi, y, t, sc, par) -> bool:
    """The disturbance guard: skip the identifier update for ``freeze_hold`` samples after an
    a-priori prediction error beyond ``freeze_ratio`` times its running RMS (and beyond
    ``freeze_floor``), armed from ``constrain_after`` samples on. A fault's transient is not
    the plant the law must be designed for, and with rho -> 1 a few such samples would
    otherwise set the estimate for good."""
    ratio = par.freeze_ratio
    if ratio > 0.0:
        eps = y
        for i in range(theta.shape[0]):
            eps -= theta[i] * phi[i]
        e2 = eps * eps
        armed = t >= par.constrain_after  # like the CRLS constraint: not while learning
        if armed and e2 > max(ratio * ratio * sc.err_ms, par.freeze_floor ** 2):
            sc.freeze_left = par.freeze_hold + 1
        sc.err_ms += ERR_MS_WEIGHT * (e2 - sc.err_ms)
    if sc.freeze_left > 0:
        sc.freeze_left -= 1
        return True
    return False


@njit(cache=True, nogil=True)
def st_step(
    theta: np.ndarray, P: np.ndarray, past: np.ndarray, state: np.ndarray, params: np.ndarray,
    work: np.ndarray, mwork: np.ndarray, pwork: np.ndarray, zwork: np.ndarray, y: float,
    y_ref: float, u_applied: float, has_applied: bool,
) -> float:
    """One sample of the self-tuning controller ("error" routing, docs/CONTROLLER-SPEC.md section
    6).

    Conditions y by the prefilter, identifies from it and the plant input (unless the
    disturbance guard holds the estimate), feeds back e = y - y_ref and minimises the
    prediction error against y_ref. ``u_applied`` (when ``has_applied``) is the input that
    reached the plant since the previous call; otherwise the previous output is assumed.
    ``state`` holds the bytes of one ``SCALARS`` record and ``params`` of one ``PARAMS``
    record (``bridge.records.record_bytes``: a record array costs more to pass).
    Returns u(t) in [u_min, u_max]. A non-finite sample leaves the state untouched.
    """
    sc = state.view(SCALARS)[0]
    par = params.view(PARAMS)[0]
    if not (np.isfinite(y) and np.isfinite(y_ref) and (np.isfinite(u_applied) or not has_applied)):
        sc.rejected += 1
        sc.status = STATUS_REJECTED
        return sc.u
    # the prefilter (transposed direct form II; the identity when no conditioning is set)
    y_in = y
    y = par.f_b0 * y_in + sc.f_z1
    sc.f_z1 = par.f_b1 * y_in - par.f_a1 * y + sc.f_z2
    sc.f_z2 = par.f_b2 * y_in - par.f_a2 * y
    na = par.na
    nb = par.nb
    n = na + nb
    m = n - 1
    nf = nb - 1
    ng = na - 1
    y_past = past[:na]
    u_past = past[na:n]
    e_past = past[n : n + ng]
    uc_past = past[n + ng : n + ng + nf]
    omega = past[n + ng + nf : n + ng + nf + m]
    phi = work[:n]
    crls_work = work[n : 4 * n]
    X = work[4 * n : 4 * n + m]
    design_work = work[4 * n + m :]

    push_history(u_past, u_applied if has_applied else sc.u)
    t = sc.samples
    rho = par.rho_init if t == 0 else next_forgetting_factor(sc.rho, par.rho0, par.rho_inf)
    sc.rho = rho
    fill_regressor(phi, y_past, u_past)
    if _frozen(theta, phi, y, t, sc, par):
        sc.frozen += 1
    else:
        constrain = par.constrained and t >= par.constrain_after
        eps, beta, outcome = crls_update(
            theta, P, phi, y, rho, constrain, par.beta0, par.beta_mode, par.n1_floor, par.p0,
            par.trace_max, crls_work,
        )
        sc.eps = eps
        sc.beta = beta
        if outcome == UPDATE_CONSTRAINED:
            sc.constrained += 1
        elif outcome == UPDATE_RESET:
            sc.covariance_resets += 1

    e = y - y_ref
    for i in range(nf):
        X[i] = -uc_past[i]
    X[nf] = -e
    for i in range(ng):
        X[nf + 1 + i] = -e_past[i]
    a = theta[:na]
    b = theta[na:]
    # the part of y_hat(t+1) that u(t) does not move, from the identifier's own regressor
    c = -a[0] * y
    for i in range(1, na):
        c -= a[i] * y_past[i - 1]
    for i in range(1, nb):
        c += b[i] * u_past[i - 1]

    alpha = sc.alpha
    if t < par.t_on:
        status = STATUS_WARMUP
        u = _prbs(sc, par.dither_amp)
        alpha = 1.0
    else:
        designed, alpha, u, lam, lo, hi, feasible = pole_shift_control(
            a, b, X, c, y_ref, par.u_min, par.u_max, par.alpha_min, par.alpha_max,
            par.stab_margin, par.cond_max, par.tie_break, sc.alpha, omega, mwork, pwork, zwork,
            design_work,
        )
        if designed:
            status = STATUS_ACTIVE
            sc.lam = lam
            sc.lo = lo
            sc.hi = hi
            sc.has_gains = 1
            if not feasible:
                sc.infeasible += 1
        else:
            status = STATUS_SINGULAR
            sc.singular += 1
            u = 0.0
            if sc.has_gains == 1:
                for i in range(m):
                    u += X[i] * omega[i]
            u += _prbs(sc, par.dither_amp)
    if not np.isfinite(u):
        u = 0.0
    u = min(max(u, par.u_min), par.u_max)
    sc.y_pred = c + b[0] * u
    push_history(uc_past, u)
    push_history(e_past, e)
    push_history(y_past, y)
    sc.u = u
    sc.alpha = alpha
    sc.samples = t + 1
    sc.status = status
    return u


def theta_names(na: int, nb: int) -> list[str]:
    """Labels of theta's entries: a1 .. a_na, b1 .. b_nb."""
    return [f"a{i + 1}" for i in range(na)] + [f"b{i + 1}" for i in range(nb)]


def prefilter_coefficients(washout_s: float, lowpass_hz: float, ts: float) -> np.ndarray:
    """[b0, b1, b2, a1, a2] of T s / (1 + T s) . w / (s + w), each by the bilinear transform
    at ts; a stage whose parameter is 0 is left out (all zero: the identity)."""
    c = 2.0 / ts
    b = np.array([1.0])
    a = np.array([1.0])
    if washout_s > 0.0:
        k = c * washout_s
        b = np.convolve(b, np.array([k, -k]) / (1.0 + k))
        a = np.convolve(a, np.array([1.0, (1.0 - k) / (1.0 + k)]))
    if lowpass_hz > 0.0:
        w = 2.0 * math.pi * lowpass_hz
        b = np.convolve(b, np.array([w, w]) / (c + w))
        a = np.convolve(a, np.array([1.0, (w - c) / (c + w)]))
    b = np.pad(b, (0, 3 - b.size))
    a = np.pad(a, (0, 3 - a.size))
    return np.array([b[0], b[1], b[2], a[1], a[2]])


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


@dataclass(frozen=True)
class STConfig:
    """Parameters of the self-tuning controller; defaults from docs/CONTROLLER-SPEC.md section 9."""

    na: int = 3
    nb: int = 3
    u_min: float = -1.0
    u_max: float = 1.0
    theta0: tuple[float, ...] | None = None
    p0: float = 1e6
    rho_init: float = 0.95
    rho0: float = 0.99
    rho_inf: float = 1.0
    constrained: bool = True
    beta0: float = 0.5
    beta_mode: str = "capped"
    n1_floor: float = 1e-12
    constrain_after: int = 12
    trace_max: float | None = None
    alpha_min: float = 0.5
    alpha_max: float = 1.0
    stab_margin: float = 1e-3
    cond_max: float = 1e10
    tie_break: str = "max"
    t_on: int = 8
    dither_amp: float = 0.01
    washout_s: float = 0.0
    """Prefilter washout time constant T (T s / (1 + T s)); 0: none."""
    lowpass_hz: float = 0.0
    """Prefilter first-order low-pass corner; 0: none."""
    ts: float = SAMPLE_TIME_S
    """Sample time, for discretising the prefilter (bilinear)."""
    freeze_ratio: float = 0.0
    """Disturbance guard: a prediction error beyond this many running RMS; 0: off."""
    freeze_floor: float = 0.0
    """... and beyond this absolute size (units of the filtered y)."""
    freeze_hold: int = 0
    """Samples the estimate stays held after the last trigger."""

    def __post_init__(self) -> None:
        for name in ("na", "nb"):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool)
                     and 1 <= value <= ORDER_MAX,
                     f"{name} must be an integer in [1, {ORDER_MAX}], got {value!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in (float, "float"):
                _require(_finite(value), f"{f.name} must be a finite number, got {value!r}")
        _require(self.u_min < self.u_max,
                 f"u_min must be below u_max, got [{self.u_min}, {self.u_max}]")
        _require(0.0 < self.beta0 < 1.0, f"beta0 must lie in (0, 1), got {self.beta0}")
        _require(0.0 < self.rho0 < 1.0, f"rho0 must lie in (0, 1), got {self.rho0}")
        _require(0.0 < self.rho_init <= 1.0, f"rho_init must lie in (0, 1], got {self.rho_init}")
        _require(0.0 < self.rho_inf <= 1.0, f"rho_inf must lie in (0, 1], got {self.rho_inf}")
        _require(self.p0 > 0.0, f"p0 must be positive, got {self.p0}")
        _require(self.n1_floor > 0.0, f"n1_floor must be positive, got {self.n1_floor}")
        _require(-1.0 <= self.alpha_min <= self.alpha_max <= 1.0,
                 f"need -1 <= alpha_min <= alpha_max <= 1, got [{self.alpha_min}, "
                 f"{self.alpha_max}] (equal bounds: a fixed alpha)")
        _require(self.ts > 0.0, f"ts must be positive, got {self.ts}")
        _require(self.washout_s >= 0.0, f"washout_s must be >= 0, got {self.washout_s}")
        _require(0.0 <= self.lowpass_hz < 0.5 / self.ts,
                 f"lowpass_hz must lie in [0, {0.5 / self.ts:g}) (Nyquist at ts = {self.ts}), "
                 f"got {self.lowpass_hz}")
        _require(self.freeze_ratio >= 0.0, f"freeze_ratio must be >= 0, got {self.freeze_ratio}")
        _require(self.freeze_floor >= 0.0, f"freeze_floor must be >= 0, got {self.freeze_floor}")
        _require(0.0 <= self.stab_margin < 1.0,
                 f"stab_margin must lie in [0, 1), got {self.stab_margin}")
        _require(self.cond_max > 1.0, f"cond_max must exceed 1, got {self.cond_max}")
        _require(self.dither_amp >= 0.0, f"dither_amp must be >= 0, got {self.dither_amp}")
        _require(self.beta_mode in BETA_MODES,
                 f"beta_mode must be one of {sorted(BETA_MODES)}, got {self.beta_mode!r}")
        _require(self.tie_break in TIE_BREAKS,
                 f"tie_break must be one of {sorted(TIE_BREAKS)}, got {self.tie_break!r}")
        for name in ("constrain_after", "t_on", "freeze_hold"):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool) and value >= 0,
                     f"{name} must be a non-negative integer, got {value!r}")
        _require(isinstance(self.constrained, bool), "constrained must be True or False")
        if self.trace_max is not None:
            _require(_finite(self.trace_max) and self.trace_max > 0.0,
                     f"trace_max must be None or a positive number, got {self.trace_max!r}")
        if self.theta0 is not None:
            theta0 = np.asarray(self.theta0, dtype=np.float64)
            _require(theta0.shape == (self.na + self.nb,) and bool(np.all(np.isfinite(theta0))),
                     f"theta0 must hold {self.na + self.nb} finite numbers")


@dataclass(frozen=True)
class KernelParams:
    """``STConfig`` in the units ``st_step`` reads, the fields of its ``PARAMS`` record: the
    prefilter as coefficients, the modes as codes, no covariance clamp as inf."""

    u_min: float
    u_max: float
    p0: float
    rho_init: float
    rho0: float
    rho_inf: float
    beta0: float
    n1_floor: float
    trace_max: float
    alpha_min: float
    alpha_max: float
    stab_margin: float
    cond_max: float
    dither_amp: float
    f_b0: float
    f_b1: float
    f_b2: float
    f_a1: float
    f_a2: float
    freeze_ratio: float
    freeze_floor: float
    na: int
    nb: int
    constrained: bool
    beta_mode: int
    constrain_after: int
    t_on: int
    tie_break: int
    freeze_hold: int

    @classmethod
    def of(cls, cfg: STConfig) -> "KernelParams":
        """The kernel's parameters of ``cfg`` (the fields of the same name copied)."""
        f_b0, f_b1, f_b2, f_a1, f_a2 = prefilter_coefficients(cfg.washout_s, cfg.lowpass_hz,
                                                              cfg.ts)
        same = {f.name: getattr(cfg, f.name) for f in fields(cls) if hasattr(cfg, f.name)}
        return cls(**{
            **same, "trace_max": math.inf if cfg.trace_max is None else cfg.trace_max,
            "beta_mode": BETA_MODES[cfg.beta_mode], "tie_break": TIE_BREAKS[cfg.tie_break],
            "f_b0": f_b0, "f_b1": f_b1, "f_b2": f_b2, "f_a1": f_a1, "f_a2": f_a2})


PARAMS = record_dtype(KernelParams)


class SelfTuningController:
    """CRLS identifier + pole-shift law behind one ``step(y, y_ref) -> u`` call.

    Keyword parameters and their defaults are those of docs/CONTROLLER-SPEC.md section 9 (see
    ``STConfig``).
    """

    def __init__(self, na: int = 3, nb: int = 3, u_min: float = -1.0, u_max: float = 1.0,
                 **params: Any) -> None:
        self.config = STConfig(na=na, nb=nb, u_min=u_min, u_max=u_max,
                               **params)  # validated by STConfig at run time
        n = na + nb
        m = n - 1
        self._theta = np.zeros(n)
        self._P = np.zeros((n, n))
        self._past = np.zeros(n + (na - 1) + (nb - 1) + m)
        self._sc = np.zeros(1, dtype=SCALARS)
        self._par = make_record(PARAMS, asdict(KernelParams.of(self.config)))
        self._work = np.zeros(4 * n + 2 * m + 3 * na + 2)
        self._mwork = np.zeros((m, 4 * m))
        self._pwork = np.zeros((na + 2, na))
        self._zwork = np.zeros(na, dtype=np.complex128)
        self._arrays = (self._theta, self._P, self._past, record_bytes(self._sc),
                        record_bytes(self._par), self._work, self._mwork, self._pwork,
                        self._zwork)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: theta0, P0 = p0 I, empty histories, zeroed counters."""
        cfg = self.config
        self._theta[:] = 0.0 if cfg.theta0 is None else np.asarray(cfg.theta0, dtype=float)
        self._P[:] = np.eye(self._theta.size) * cfg.p0
        self._past[:] = 0.0
        sc = self._sc
        sc[...] = 0
        for name in ("lam", "lo", "hi", "eps", "y_pred"):
            sc[name] = np.nan
        sc["rho"] = cfg.rho_init
        sc["alpha"] = 1.0
        sc["beta"] = 1.0
        sc["prbs"] = _PRBS_SEED

    def step(self, y: float, y_ref: float = 0.0, u_applied: float | None = None,
             measurement: np.ndarray | None = None) -> float:
        """One sample: identify with y(t), return u(t) within [u_min, u_max].

        ``u_applied`` is the input that really reached the plant since the previous call (by
        default the u last returned). A non-finite argument is rejected and counted, the
        state is left untouched and the last output is returned again. The plant's
        ``measurement`` vector is not used (the drivers pass it to every law).
        """
        has_applied = u_applied is not None
        return st_step(*self._arrays, float(y), float(y_ref),
                       0.0 if u_applied is None else float(u_applied), has_applied)

    @property
    def theta(self) -> np.ndarray:
        """Current estimate [a1..a_na, b1..b_nb] (a copy)."""
        return self._theta.copy()

    @property
    def theta_names(self) -> list[str]:
        """Labels of ``theta``'s entries."""
        return theta_names(self.config.na, self.config.nb)

    @property
    def alpha(self) -> float:
        """Pole-shift factor chosen at the last step (1 while warming up)."""
        return float(self._sc["alpha"][0])

    @property
    def alpha_bounds(self) -> tuple[float, float]:
        """Feasible alpha interval [lo, hi] of the last designed step (NaN before any)."""
        return float(self._sc["lo"][0]), float(self._sc["hi"][0])

    @property
    def u(self) -> float:
        """The output last returned."""
        return float(self._sc["u"][0])

    @property
    def rho(self) -> float:
        """Forgetting factor used at the last update."""
        return float(self._sc["rho"][0])

    @property
    def root_radius(self) -> float:
        """lambda: largest |pole| of the identified A at the last designed step."""
        return float(self._sc["lam"][0])

    @property
    def prediction(self) -> float:
        """y_hat(t+1) predicted at the last step for the output then returned."""
        return float(self._sc["y_pred"][0])

    @property
    def status(self) -> str:
        """What the last step did: warmup, active, singular or rejected."""
        return STATUS_NAMES[self.status_code]

    @property
    def status_code(self) -> int:
        """The control frame's status code (``bridge.wire.CONTROL_STATUS``, 0-3)."""
        return int(self._sc["status"][0])

    @property
    def mode(self) -> tuple[float, float]:
        """(frequency Hz, damping ratio) of the identified model's dominant oscillatory pole
        pair in 0.2-1.0 Hz, for the recordings; NaN when it has none."""
        na = self.config.na
        found, p, _ = dominant_mode(self._theta[:na], self._theta[na:], self.config.ts,
                                    MODE_BAND_HZ[0], MODE_BAND_HZ[1],
                                    np.zeros(na, dtype=np.complex128))
        if not found:
            return math.nan, math.nan
        s = np.log(p) / self.config.ts
        return abs(s.imag) / (2.0 * math.pi), -s.real / abs(s)

    @property
    def validity(self) -> tuple[float, float]:
        """This controller scores no model: (NaN, NaN), for recordings shared with
        ``controller.addon.SelfTuningAddon``."""
        return math.nan, math.nan

    @property
    def counters(self) -> dict[str, int]:
        """Samples accepted, rejected, constraint firings, covariance resets, singular designs,
        steps where no alpha met the limits (u clipped)."""
        return {name: int(self._sc[name][0]) for name in COUNTER_NAMES}

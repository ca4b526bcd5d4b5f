"""The self-tuning add-on of the two-area plant: it commissions itself, keeps its model valid,
and damps the inter-area mode by a pole-shift law re-designed every sample
(docs/ARCHITECTURE.md, "The self-tuning add-on", has the measurements behind each choice).

One 20 ms sample of ``addon_step`` (a numba kernel over the arrays of ``AddonState``):

1. The P78 deviation is conditioned (washout 3 s, low-pass 1.5 Hz) as in every add-on here;
   a step far beyond the signal's sample-to-sample motion (a fault applied) is held until
   the signal comes back more than halfway (the fault cleared), at most ``jump_max_s``.
2. Every ``decimation`` samples (100 ms) the identifier, recursive least squares of an
   ARX(n, n) model with a constant forgetting factor and a bounded covariance (trace at most
   ``trace_max``: no wind-up in quiet operation), takes one step on the decimated signal and
   the add-on input averaged over the 100 ms; a disturbance guard holds it while the a-priori
   prediction error is far beyond its running RMS (a fault is not the plant to identify).
   It also scores two models on the data as they come: the k-step-ahead prediction error
   (``predict_s``, about half an oscillation period) of the model in service and of the
   identifier's present estimate, each relative to the signal's power (EWMA).
3. The state machine: from no model it probes (a +-``probe_amplitude`` PRBS held 100 ms, the
   law off) for ``commission_s`` and then puts the identified model in service; forbidden to
   probe (``probe=False``) it can only wait (its input never moves, so nothing says how it
   acts) unless started from a model. In service, when the identifier's estimate predicts the
   data clearly better than the model in service and its mode's frequency has moved away (the
   plant changed), the model is re-identified: the law stops, the covariance opens, the probe
   returns; the result replaces the model.
4. The law: the dominant mode of the model in service (``controller.mode_model``), at 20 ms,
   seen through the add-on's output low-pass; its poles shifted radially by alpha. alpha is
   chosen every sample: the target decay shift ``shift_per_s`` (alpha* = exp(-shift Ts),
   halved by the effort rule while the law's output rings in quiet operation) moved toward 1
   just as far as keeps |u| within the limit (``alpha_rule="limit"``), or the paper's
   one-step criterion over [alpha_min, 1] (``alpha_rule="one-step"``).

Every state change is visible: the status code travels on the wire with each control
(``bridge.wire.CONTROL_STATUS``), and the drivers turn changes into events for the recording.
The model can be saved and loaded (``model`` / ``save_model`` / ``load_model``) so that a
commissioned add-on starts warm.
"""

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from bridge.wire import CONTROL_STATUS
from controller.identifier import BETA_CAPPED, UPDATE_RESET, crls_update
from controller.mode_model import (
    design_mode_law,
    dominant_mode,
    mode_polynomials,
    to_control_rate,
)
from controller.pole_shift import TIE_MAX, choose_alpha
from controller.self_tuning import prefilter_coefficients

# states: the control frame's status codes (bridge.wire.CONTROL_STATUS)
REJECTED, WAITING, PROBING, ACTIVE, FROZEN, REIDENTIFYING = (
    CONTROL_STATUS.index(name) for name in ("rejected", "waiting", "probing", "in service",
                                            "frozen", "reidentifying"))
ALPHA_RULES = {"limit": 0, "one-step": 1}
MODEL_KIND = "upfc-hil self-tuning add-on model"
MODEL_VERSION = 1

SCALARS = np.dtype([
    ("t", np.int64),                # samples taken
    ("state", np.int64),            # the state machine's state (a code above)
    ("reported", np.int64),         # status of the last sample (REJECTED for a dropped one)
    ("phase_left", np.int64),       # samples of probing still to run
    ("freeze_left", np.int64),      # identifier updates the guard still holds
    ("settle_left", np.int64),      # updates after a hold that the validity scores skip
    ("degraded", np.int64),         # consecutive updates with the service model degraded
    ("mode_moved", np.int64),       # the identifier's mode frequency left the service one
    ("scored", np.int64),           # updates scored since the model went into service
    ("prbs", np.int64),             # the probe's shift register
    ("has_service", np.int64),      # a model is in service
    ("commissions", np.int64),      # models put in service by (re-)commissioning
    ("reidentifications", np.int64),
    ("frozen_updates", np.int64),
    ("rejected", np.int64),
    ("limited", np.int64),          # samples where alpha was moved to keep |u| in the limit
    ("updates", np.int64),          # identifier updates
    ("covariance_resets", np.int64),
    ("f_z1", np.float64), ("f_z2", np.float64),  # prefilter states
    ("u_block", np.float64),        # applied input summed over the present 100 ms
    ("probe", np.float64),          # the probe value held
    ("u", np.float64),              # the output last returned
    ("alpha", np.float64),
    ("shift_scale", np.float64),    # share of the target shift in use (the effort rule)
    ("shift_cap", np.float64),      # the share it may creep back to
    ("effort_ms", np.float64),      # running mean square of the law's output, quiet samples
    ("effort_hold", np.int64),      # samples before the effort rule may cut again
    ("disturbed", np.int64),        # samples since the guard's present episode began
    ("effort_cuts", np.int64),
    ("err_ms", np.float64),         # running mean of the identifier's squared a-priori error
    ("v_num_s", np.float64), ("v_num_i", np.float64), ("v_den", np.float64),
    ("v_base", np.float64),         # the identifier's validity when its model went in
    ("mode_p", np.complex128), ("mode_r", np.complex128),  # service mode at 20 ms
    ("cond", np.float64),
    ("x_held", np.float64),         # the last input sample the law accepted
    ("x_last", np.float64),         # the last input sample
    ("jump_size", np.float64),      # the step that began the present hold
    ("jump_ms", np.float64),        # running mean square of accepted sample-to-sample steps
    ("jump_run", np.int64),         # samples held in the present jump
    ("jumps", np.int64),            # jumps held (a fault's application or clearing)
])


PARAMS = np.dtype([
    # the kernel's parameters: ``AddonConfig`` in kernel units, one record (a record
    # argument is unboxed in well under a microsecond, a NamedTuple of 42 fields in ~4 us)
    ("u_max", np.float64), ("ts", np.float64), ("decimation", np.int64), ("f_b0", np.float64),
    ("f_b1", np.float64), ("f_b2", np.float64), ("f_a1", np.float64), ("f_a2", np.float64),
    ("probe", np.bool_), ("probe_amplitude", np.float64), ("probe_hold", np.int64),
    ("commission_n", np.int64), ("forgetting", np.float64), ("p0", np.float64),
    ("trace_max", np.float64), ("freeze_ratio", np.float64), ("freeze_floor", np.float64),
    ("freeze_hold", np.int64), ("settle_ratio", np.float64), ("settle", np.int64),
    ("band_lo_hz", np.float64), ("band_hi_hz", np.float64), ("shift", np.float64),
    ("effort_max", np.float64), ("effort_weight", np.float64), ("effort_hold", np.int64),
    ("effort_grace", np.int64), ("recover", np.float64), ("scale_min", np.float64),
    ("alpha_rule", np.int64), ("alpha_min", np.float64), ("lp_pole", np.float64),
    ("predict_updates", np.int64), ("validity_weight", np.float64),
    ("reidentify_ratio", np.float64), ("reidentify_shift", np.float64),
    ("reidentify_floor", np.float64), ("reidentify_hold", np.int64),
    ("reidentify_p", np.float64), ("accept_validity", np.float64), ("min_damping", np.float64),
    ("cond_max", np.float64), ("jump_ratio", np.float64), ("jump_floor", np.float64),
    ("jump_max", np.int64), ("jump_weight", np.float64),
])


class AddonState(NamedTuple):
    """Every array the kernel reads and writes, allocated once."""

    sc: np.ndarray          # one SCALARS record
    theta: np.ndarray       # identifier estimate [a1..an, b1..bn] (100 ms)
    P: np.ndarray           # its covariance
    theta_s: np.ndarray     # the model in service
    phi: np.ndarray         # regressor
    rls_work: np.ndarray
    yd: np.ndarray          # conditioned y at 100 ms, newest first
    ud: np.ndarray          # mean applied input over each 100 ms, newest first
    pred: np.ndarray        # k-step prediction scratch
    roots: np.ndarray       # complex poles scratch
    a_mode: np.ndarray      # the law's model: the mode seen through the output filter
    b_mode: np.ndarray
    mwork: np.ndarray       # design matrix, inverse, Gauss-Jordan
    p1: np.ndarray          # M^-1 E1
    p2: np.ndarray          # M^-1 E2
    x: np.ndarray           # the law's regressor X
    v_past: np.ndarray      # law outputs (before the output filter), newest first
    y_past: np.ndarray      # conditioned y at 20 ms, newest first
    lp: np.ndarray          # output filter stages
    s_poly: np.ndarray      # u(alpha) coefficients, for the one-step rule
    a_work: np.ndarray      # choose_alpha workspaces
    d_work: np.ndarray
    r_work: np.ndarray
    ds: np.ndarray


_PRBS_SEED = 0xB5AD
WARM_P = 1.0
"""The identifier's covariance when it starts from a loaded model (p0 would forget it)."""


@njit(cache=True, nogil=True)
def _prbs_sign(sc) -> float:
    """+-1 from a 16-bit maximal-length LFSR (x^16 + x^14 + x^13 + x^11 + 1)."""
    lfsr = sc.prbs
    bit = (lfsr ^ (lfsr >> 2) ^ (lfsr >> 3) ^ (lfsr >> 5)) & 1
    lfsr = (lfsr >> 1) | (bit << 15)
    sc.prbs = lfsr
    return 1.0 if lfsr & 1 else -1.0


@njit(cache=True, nogil=True)
def _push(past: np.ndarray, value) -> None:
    for i in range(past.shape[0] - 1, 0, -1):
        past[i] = past[i - 1]
    if past.shape[0] > 0:
        past[0] = value


@njit(cache=True, nogil=True)
def _kstep_error(theta: np.ndarray, n: int, k: int, yd: np.ndarray, ud: np.ndarray,
                 pred: np.ndarray) -> float:
    """yd[0] minus its prediction from the data k updates back (the model run freely on the
    measured inputs over the last k updates). pred[j] holds y at lag j (0 = now)."""
    for j in range(n + k):
        pred[j] = yd[j]
    for j in range(k - 1, -1, -1):
        acc = 0.0
        for i in range(n):
            acc -= theta[i] * pred[j + 1 + i]
            acc += theta[n + i] * ud[j + i]
        pred[j] = acc
    return yd[0] - pred[0]


@njit(cache=True, nogil=True)
def _mode_of(theta: np.ndarray, n: int, par, roots: np.ndarray
             ) -> tuple[bool, complex, complex]:
    """The dominant mode of ``theta`` at the identifier's rate, if acceptable: in the band,
    damped at least ``min_damping``, a residue that is not zero."""
    found, p, r = dominant_mode(theta[:n], theta[n:], par.ts * par.decimation,
                                par.band_lo_hz, par.band_hi_hz, roots)
    if not found or abs(r) == 0.0:
        return False, p, r
    s = np.log(p)
    if -s.real / abs(s) < par.min_damping:
        return False, p, r
    return True, p, r


@njit(cache=True, nogil=True)
def _put_in_service(par, st: AddonState, source: np.ndarray) -> bool:
    """Design the law from the model ``source`` (the identifier's or a loaded one); False
    (nothing changed) when it has no acceptable mode or the design is singular."""
    n = st.theta.shape[0] // 2
    ok, p, r = _mode_of(source, n, par, st.roots)
    if not ok:
        return False
    p20, r20 = to_control_rate(p, r, par.decimation)
    mode_polynomials(p20, r20, par.lp_pole, st.lp.shape[0], st.a_mode, st.b_mode)
    cond = design_mode_law(st.a_mode, st.b_mode, st.mwork, st.p1, st.p2)
    if not (cond <= par.cond_max):
        return False
    sc = st.sc[0]
    for i in range(source.shape[0]):
        st.theta_s[i] = source[i]
    sc.mode_p = p20
    sc.mode_r = r20
    sc.cond = cond
    sc.has_service = 1
    return True


@njit(cache=True, nogil=True)
def _alpha_within_limit(c0: float, s1: float, s2: float, alpha_t: float,
                        u_max: float) -> float:
    """The alpha in [alpha_t, 1] nearest alpha_t with |u(alpha)| <= u_max, where
    u(alpha) = c0 + s1 (alpha - 1) + s2 (alpha^2 - 1); 1 when there is none."""
    if abs(c0 + s1 * (alpha_t - 1.0) + s2 * (alpha_t * alpha_t - 1.0)) <= u_max:
        return alpha_t
    best = 1.0
    for sign in (-1.0, 1.0):
        # s2 a^2 + s1 a + c = 0 with c = c0 - s1 - s2 - sign u_max
        c = c0 - s1 - s2 - sign * u_max
        if abs(s2) <= 1e-12 * (abs(s1) + abs(c)):
            if s1 != 0.0:
                root = -c / s1
                if alpha_t <= root <= best:
                    best = root
            continue
        disc = s1 * s1 - 4.0 * s2 * c
        if disc < 0.0:
            continue
        # the cancellation-free pair of roots
        q = -0.5 * (s1 + math.copysign(math.sqrt(disc), s1))
        for root in (q / s2, c / q if q != 0.0 else math.inf):
            if alpha_t <= root <= best:
                best = root
    return best


@njit(cache=True, nogil=True)
def _law(par, st: AddonState, yf: float) -> float:
    """The pole-shift control of this sample (before the output filter); sets alpha."""
    sc = st.sc[0]
    nf = st.v_past.shape[0]
    m = st.x.shape[0]
    for i in range(nf):
        st.x[i] = -st.v_past[i]
    st.x[nf] = -yf
    for i in range(m - nf - 1):
        st.x[nf + 1 + i] = -st.y_past[i]
    s1 = 0.0
    s2 = 0.0
    for i in range(m):
        s1 += st.x[i] * st.p1[i]
        s2 += st.x[i] * st.p2[i]
    if par.alpha_rule == 0:
        alpha_target = math.exp(-par.shift * sc.shift_scale)
        # the limit binds on what reaches the plant, the output filter's response to v:
        # u_out = free + g v with g = (1 - lp)^stages
        free = 0.0
        g = 1.0
        for i in range(st.lp.shape[0]):
            free = par.lp_pole * st.lp[i] + (1.0 - par.lp_pole) * free
            g *= 1.0 - par.lp_pole
        alpha = alpha_target
        u = s1 * (alpha - 1.0) + s2 * (alpha * alpha - 1.0)
        if abs(free + g * u) > par.u_max:
            alpha = _alpha_within_limit(free, g * s1, g * s2, alpha, par.u_max)
            u = s1 * (alpha - 1.0) + s2 * (alpha * alpha - 1.0)
            sc.limited += 1
    else:
        # the paper's criterion: the prediction of the conditioned y one sample ahead
        c = -st.a_mode[0] * yf - st.a_mode[1] * st.y_past[0] + st.b_mode[1] * st.v_past[0]
        st.s_poly[0] = -(s1 + s2)
        st.s_poly[1] = s1
        st.s_poly[2] = s2
        hi = min(1.0, (1.0 - 1e-3) / abs(sc.mode_p))
        alpha, u, _ = choose_alpha(st.s_poly, c, st.b_mode[0], 0.0, min(par.alpha_min, hi), hi,
                                   -par.u_max, par.u_max, TIE_MAX, sc.alpha, st.a_work,
                                   st.d_work, st.r_work, st.ds)
        u = min(max(u, -par.u_max), par.u_max)
    sc.alpha = alpha
    return u


@njit(cache=True, nogil=True)
def _effort(par, sc, u_law: float) -> None:
    """The effort rule: a law's output above ``effort_max`` RMS in quiet operation (or longer
    than ``effort_grace`` into a disturbance, when a large output is first the law's job)
    halves the shift."""
    if sc.effort_hold > 0:
        sc.effort_hold -= 1
    sc.effort_ms += par.effort_weight * (u_law * u_law - sc.effort_ms)
    if sc.freeze_left > 0 or sc.settle_left > 0:
        sc.disturbed += 1
        if sc.disturbed <= par.effort_grace:
            return
    else:
        sc.disturbed = 0
    if sc.effort_ms > par.effort_max ** 2 and sc.effort_hold == 0:
        # halve the shift, and come back only to below where the loop broke into it
        sc.shift_cap = max(par.scale_min, 0.75 * sc.shift_scale)
        sc.shift_scale = max(par.scale_min, 0.5 * sc.shift_scale)
        sc.effort_ms = 0.25 * par.effort_max ** 2
        sc.effort_hold = par.effort_hold
        sc.effort_cuts += 1
    else:
        sc.shift_scale = min(sc.shift_cap, sc.shift_scale + par.recover)
        sc.shift_cap = min(1.0, sc.shift_cap + 0.1 * par.recover)


@njit(cache=True, nogil=True)
def _identify(par, st: AddonState, yf: float) -> None:
    """One 100 ms identifier update: guard, RLS step, validity scores, state machine."""
    sc = st.sc[0]
    n = st.theta.shape[0] // 2
    _push(st.yd, yf)
    _push(st.ud, sc.u_block / par.decimation)
    sc.u_block = 0.0
    if sc.t < par.decimation * (n + par.predict_updates + 1):
        return  # histories still filling
    for i in range(n):
        st.phi[i] = -st.yd[1 + i]
        st.phi[n + i] = st.ud[i]
    eps = yf
    for i in range(2 * n):
        eps -= st.theta[i] * st.phi[i]
    e2 = eps * eps
    # armed with a model in service, and 10 s into a commissioning (once the error's running
    # mean means something)
    armed = sc.has_service == 1 or sc.updates >= 100
    if armed and e2 > max(par.freeze_ratio ** 2 * sc.err_ms, par.freeze_floor ** 2):
        sc.freeze_left = par.freeze_hold
        if e2 > par.settle_ratio ** 2 * sc.err_ms:
            # a disturbance, not a burst of load noise: the plant may come out of it changed
            # (a line out), so the identifier may learn again once it is over
            if sc.settle_left == 0:
                for i in range(2 * n):
                    st.P[i, i] += par.reidentify_p
            sc.settle_left = par.settle
    sc.err_ms += 0.02 * (e2 - sc.err_ms)
    if sc.freeze_left > 0:
        sc.freeze_left -= 1
        sc.frozen_updates += 1
        if sc.state == ACTIVE:
            sc.state = FROZEN
        return
    if sc.state == FROZEN:
        sc.state = ACTIVE
    _, _, outcome = crls_update(st.theta, st.P, st.phi, yf, par.forgetting, False, 0.5,
                                BETA_CAPPED, 1e-12, par.p0, par.trace_max, st.rls_work)
    sc.covariance_resets += outcome == UPDATE_RESET
    sc.updates += 1
    if sc.settle_left > 0:
        # the scores judge the model on the operating point, not on the disturbance
        sc.settle_left -= 1
        return
    # validity: k-step prediction errors relative to the signal's power
    w = par.validity_weight
    k = par.predict_updates
    e_i = _kstep_error(st.theta, n, k, st.yd, st.ud, st.pred)
    sc.v_num_i += w * (e_i * e_i - sc.v_num_i)
    sc.v_den += w * (yf * yf - sc.v_den)
    if sc.has_service == 1:
        e_s = _kstep_error(st.theta_s, n, k, st.yd, st.ud, st.pred)
        sc.v_num_s += w * (e_s * e_s - sc.v_num_s)
    v_i = sc.v_num_i / max(sc.v_den, 1e-300)
    v_s = sc.v_num_s / max(sc.v_den, 1e-300)
    if sc.state == WAITING and sc.t >= par.commission_n and v_i <= par.accept_validity:
        if _put_in_service(par, st, st.theta):
            _commissioned(sc, v_i)
    elif sc.state == ACTIVE:
        sc.scored += 1
        # the plant has changed when the identifier, tracking it, predicts better than the
        # model in service (a damped closed loop alone makes both worse alike) and has moved
        # the mode's frequency away from the one the law works on (checked once a second,
        # and only then: it costs a root finding)
        degraded = sc.scored > par.settle and v_s > max(par.reidentify_ratio * v_i,
                                                        par.reidentify_floor)
        if degraded and (sc.degraded == 0 or sc.degraded % 10 == 0):
            ok, p, _ = _mode_of(st.theta, n, par, st.roots)
            f_i = np.arctan2(p.imag, p.real) / (2.0 * np.pi * par.ts * par.decimation)
            f_s = np.arctan2(sc.mode_p.imag, sc.mode_p.real) / (2.0 * np.pi * par.ts)
            sc.mode_moved = 1 if ok and abs(f_i - f_s) > par.reidentify_shift * f_s else 0
        degraded = degraded and sc.mode_moved == 1
        sc.degraded = sc.degraded + 1 if degraded else 0
        if sc.degraded >= par.reidentify_hold:
            sc.degraded = 0
            sc.mode_moved = 0
            sc.reidentifications += 1
            for i in range(2 * n):
                st.P[i, i] += par.reidentify_p
            if par.probe:
                sc.state = REIDENTIFYING
                sc.phase_left = par.commission_n


@njit(cache=True, nogil=True)
def _commissioned(sc, v: float) -> None:
    sc.state = ACTIVE
    sc.commissions += 1
    sc.v_num_s = sc.v_num_i
    sc.v_base = max(v, 1e-6)
    sc.degraded = 0
    sc.scored = 0


@njit(cache=True, nogil=True)
def addon_step(params: np.ndarray, st: AddonState, y: float, y_ref: float, u_applied: float,
               has_applied: bool) -> float:
    """One 20 ms sample: returns the add-on's u within +-u_max. A non-finite input is
    rejected and counted, the state is left untouched and the last output returned."""
    par = params[0]
    sc = st.sc[0]
    if not (np.isfinite(y) and np.isfinite(y_ref) and (np.isfinite(u_applied)
                                                       or not has_applied)):
        sc.rejected += 1
        sc.reported = REJECTED
        return sc.u
    x = y - y_ref
    # a step far beyond the plant's sample-to-sample motion is a fault applied or cleared,
    # not an oscillation: the input is held over it (at most jump_max samples)
    dx = x - sc.x_last
    sc.x_last = x
    jump = sc.t > 0 and dx * dx > max(par.jump_ratio ** 2 * sc.jump_ms, par.jump_floor ** 2)
    away = x - sc.x_held
    if sc.jump_run == 0 and jump:  # a fault applied (or a line opened): hold
        sc.jumps += 1
        sc.jump_run = 1
        sc.jump_size = abs(dx)
        x = sc.x_held
    elif sc.jump_run > 0 and abs(away) > 0.5 * sc.jump_size and sc.jump_run < par.jump_max:
        sc.jump_run += 1
        x = sc.x_held
    else:  # back more than halfway (the fault cleared), or the longest hold: taken again
        if sc.jump_run == 0 and sc.t > 0:
            sc.jump_ms += par.jump_weight * (dx * dx - sc.jump_ms)
        sc.jump_run = 0
        sc.x_held = x
    yf = par.f_b0 * x + sc.f_z1
    sc.f_z1 = par.f_b1 * x - par.f_a1 * yf + sc.f_z2
    sc.f_z2 = par.f_b2 * x - par.f_a2 * yf
    sc.u_block += u_applied if has_applied else sc.u
    sc.t += 1
    if sc.t % par.decimation == 0:
        _identify(par, st, yf)
    # probing: count down (not while the guard holds), then put the result in service
    if sc.state == PROBING or sc.state == REIDENTIFYING:
        if sc.freeze_left == 0:
            sc.phase_left -= 1
        if sc.phase_left <= 0:
            if _put_in_service(par, st, st.theta):
                _commissioned(sc, sc.v_num_i / max(sc.v_den, 1e-300))
            else:
                sc.phase_left = par.commission_n // 4  # no usable mode yet: probe on
    # re-identifying: a model judged invalid does not control; the probe runs open loop
    in_service = sc.has_service == 1 and sc.state != PROBING and sc.state != REIDENTIFYING
    u_law = 0.0
    if in_service:
        v = _law(par, st, yf)
        _push(st.v_past, v)
        for i in range(st.lp.shape[0]):
            st.lp[i] = par.lp_pole * st.lp[i] + (1.0 - par.lp_pole) * v
            v = st.lp[i]
        u_law = v
        _effort(par, sc, u_law)
    else:
        sc.alpha = 1.0
    _push(st.y_past, yf)
    probing = par.probe and (sc.state == PROBING or sc.state == REIDENTIFYING)
    if not probing:
        sc.probe = 0.0
    elif sc.t % par.probe_hold == 0:  # held over whole identifier blocks
        sc.probe = par.probe_amplitude * _prbs_sign(sc)
    u = u_law + sc.probe
    if not np.isfinite(u):
        u = 0.0
    u = min(max(u, -par.u_max), par.u_max)
    sc.u = u
    sc.reported = sc.state
    return u


@dataclass(frozen=True)
class AddonConfig:
    """Parameters of the self-tuning add-on (defaults: the two-area plant, measured in
    docs/ARCHITECTURE.md, "The self-tuning add-on")."""

    u_max: float = 0.55
    ts: float = 0.02
    """The control's sample time (the wire contract's 20 ms)."""
    decimation: int = 5
    """Control samples per identifier update: the identifier runs at 100 ms."""
    order: int = 8
    """ARX(order, order) at the identifier's rate."""
    washout_s: float = 3.0
    lowpass_hz: float = 1.5
    probe: bool = True
    """False (``--no-probe``): never excite the plant; wait for natural excitation."""
    probe_amplitude: float = 0.055
    """Of the commissioning PRBS on delta m_se."""
    probe_hold_s: float = 0.1
    commission_s: float = 40.0
    forgetting: float = 0.999
    """Per identifier update: a memory of about 100 s."""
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
    band_hz: tuple[float, float] = (0.2, 1.0)
    """Where the inter-area mode is looked for."""
    shift_per_s: float = 1.5
    """Target decay added to the mode's poles: alpha* = exp(-shift Ts)."""
    effort_rms_max: float = 0.15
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

    def params(self) -> np.ndarray:
        """The kernel's parameters: one ``PARAMS`` record."""
        update = self.ts * self.decimation
        f = prefilter_coefficients(self.washout_s, self.lowpass_hz, self.ts)
        return _record(PARAMS, dict(
            u_max=self.u_max, ts=self.ts, decimation=self.decimation,
            f_b0=f[0], f_b1=f[1], f_b2=f[2], f_a1=f[3], f_a2=f[4],
            probe=self.probe, probe_amplitude=self.probe_amplitude,
            probe_hold=max(1, round(self.probe_hold_s / self.ts)),
            commission_n=max(1, round(self.commission_s / self.ts)),
            forgetting=self.forgetting,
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
            predict_updates=max(1, round(self.predict_s / update)),
            validity_weight=min(1.0, update / self.validity_tau_s),
            reidentify_ratio=self.reidentify_ratio, reidentify_shift=self.reidentify_shift,
            reidentify_floor=self.reidentify_floor,
            reidentify_hold=max(1, round(self.reidentify_hold_s / update)),
            reidentify_p=self.reidentify_p, accept_validity=self.accept_validity,
            min_damping=self.min_damping, cond_max=self.cond_max,
            jump_ratio=self.jump_ratio, jump_floor=self.jump_floor,
            jump_max=round(self.jump_max_s / self.ts),
            jump_weight=min(1.0, self.ts / self.jump_tau_s)))


def _record(dtype: np.dtype, values: dict) -> np.ndarray:
    missing = set(dtype.names) - set(values)
    if missing:
        raise ValueError(f"no value for {sorted(missing)}")
    record = np.zeros(1, dtype=dtype)
    for name, value in values.items():
        record[name] = value
    return record


LP_ORDER = 2
"""Stages of the law's output low-pass."""


def allocate_state(config: AddonConfig) -> AddonState:
    n = config.order
    m = 3  # the law: F = 1 + f1 q^-1, G = g0 + g1 q^-1
    k = max(1, round(config.predict_s / (config.ts * config.decimation)))
    return AddonState(
        sc=np.zeros(1, dtype=SCALARS), theta=np.zeros(2 * n), P=np.zeros((2 * n, 2 * n)),
        theta_s=np.zeros(2 * n), phi=np.zeros(2 * n), rls_work=np.zeros(6 * n),
        yd=np.zeros(n + k + 1), ud=np.zeros(n + k + 1), pred=np.zeros(n + k + 1),
        roots=np.zeros(n, dtype=np.complex128), a_mode=np.zeros(2), b_mode=np.zeros(2),
        mwork=np.zeros((m, 4 * m)), p1=np.zeros(m), p2=np.zeros(m), x=np.zeros(m),
        v_past=np.zeros(1), y_past=np.zeros(1), lp=np.zeros(LP_ORDER),
        s_poly=np.zeros(3), a_work=np.zeros(3), d_work=np.zeros((2, 2)),
        r_work=np.zeros((2, 2)), ds=np.zeros(2))


@njit(cache=True, nogil=True)
def _load_service(params: np.ndarray, st: AddonState, v_base: float) -> bool:
    if not _put_in_service(params[0], st, st.theta_s):  # in place: reads what it writes
        return False
    _commissioned(st.sc[0], v_base)
    st.sc[0].commissions = 0
    return True


class ModelError(ValueError):
    """A model file that cannot be used by this add-on."""


class SelfTuningAddon:
    """The self-tuning add-on behind one ``step(y, y_ref, u_applied) -> u`` call.

    Starts from no model (probing, or waiting with ``probe=False``) unless ``model`` (a
    dict from ``model`` / ``load_model``) is given: then it starts in service with it.
    """

    def __init__(self, model: dict | None = None, **params: object) -> None:
        self.config = AddonConfig(**params)
        self._par = self.config.params()
        self._st = allocate_state(self.config)
        self._model = None if model is None else self._checked(model)
        self.reset()

    def reset(self) -> None:
        """Back to the start: no model (or the loaded one), empty histories, zero counters."""
        st = self._st
        for array in st[1:]:
            array[...] = 0
        sc = st.sc
        sc[...] = np.zeros(1, dtype=SCALARS)
        sc["prbs"] = _PRBS_SEED
        sc["alpha"] = 1.0
        sc["shift_scale"] = 1.0
        sc["shift_cap"] = 1.0
        st.P[...] = np.eye(st.P.shape[0]) * self.config.p0
        if self._model is not None:
            st.theta_s[:] = self._model["theta"]
            st.theta[:] = self._model["theta"]
            if not _load_service(self._par, st, float(self._model["validity"])):
                raise ModelError("the loaded model has no usable inter-area mode")
            st.P[...] = np.eye(st.P.shape[0]) * WARM_P
            # the guard is armed from the first sample: its yardstick comes with the model
            sc["err_ms"] = float(self._model["error_ms"])
        if self._model is None:
            sc["state"] = PROBING if self.config.probe else WAITING
        sc["phase_left"] = self._par["commission_n"][0]
        sc["reported"] = sc["state"]

    def step(self, y: float, y_ref: float = 0.0, u_applied: float | None = None) -> float:
        """One sample: returns u within +-u_max. ``u_applied`` is the input that reached the
        plant since the previous call (by default the u last returned)."""
        has = u_applied is not None
        return addon_step(self._par, self._st, float(y), float(y_ref),
                          float(u_applied) if has else 0.0, has)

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
        """The identifier's present estimate [a1..an, b1..bn] at 100 ms (a copy)."""
        return self._st.theta.copy()

    @property
    def theta_names(self) -> list[str]:
        n = self.config.order
        return [f"a{i + 1}" for i in range(n)] + [f"b{i + 1}" for i in range(n)]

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
        found, p, _ = dominant_mode(self._st.theta[:n], self._st.theta[n:],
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
            "rejected", "limited", "effort_cuts", "updates", "covariance_resets")}

    # --- the model as a file -------------------------------------------------------------
    def model(self) -> dict:
        """The model in service (with what made it), for ``load_model`` / ``--model-out``."""
        if not self.in_service:
            raise ModelError("no model in service yet (the add-on is still commissioning)")
        freq, damping = self.mode
        cfg = self.config
        return {"kind": MODEL_KIND, "version": MODEL_VERSION,
                "theta": [float(v) for v in self._st.theta_s], "order": cfg.order,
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
        if model.get("version") != MODEL_VERSION:
            raise ModelError(f"model version {model.get('version')}, this add-on reads "
                             f"{MODEL_VERSION}")
        expected = {"order": cfg.order, "ts": cfg.ts, "decimation": cfg.decimation,
                    "conditioning": {"washout_s": cfg.washout_s,
                                     "lowpass_hz": cfg.lowpass_hz}}
        for key, value in expected.items():
            if model.get(key) != value:
                raise ModelError(f"the model was made with {key} = {model.get(key)}, this "
                                 f"add-on uses {value}")
        theta = np.asarray(model.get("theta", ()), dtype=float)
        if theta.shape != (2 * cfg.order,) or not np.all(np.isfinite(theta)):
            raise ModelError(f"theta must hold {2 * cfg.order} finite numbers")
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


def config_dict(config: AddonConfig) -> dict:
    return asdict(config)

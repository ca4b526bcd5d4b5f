"""The self-tuning add-on's kernel: one 20 ms sample (``addon_step``) over the arrays of
``AddonState``, its parameter and scalar records, and the state codes it reports.

Pure ``@njit`` functions that allocate nothing; ``controller.addon`` holds the Python side
(``AddonConfig``, ``SelfTuningAddon``, model files) and describes the algorithm."""


import math
from typing import NamedTuple

import numpy as np
from numba import njit

from bridge.wire import CONTROL_STATUS
from controller.identifier import BETA_CAPPED, UPDATE_CONSTRAINED, UPDATE_RESET, crls_pem_update
from controller.mode_model import (
    design_mode_law,
    dominant_mode,
    mode_polynomials,
    polish_mode,
    to_control_rate,
)
from controller.pole_shift import TIE_MAX, choose_alpha
from controller.polynomial import roots_inside

# states: the control frame's status codes (bridge.wire.CONTROL_STATUS)
REJECTED, WAITING, PROBING, ACTIVE, FROZEN, REIDENTIFYING = (
    CONTROL_STATUS.index(name) for name in ("rejected", "waiting", "probing", "in service",
                                            "frozen", "reidentifying"))
ALPHA_RULES = {"limit": 0, "one-step": 1}
"""The codes of ``AddonConfig.alpha_rule`` the kernel knows."""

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
    ("mode_p_lag", np.complex128),  # the same pole at the identifier's 100 ms lags
    ("cond", np.float64),
    ("x_held", np.float64),         # the last input sample the law accepted
    ("x_last", np.float64),         # the last input sample
    ("jump_size", np.float64),      # the step that began the present hold
    ("jump_ms", np.float64),        # running mean square of accepted sample-to-sample steps
    ("jump_run", np.int64),         # samples held in the present jump
    ("jumps", np.int64),            # jumps held (a fault's application or clearing)
    ("constrained", np.int64),      # identifier updates the CRLS constraint cut (beta < 1)
    ("max_step", np.float64),       # the largest parameter step of one update (its norm)
    ("redesigns", np.int64),        # laws re-designed from the running estimate
    ("held", np.int64),             # re-designs refused (no usable mode): the last law kept
    ("c_stable", np.int64),         # the noise model C has its roots inside the circle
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
    ("noise_order", np.int64), ("pem", np.bool_), ("interleave", np.bool_),
    ("constrain", np.bool_), ("beta0", np.float64), ("constrain_after", np.int64),
    ("follow", np.bool_), ("arm_updates", np.int64), ("err_weight", np.float64),
    ("c_radius", np.float64), ("settle_holds", np.bool_),
])


class AddonState(NamedTuple):
    """Every array the kernel reads and writes, allocated once."""

    sc: np.ndarray          # one SCALARS record
    theta: np.ndarray       # identifier estimate [a1..an, b1..bn, c1..cm] (100 ms lags)
    P: np.ndarray           # its covariance
    theta_s: np.ndarray     # the model in service
    phi: np.ndarray         # regressor
    psi: np.ndarray         # gain regressor: phi filtered by 1 / C (phi itself for ARX)
    rls_work: np.ndarray
    yh: np.ndarray          # ring of the conditioned y at 20 ms (index: sample % length)
    uh: np.ndarray          # ring of the applied input averaged over the 100 ms to each sample
    eh: np.ndarray          # ring of the a-posteriori residuals (the ARMAX noise regressors)
    psih: np.ndarray        # ring of the gain regressors (rows)
    ublk: np.ndarray        # the last ``decimation`` applied inputs (ring)
    cwork: np.ndarray       # C's stability test scratch
    yd: np.ndarray          # conditioned y at 100 ms lags, newest first (gathered)
    ud: np.ndarray          # mean applied input over each 100 ms, newest first (gathered)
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


COLD, WARM, POLISH = range(3)
"""How ``_put_in_service`` finds the dominant mode."""
PRBS_SEED = 0xB5AD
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
def _mode_of(theta: np.ndarray, n: int, par, roots: np.ndarray, warm: bool = False
             ) -> tuple[bool, complex, complex]:
    """The dominant mode of ``theta`` at the identifier's rate, if acceptable: in the band,
    damped at least ``min_damping``, a residue that is not zero (``warm``: the root finding
    starts from the poles ``roots`` holds)."""
    found, p, r = dominant_mode(theta[:n], theta[n:2 * n], par.ts * par.decimation,
                                par.band_lo_hz, par.band_hi_hz, roots, warm)
    if not found or abs(r) == 0.0:
        return False, p, r
    s = np.log(p)
    if -s.real / abs(s) < par.min_damping:
        return False, p, r
    return True, p, r


@njit(cache=True, nogil=True)
def _put_in_service(par, st: AddonState, source: np.ndarray, search: int = COLD) -> bool:
    """Design the law from the model ``source`` (the identifier's or a loaded one); False
    (nothing changed) when it has no acceptable mode or the design is singular. ``search``:
    every root from scratch (COLD), from the last design's roots (WARM), or only the last
    design's pole polished by Newton's iteration (POLISH: the running estimate between its
    100 ms looks at every root, which keep the choice of the dominant pair current)."""
    n = (st.theta.shape[0] - par.noise_order) // 2
    sc = st.sc[0]
    ok = False
    if search == POLISH and sc.has_service == 1:
        ok, p, r = polish_mode(source[:n], source[n:2 * n], par.ts * par.decimation,
                               par.band_lo_hz, par.band_hi_hz, sc.mode_p_lag)
        ok = ok and abs(r) > 0.0 and -np.log(p).real / abs(np.log(p)) >= par.min_damping
    if not ok:
        ok, p, r = _mode_of(source, n, par, st.roots, search != COLD)
    if not ok:
        return False
    p20, r20 = to_control_rate(p, r, par.decimation)
    mode_polynomials(p20, r20, par.lp_pole, st.lp.shape[0], st.a_mode, st.b_mode)
    cond = design_mode_law(st.a_mode, st.b_mode, st.mwork, st.p1, st.p2)
    if not (cond <= par.cond_max):
        return False
    for i in range(source.shape[0]):
        st.theta_s[i] = source[i]
    sc.mode_p_lag = p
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
def _back(head: int, lag: int, size: int) -> int:
    """The ring index ``lag`` samples before the one at ``head`` (lag < size; no division:
    a modulo per lookup was a tenth of the step)."""
    i = head - lag
    return i + size if i < 0 else i


@njit(cache=True, nogil=True)
def _gather(par, st: AddonState) -> None:
    """yd[i], ud[i]: the conditioned y and the 100 ms mean input i identifier lags back."""
    size = st.yh.shape[0]
    head = st.sc[0].t % size
    for i in range(st.yd.shape[0]):
        k = _back(head, par.decimation * i, size)
        st.yd[i] = st.yh[k]
        st.ud[i] = st.uh[k]


@njit(cache=True, nogil=True)
def _regressors(par, st: AddonState) -> None:
    """phi = [-y(t-1..t-n), u(t..t-n+1), e(t-1..t-m)] at 100 ms lags; psi = phi filtered by
    1 / C (the recursive prediction-error gradient) when the noise model is used and stable."""
    sc = st.sc[0]
    n = st.yd.shape[0] - par.predict_updates - 1
    m = par.noise_order
    size = st.eh.shape[0]
    head = sc.t % size
    for i in range(n):
        st.phi[i] = -st.yd[1 + i]
        st.phi[n + i] = st.ud[i]
    for j in range(m):
        st.phi[2 * n + j] = st.eh[_back(head, par.decimation * (j + 1), size)]
    for i in range(st.phi.shape[0]):
        st.psi[i] = st.phi[i]
    if par.pem and m > 0 and sc.c_stable == 1:
        for j in range(m):
            row = _back(head, par.decimation * (j + 1), size)
            c = st.theta[2 * n + j]
            for i in range(st.psi.shape[0]):
                st.psi[i] -= c * st.psih[row, i]


@njit(cache=True, nogil=True)
def _identify(par, st: AddonState, yf: float) -> bool:
    """One identifier update: guard, C(RLS) step of the ARMAX model, validity scores, state
    machine; True when the estimate moved (not held by the guard, not still filling)."""
    sc = st.sc[0]
    n = st.theta_s.shape[0] - par.noise_order
    n //= 2
    if sc.t < par.decimation * (n + par.predict_updates + 1):
        return False  # histories still filling
    _gather(par, st)
    _regressors(par, st)
    t = sc.t
    L = st.psih.shape[0]
    eps = yf
    for i in range(st.theta.shape[0]):
        eps -= st.theta[i] * st.phi[i]
    e2 = eps * eps
    # armed with a model in service, and 10 s into a commissioning (once the error's running
    # mean means something)
    armed = sc.has_service == 1 or sc.updates >= par.arm_updates
    if armed and e2 > max(par.freeze_ratio ** 2 * sc.err_ms, par.freeze_floor ** 2):
        sc.freeze_left = par.freeze_hold
        if e2 > par.settle_ratio ** 2 * sc.err_ms:
            # a disturbance, not a burst of load noise: the plant may come out of it changed
            # (a line out), so the identifier may learn again once it is over
            if sc.settle_left == 0:
                for i in range(st.theta.shape[0]):
                    st.P[i, i] += par.reidentify_p
            sc.settle_left = par.settle
    sc.err_ms += par.err_weight * (e2 - sc.err_ms)
    ringdown = par.settle_holds and sc.settle_left > 0
    if ringdown:
        sc.settle_left -= 1
    if sc.freeze_left > 0 or ringdown:
        sc.freeze_left = max(sc.freeze_left - 1, 0)
        sc.frozen_updates += 1
        # a held sample is no residual of the model: it enters the noise regressors as 0
        st.eh[t % L] = 0.0
        for i in range(st.psi.shape[0]):
            st.psih[t % L, i] = 0.0
        if sc.state == ACTIVE:
            sc.state = FROZEN
        return False
    if sc.state == FROZEN:
        sc.state = ACTIVE
    work = st.rls_work
    old = work[3 * st.theta.shape[0]:]
    for i in range(st.theta.shape[0]):
        old[i] = st.theta[i]
    _, _, outcome = crls_pem_update(
        st.theta, st.P, st.phi, st.psi, yf, par.forgetting,
        par.constrain and sc.updates >= par.constrain_after, par.beta0, BETA_CAPPED, 1e-12,
        par.p0, par.trace_max, work)
    sc.covariance_resets += outcome == UPDATE_RESET
    sc.constrained += outcome == UPDATE_CONSTRAINED
    step = 0.0
    post = yf
    for i in range(st.theta.shape[0]):
        step += (st.theta[i] - old[i]) ** 2
        post -= st.theta[i] * st.phi[i]
    sc.max_step = max(sc.max_step, math.sqrt(step))
    st.eh[t % L] = post
    for i in range(st.psi.shape[0]):
        st.psih[t % L, i] = st.psi[i]
    sc.updates += 1
    m = par.noise_order
    # the slow figures every 100 ms, each on its own sample (interleaved: the law's every
    # root on the first, the noise model's stability on the second, the validity scores on
    # the third), so that no sample does them all
    phase = t % par.decimation
    if par.pem and m > 0 and (not par.interleave or phase == min(1, par.decimation - 1)):
        # the gradient filter 1 / C is used only while C is stable (with a margin)
        sc.c_stable = 1 if roots_inside(st.theta[2 * n:], m, par.c_radius, st.cwork) else 0
    if sc.settle_left > 0:
        # the scores judge the model on the operating point, not on the disturbance
        sc.settle_left -= 1
        return True
    if par.interleave and phase != min(2, par.decimation - 1):
        return True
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
    elif sc.state == ACTIVE and not par.follow:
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
            for i in range(st.theta.shape[0]):
                st.P[i, i] += par.reidentify_p
            if par.probe:
                sc.state = REIDENTIFYING
                sc.phase_left = par.commission_n
    return True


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
    sc.t += 1
    t = sc.t
    st.ublk[t % par.decimation] = u_applied if has_applied else sc.u
    block = 0.0
    for j in range(par.decimation - 1, -1, -1):  # oldest first
        block += st.ublk[(t - j) % par.decimation]
    st.yh[t % st.yh.shape[0]] = yf
    st.uh[t % st.uh.shape[0]] = block / par.decimation
    if par.interleave or t % par.decimation == 0:
        moved = _identify(par, st, yf)
        # the law follows the running estimate: re-designed on every update the estimate
        # makes in service, except while a disturbance's ringdown rules the data (the
        # settle time), when the law keeps the model it had
        if (moved and par.follow and sc.state == ACTIVE and sc.has_service == 1
                and sc.settle_left == 0):
            if _put_in_service(par, st, st.theta, WARM if t % par.decimation == 0
                               else POLISH):
                sc.redesigns += 1
            else:
                sc.held += 1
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


LP_ORDER = 2
"""Stages of the law's output low-pass."""


@njit(cache=True, nogil=True)
def load_service(params: np.ndarray, st: AddonState, v_base: float) -> bool:
    if not _put_in_service(params[0], st, st.theta_s):  # in place: reads what it writes
        return False
    _commissioned(st.sc[0], v_base)
    st.sc[0].commissions = 0
    return True


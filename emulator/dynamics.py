"""The two-area plant's equations and its RK4 step, as numba kernels over flat arrays.

Positive-sequence phasor model, per unit (machines on their own base, network on 100 MVA):

- machines: 6th-order subtransient d-q model (Anderson & Fouad; Sauer & Pai's two-axis model
  with one damper per axis), optional d-axis saturation (``saturation``). Table III has
  x''d = x''q, so each stator is a constant Norton admittance and the network with
  constant-impedance loads is one constant matrix per topology;
- IEEE ST1A static exciter: transducer lag TR, lead-lag TC/TB, gain KA, output limits;
- GE mechanical-hydraulic governor (speed relay T1, gate servo T3, droop R) driving a
  tandem-compound single-reheat steam turbine (IEEE 1973 committee report: steam chest T4,
  reheater T5, crossover T6, power fractions K2, K3, K4 of the paper's "IEEE type 2" data);
- UPFC at bus 7 on tie circuit 7-8a: series and shunt converters as voltage sources
  m k v_dc at an angle to the bus-7 voltage, behind their transformer reactances x_se, x_sh,
  and the DC-link energy balance; PI controls of the paper's Fig. 2 (series: P and Q of the line
  toward their references through the quadrature and in-phase injection; shunt: |V7| through
  m_sh, v_dc through delta_sh), with the add-on input u = delta m_se. The controls see P, Q and
  |V7| through first-order measurement lags T_m (transducers), so f(x, u) has no algebraic loop.

Both converter voltages are referred to the bus-7 voltage angle (the converters' PLL frame),
which makes the network solution nonlinear in V7 alone; it is solved in closed form (see
``solve_network``).

State layout: machine k at ``k * N_STATES`` (``STATE_NAMES``), then the UPFC's ``N_UPFC``
states at ``n_gen * N_STATES`` (``UPFC_STATE_NAMES``), present even when the UPFC is not.
"""

import numpy as np
from numba import njit

OMEGA_BASE = 2.0 * np.pi * 60.0

DELTA, OMEGA, EQ1, ED1, EQ2, ED2, VM, XLL, XG1, XG2, Z1, Z2, Z3 = range(13)
N_STATES = 13
STATE_NAMES = ("delta", "omega", "eq1", "ed1", "eq2", "ed2", "v_meas", "x_leadlag",
               "x_gov", "gate", "z_chest", "z_reheat", "z_cross")
U_VDC, U_PM, U_QM, U_VM, U_XP, U_XQ, U_XV, U_XDC = range(8)
N_UPFC = 8
UPFC_STATE_NAMES = ("v_dc", "p_meas", "q_meas", "v7_meas", "x_p", "x_q", "x_v", "x_dc")

# machine parameter columns
(G_RA, G_XD, G_XQ, G_XD1, G_XQ1, G_X2, G_TD01, G_TQ01, G_TD02, G_TQ02, G_H, G_D,
 G_TR, G_TC, G_TB, G_KA, G_EMAX, G_EMIN, G_R, G_T1, G_T3, G_K2, G_K3, G_K4, G_T4, G_T5,
 G_T6, G_VREF, G_PREF, G_BASE, G_ASAT, G_BSAT, G_PSIT1, G_XL) = range(34)
N_GPAR = 34

# UPFC parameters
(P_PRESENT, P_SERIES_ON, P_SHUNT_ON, P_XSE, P_XSH, P_KSE, P_KSH, P_HDC, P_GLOSS, P_PREF,
 P_QREF, P_VREF, P_VDCREF, P_KPP, P_KIP, P_KPQ, P_KIQ, P_KPV, P_KIV, P_KPDC, P_KIDC,
 P_VD0, P_VQ0, P_MSH0, P_DSH0, P_MSE_MAX, P_MSH_MAX, P_MSE_MIN, P_TM, P_U_LIMIT) = range(30)
N_UPAR = 30

# rows of the network solution the kernel reads (indices into the bus vector)
R_BUS7, R_SERIES_OUT, R_BUS8, R_MID = range(4)
"""bus 7, the series converter's line-side node (bus 7 itself without UPFC), bus 8, centre
of circuit 7-8b; their branch data are in ``bpar``."""
B_YA, B_BA, B_YB, B_BB = range(4)
"""series admittance and total charging of circuit a (series node - 8) and of the first half
of circuit b (7 - centre)."""

# algebraic outputs of one evaluation (``alg``)
(A_P78, A_Q78, A_PLINE, A_QLINE, A_V7, A_MSE, A_DSE, A_MSH, A_DSH, A_PSE, A_PSH,
 A_U) = range(12)
N_ALG = 12
ALG_NAMES = ("p78", "q78", "p_line", "q_line", "v7", "m_se", "delta_se", "m_sh", "delta_sh",
             "p_se", "p_sh", "u")


@njit(cache=True, nogil=True)
def _clip(value, lo, hi):
    return min(max(value, lo), hi)


@njit(cache=True, nogil=True)
def saturation(p: np.ndarray, v: complex, i_mach: complex) -> float:
    """Extra field excitation psi_I = A_sat exp(B_sat (psi_at - psi_T1)) on the d axis.

    psi_at is the air-gap voltage behind the leakage reactance x_l (Kundur 1994, 3.8). The
    exponential is used for every psi_at (no knee at psi_T1), so f stays smooth; A_sat = 0
    switches saturation off.
    """
    if p[G_ASAT] == 0.0:
        return 0.0
    psi_at = abs(v + complex(p[G_RA], p[G_XL]) * i_mach)
    return p[G_ASAT] * np.exp(p[G_BSAT] * (psi_at - p[G_PSIT1]))


@njit(cache=True, nogil=True)
def converter_settings(x: np.ndarray, upar: np.ndarray, u: float, out: np.ndarray) -> None:
    """The PI laws of Fig. 2: out = (m_se, delta_se, m_sh, delta_sh, m_se of the PI alone).

    Series: quadrature injection v_q from the line-power error, in-phase v_d from the
    reactive error, m_se = |v_d + j v_q| / (k_se v_dc) plus the add-on u (itself within
    +-u_limit), within [m_se_min, m_se_max]. Shunt: m_sh from the |V7| error, delta_sh from
    the v_dc error.
    With a converter's loops off its injection stays at its initial value.
    """
    base = x.shape[0] - N_UPFC
    v_dc = max(x[base + U_VDC], 1e-3)
    series_on = upar[P_SERIES_ON]
    v_q = upar[P_VQ0] + series_on * (upar[P_KPP] * (upar[P_PREF] - x[base + U_PM])
                                     + x[base + U_XP])
    v_d = upar[P_VD0] + series_on * (upar[P_KPQ] * (upar[P_QREF] - x[base + U_QM])
                                     + x[base + U_XQ])
    m_pi = abs(complex(v_d, v_q)) / (upar[P_KSE] * v_dc)
    addon = _clip(u, -upar[P_U_LIMIT], upar[P_U_LIMIT])
    out[0] = _clip(m_pi + addon, upar[P_MSE_MIN], upar[P_MSE_MAX])
    out[1] = np.arctan2(v_q, v_d)
    out[4] = m_pi
    shunt_on = upar[P_SHUNT_ON]
    m_sh = upar[P_MSH0] + shunt_on * (upar[P_KPV] * (upar[P_VREF] - x[base + U_VM])
                                      + x[base + U_XV])
    out[2] = _clip(m_sh, 0.0, upar[P_MSH_MAX])
    out[3] = upar[P_DSH0] - shunt_on * (upar[P_KPDC] * (upar[P_VDCREF] - v_dc)
                                        + x[base + U_XDC])


@njit(cache=True, nogil=True)
def _add_upfc(x, gpar, upar, Zc, rows, setting, v_bus):
    """Add the converters' response to v_bus (which holds every other injection's)."""
    n_gen = gpar.shape[0]
    base = x.shape[0] - N_UPFC
    v_dc = x[base + U_VDC]
    rho_se = setting[0] * upar[P_KSE] * v_dc * np.exp(1j * setting[1])
    rho_sh = setting[2] * upar[P_KSH] * v_dc * np.exp(1j * setting[3])
    c_sh = n_gen  # column: unit injection at bus 7
    c_se = n_gen + 1  # column: unit injection at the series node
    r7 = rows[R_BUS7]
    # per unit of V7/|V7|: the bus-vector response to each converter
    g_se = rho_se / complex(0.0, upar[P_XSE])
    g_sh = rho_sh / complex(0.0, upar[P_XSH])
    w = Zc[r7, c_sh] * g_sh + (Zc[r7, c_se] - Zc[r7, c_sh]) * g_se
    a = v_bus[r7]
    mag = w.real + np.sqrt(max(abs(a) ** 2 - w.imag ** 2, 0.0))
    if not mag > 1e-6:
        mag = 1e-6
    unit = a / (mag - w)  # V7 / |V7|
    for i in range(v_bus.shape[0]):
        v_bus[i] += (Zc[i, c_sh] * g_sh + (Zc[i, c_se] - Zc[i, c_sh]) * g_se) * unit
    return rho_se * unit


@njit(cache=True, nogil=True)
def solve_network(x: np.ndarray, gpar: np.ndarray, upar: np.ndarray, Zc: np.ndarray,
                  rows: np.ndarray, lpar: np.ndarray, setting: np.ndarray, cwork: np.ndarray,
                  v_bus: np.ndarray) -> complex:
    """Bus voltages for the present state and converter settings; returns the series voltage.

    V = Zc I with I the machines' Norton currents, the shunt converter's V_sh / (j x_sh) at bus
    7, the series converter's -+ V_se / (j x_se) at bus 7 and its line node, and the
    constant-current part of the loads. Both converter voltages are rho V7 / |V7| (rho fixed
    by m, delta, v_dc), so V7 = A + w V7 / |V7| with A from every other injection and w the sum
    of rho times the Z couplings: |V7| = Re w + sqrt(|A|^2 - (Im w)^2), V7 = A |V7| / (|V7| - w),
    exact. Constant-current loads (I = i0 V/|V| drawn at their buses; ``lpar`` rows
    [bus row, Zc column, i0]) make A depend on the load-bus angles: a fixed-point iteration
    on those angles, started from the machines-only solution, converges to 1e-14.
    ``cwork`` (complex) holds E'' of each machine first (read by ``evaluate``), then scratch.
    """
    n_gen = gpar.shape[0]
    n_bus = v_bus.shape[0]
    n_loads = lpar.shape[0]
    for i in range(n_bus):
        v_bus[i] = 0.0
    for k in range(n_gen):
        o = k * N_STATES
        e = complex(x[o + ED2], x[o + EQ2]) * np.exp(1j * (x[o + DELTA] - 0.5 * np.pi))
        cwork[k] = e
        i_norton = e * gpar[k, G_BASE] / complex(gpar[k, G_RA], gpar[k, G_X2])
        for i in range(n_bus):
            v_bus[i] += Zc[i, k] * i_norton
    present = upar[P_PRESENT] != 0.0
    if n_loads == 0:
        return _add_upfc(x, gpar, upar, Zc, rows, setting, v_bus) if present else 0.0
    v_machines = cwork[n_gen : n_gen + n_bus]
    units = cwork[n_gen + n_bus : n_gen + n_bus + n_loads]
    for i in range(n_bus):
        v_machines[i] = v_bus[i]
    for k in range(n_loads):
        v = v_bus[int(lpar[k, 0])]
        units[k] = v / abs(v)
    v_se = 0.0j
    for _ in range(100):
        for i in range(n_bus):
            v_bus[i] = v_machines[i]
        for k in range(n_loads):
            col = int(lpar[k, 1])
            draw = -lpar[k, 2] * units[k]
            for i in range(n_bus):
                v_bus[i] += Zc[i, col] * draw
        if present:
            v_se = _add_upfc(x, gpar, upar, Zc, rows, setting, v_bus)
        change = 0.0
        for k in range(n_loads):
            v = v_bus[int(lpar[k, 0])]
            new = v / abs(v)
            change = max(change, abs(new - units[k]))
            units[k] = new
        if change < 1e-14:
            break
    return v_se


@njit(cache=True, nogil=True)
def evaluate(x: np.ndarray, gpar: np.ndarray, upar: np.ndarray, Zc: np.ndarray,
             rows: np.ndarray, bpar: np.ndarray, lpar: np.ndarray, u: float, dx: np.ndarray,
             cwork: np.ndarray, v_bus: np.ndarray, setting: np.ndarray,
             alg: np.ndarray) -> None:
    """dx = f(x, u) with the network solved; ``alg`` receives the outputs named in ALG_NAMES.

    ``rows`` = [bus 7, series node, bus 8, centre of 7-8b, generator buses...] as indices into
    the bus vector; ``setting`` is a 5-float scratch for the converter settings.
    """
    converter_settings(x, upar, u, setting)
    v_se = solve_network(x, gpar, upar, Zc, rows, lpar, setting, cwork, v_bus)
    n_gen = gpar.shape[0]
    for k in range(n_gen):
        o = k * N_STATES
        p = gpar[k]
        v = v_bus[rows[4 + k]]
        i_mach = (cwork[k] - v) / complex(p[G_RA], p[G_X2])
        i_dq = i_mach * np.exp(-1j * (x[o + DELTA] - 0.5 * np.pi))
        i_d = i_dq.real
        i_q = i_dq.imag
        te = x[o + ED2] * i_d + x[o + EQ2] * i_q
        err = p[G_VREF] - x[o + VM]
        lead_lag = x[o + XLL] + p[G_TC] / p[G_TB] * (err - x[o + XLL])
        efd = _clip(p[G_KA] * lead_lag, p[G_EMIN], p[G_EMAX])
        dx[o + VM] = (abs(v) - x[o + VM]) / p[G_TR]
        dx[o + XLL] = (err - x[o + XLL]) / p[G_TB]
        dx[o + DELTA] = OMEGA_BASE * (x[o + OMEGA] - 1.0)
        tm = x[o + Z1] * p[G_K2] + x[o + Z2] * p[G_K3] + x[o + Z3] * p[G_K4]
        dx[o + OMEGA] = (tm - te - p[G_D] * (x[o + OMEGA] - 1.0)) / (2.0 * p[G_H])
        dx[o + EQ1] = (efd - x[o + EQ1] - (p[G_XD] - p[G_XD1]) * i_d
                       - saturation(p, v, i_mach)) / p[G_TD01]
        dx[o + ED1] = (-x[o + ED1] + (p[G_XQ] - p[G_XQ1]) * i_q) / p[G_TQ01]
        dx[o + EQ2] = (x[o + EQ1] - x[o + EQ2] - (p[G_XD1] - p[G_X2]) * i_d) / p[G_TD02]
        dx[o + ED2] = (x[o + ED1] - x[o + ED2] + (p[G_XQ1] - p[G_X2]) * i_q) / p[G_TQ02]
        demand = p[G_PREF] - (x[o + OMEGA] - 1.0) / p[G_R]
        dx[o + XG1] = (demand - x[o + XG1]) / p[G_T1]
        dx[o + XG2] = (x[o + XG1] - x[o + XG2]) / p[G_T3]
        dx[o + Z1] = (x[o + XG2] - x[o + Z1]) / p[G_T4]
        dx[o + Z2] = (x[o + Z1] - x[o + Z2]) / p[G_T5]
        dx[o + Z3] = (x[o + Z2] - x[o + Z3]) / p[G_T6]
    # the tie flow out of bus 7: circuit a (through the series converter) plus circuit b
    v7 = v_bus[rows[R_BUS7]]
    v_out = v_bus[rows[R_SERIES_OUT]]
    i_line = (bpar[B_YA] + 0.5j * bpar[B_BA].real) * v_out - bpar[B_YA] * v_bus[rows[R_BUS8]]
    i_b = (bpar[B_YB] + 0.5j * bpar[B_BB].real) * v7 - bpar[B_YB] * v_bus[rows[R_MID]]
    s_line = v_out * np.conj(i_line)
    s78 = v7 * np.conj(i_line + i_b)
    base = x.shape[0] - N_UPFC
    p_se = 0.0
    p_sh = 0.0
    if upar[P_PRESENT] != 0.0:
        v_dc = x[base + U_VDC]
        v_sh = setting[2] * upar[P_KSH] * v_dc * np.exp(1j * setting[3]) * (v7 / abs(v7))
        i_sh = (v7 - v_sh) / complex(0.0, upar[P_XSH])
        p_se = (v_se * np.conj(i_line)).real
        p_sh = (v_sh * np.conj(i_sh)).real
        t_m = upar[P_TM]
        dx[base + U_VDC] = (p_sh - p_se - upar[P_GLOSS] * v_dc * v_dc) / (
            2.0 * upar[P_HDC] * max(v_dc, 1e-3))
        dx[base + U_PM] = (s_line.real - x[base + U_PM]) / t_m
        dx[base + U_QM] = (s_line.imag - x[base + U_QM]) / t_m
        dx[base + U_VM] = (abs(v7) - x[base + U_VM]) / t_m
        dx[base + U_XP] = upar[P_SERIES_ON] * upar[P_KIP] * (upar[P_PREF] - x[base + U_PM])
        dx[base + U_XQ] = upar[P_SERIES_ON] * upar[P_KIQ] * (upar[P_QREF] - x[base + U_QM])
        # anti-windup: at a modulation limit, stop integrating in the direction that presses it
        v_q = upar[P_VQ0] + x[base + U_XP]
        v_d = upar[P_VD0] + x[base + U_XQ]
        growing = v_d * dx[base + U_XQ] + v_q * dx[base + U_XP] > 0.0
        if (setting[4] >= upar[P_MSE_MAX] and growing) or (
                setting[4] <= upar[P_MSE_MIN] and not growing):
            dx[base + U_XP] = 0.0
            dx[base + U_XQ] = 0.0
        dx[base + U_XV] = upar[P_SHUNT_ON] * upar[P_KIV] * (upar[P_VREF] - x[base + U_VM])
        dx[base + U_XDC] = upar[P_SHUNT_ON] * upar[P_KIDC] * (upar[P_VDCREF] - v_dc)
    else:
        for i in range(N_UPFC):
            dx[base + i] = 0.0
    alg[A_P78] = s78.real
    alg[A_Q78] = s78.imag
    alg[A_PLINE] = s_line.real
    alg[A_QLINE] = s_line.imag
    alg[A_V7] = abs(v7)
    alg[A_MSE] = setting[0]
    alg[A_DSE] = setting[1]
    alg[A_MSH] = setting[2]
    alg[A_DSH] = setting[3]
    alg[A_PSE] = p_se
    alg[A_PSH] = p_sh
    # the add-on input that the modulation limits let through
    alg[A_U] = setting[0] - _clip(setting[4], upar[P_MSE_MIN], upar[P_MSE_MAX])


@njit(cache=True, nogil=True)
def rk4_step(x: np.ndarray, dt: float, gpar: np.ndarray, upar: np.ndarray, Zc: np.ndarray,
             rows: np.ndarray, bpar: np.ndarray, lpar: np.ndarray, u: float, work: np.ndarray,
             cwork: np.ndarray, v_bus: np.ndarray, setting: np.ndarray, alg: np.ndarray,
             alg_start: np.ndarray) -> None:
    """Advance x by dt (classical RK4, network solved at every stage) under input u.

    ``alg_start`` receives the algebraic outputs at the step's start state: the measurement
    at the step's start time. ``work`` is (5, n_states).
    """
    n = x.shape[0]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    evaluate(x, gpar, upar, Zc, rows, bpar, lpar, u, k1, cwork, v_bus, setting, alg)
    for i in range(alg.shape[0]):
        alg_start[i] = alg[i]
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    evaluate(xs, gpar, upar, Zc, rows, bpar, lpar, u, k2, cwork, v_bus, setting, alg)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    evaluate(xs, gpar, upar, Zc, rows, bpar, lpar, u, k3, cwork, v_bus, setting, alg)
    for i in range(n):
        xs[i] = x[i] + dt * k3[i]
    evaluate(xs, gpar, upar, Zc, rows, bpar, lpar, u, k4, cwork, v_bus, setting, alg)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, nogil=True)
def rk4_run(n: int, x: np.ndarray, dt: float, gpar: np.ndarray, upar: np.ndarray,
            Zc: np.ndarray, rows: np.ndarray, bpar: np.ndarray, lpar: np.ndarray, u: float,
            work: np.ndarray, cwork: np.ndarray, v_bus: np.ndarray, setting: np.ndarray,
            alg: np.ndarray, alg_start: np.ndarray, out: np.ndarray, at: int,
            angle_rows: np.ndarray) -> None:
    """``n`` calls of ``rk4_step`` in one (a batch driver's stretch without events or ambient
    updates), recording each step's start-of-step P78 and add-on input and the rotor angle
    of ``angle_rows[0]`` less that of ``angle_rows[1]`` at its end into out[at + k]."""
    for k in range(n):
        rk4_step(x, dt, gpar, upar, Zc, rows, bpar, lpar, u, work, cwork, v_bus, setting,
                 alg, alg_start)
        out[at + k, 0] = alg_start[A_P78]
        out[at + k, 1] = alg_start[A_U]
        out[at + k, 2] = x[angle_rows[0]] - x[angle_rows[1]]

"""The two-area plant's equations and its RK4 step, as numba kernels over the state vector
and parameter records (the dataclasses below, by name).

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
The states and outputs are indexed vectors (RK4 does arithmetic on them); the parameters are
records read by name (``MachineParams``, ``UpfcParams``, ``TieParams``, ``LoadParams``).
"""

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit

from bridge.records import Record, record_dtype

OMEGA_BASE = 2.0 * np.pi * 60.0

DELTA, OMEGA, EQ1, ED1, EQ2, ED2, VM, XLL, XG1, XG2, Z1, Z2, Z3 = range(13)
N_STATES = 13
STATE_NAMES = ("delta", "omega", "eq1", "ed1", "eq2", "ed2", "v_meas", "x_leadlag",
               "x_gov", "gate", "z_chest", "z_reheat", "z_cross")
U_VDC, U_PM, U_QM, U_VM, U_XP, U_XQ, U_XV, U_XDC = range(8)
N_UPFC = 8
UPFC_STATE_NAMES = ("v_dc", "p_meas", "q_meas", "v7_meas", "x_p", "x_q", "x_v", "x_dc")

# algebraic outputs of one evaluation (``alg``)
(A_P78, A_Q78, A_PLINE, A_QLINE, A_V7, A_MSE, A_DSE, A_MSH, A_DSH, A_PSE, A_PSH,
 A_U) = range(12)
N_ALG = 12
ALG_NAMES = ("p78", "q78", "p_line", "q_line", "v7", "m_se", "delta_se", "m_sh", "delta_sh",
             "p_se", "p_sh", "u")


@dataclass(frozen=True)
class MachineParams:
    """One machine with its exciter, governor and turbine, as the kernel reads it: per unit
    on the machine's base, times in s. ``MACHINE_PARAMS`` is its record (one per machine)."""

    row: int
    """Its terminal bus in the bus vector."""
    base: float
    """Machine base over the network base (the stator's Norton admittance is base / (ra + j x2))."""
    ra: float
    xd: float
    xq: float
    xd1: float
    xq1: float
    x2: float
    """x''d = x''q."""
    td01: float
    tq01: float
    td02: float
    tq02: float
    h: float
    """Inertia constant (s)."""
    d: float
    """Damping (pu torque per pu speed)."""
    tr: float
    tc: float
    tb: float
    ka: float
    efd_max: float
    efd_min: float
    vref: float
    """Exciter set point, the one that holds the operating point."""
    droop: float
    t1: float
    t3: float
    k2: float
    k3: float
    k4: float
    t4: float
    t5: float
    t6: float
    pref: float
    """Governor set point (the machine's power at the operating point)."""
    a_sat: float
    """0 switches saturation off."""
    b_sat: float
    psi_t1: float
    xl: float


@dataclass(frozen=True)
class UpfcParams:
    """The UPFC and its Fig. 2 controls as the kernel reads them (pu on 100 MVA, v_dc on its
    base); ``UPFC_PARAMS`` is its record. Without a UPFC every loop, reference and limit is 0
    but k_se stays non-zero (the series law is still evaluated)."""

    present: bool
    series_on: bool
    """The series PI loops act (a 0/1 factor on their output and integrators)."""
    voltage_on: bool
    """The shunt converter's |V7| loop acts (0: m_sh held at its operating point); its DC-link
    loop always does (the capacitor must be fed)."""
    x_se: float
    x_sh: float
    k_se: float
    k_sh: float
    h_dc: float
    g_loss: float
    t_meas: float
    p_ref: float
    q_ref: float
    v_ref: float
    v_dc_ref: float
    kp_p: float
    ki_p: float
    kp_q: float
    ki_q: float
    kp_v: float
    ki_v: float
    kp_dc: float
    ki_dc: float
    v_d0: float
    v_q0: float
    m_sh0: float
    delta_sh0: float
    """The converters' injections at the operating point (held with their loops off)."""
    m_se_min: float
    m_se_max: float
    m_sh_max: float
    u_limit: float
    """|u| the add-on may apply."""


@dataclass(frozen=True)
class TieParams:
    """Where the kernel reads the network solution and the tie data that turn it into the
    7-8 flows; one record per topology (an open circuit's admittance and charging are 0)."""

    bus7: int
    series_out: int
    """The series converter's line-side node (bus 7 itself without UPFC)."""
    bus8: int
    mid: int
    """The centre of circuit 7-8b."""
    y_a: complex
    b_a: float
    """Series admittance and total charging of circuit a (series node - 8)."""
    y_b: complex
    b_b: float
    """Series admittance and total charging of the first half of circuit b (7 - centre)."""


@dataclass(frozen=True)
class LoadParams:
    """A constant-current load: I = i0 V / |V| drawn at bus vector entry ``row``, whose unit
    injection is column ``column`` of Zc."""

    row: int
    column: int
    i0: float


MACHINE_PARAMS = record_dtype(MachineParams)
UPFC_PARAMS = record_dtype(UpfcParams)
TIE_PARAMS = record_dtype(TieParams)
LOAD_PARAMS = record_dtype(LoadParams)


def plant_params(machines: np.ndarray, upfc: np.ndarray, loads: np.ndarray) -> np.ndarray:
    """The parameters a plant keeps whatever its topology, as one length-1 record: fields
    ``machines`` (``MACHINE_PARAMS``, one per machine), ``upfc`` (``UPFC_PARAMS``) and ``loads``
    (``LOAD_PARAMS``, one per constant-current load), copied from the arrays given.

    One argument rather than three because numba types a structured array at every call
    through a dictionary (a plain one through a table): about 0.12 us per argument, which with
    four record arguments made a plant step 8 % slower (measured).
    """
    params = np.zeros(1, _plant_params_dtype(machines.shape[0], loads.shape[0]))
    params["machines"][0] = machines
    params["upfc"] = upfc
    params["loads"][0] = loads
    return params


@functools.cache
def _plant_params_dtype(n_machines: int, n_loads: int) -> np.dtype:
    """One dtype object per shape, for the reason ``bridge.records.record_dtype`` gives (a new
    one per plant made each later plant's steps microseconds slower, measured)."""
    return np.dtype([("machines", MACHINE_PARAMS, (n_machines,)), ("upfc", UPFC_PARAMS),
                     ("loads", LOAD_PARAMS, (n_loads,))], align=True)


@njit(cache=True, nogil=True)
def _clip(value, lo, hi):
    return min(max(value, lo), hi)


@njit(cache=True, nogil=True)
def saturation(m: Record, v: complex, i_mach: complex) -> float:
    """Extra field excitation psi_I = A_sat exp(B_sat (psi_at - psi_T1)) on the d axis of the
    machine of record ``m`` (``MACHINE_PARAMS``).

    psi_at is the air-gap voltage behind the leakage reactance x_l (Kundur 1994, 3.8). The
    exponential is used for every psi_at (no knee at psi_T1), so f stays smooth; A_sat = 0
    switches saturation off.
    """
    if m.a_sat == 0.0:
        return 0.0
    psi_at = abs(v + complex(m.ra, m.xl) * i_mach)
    return m.a_sat * np.exp(m.b_sat * (psi_at - m.psi_t1))


@njit(cache=True, nogil=True)
def converter_settings(x: np.ndarray, p: Record, u: float, out: np.ndarray) -> None:
    """The PI laws of Fig. 2: out = (m_se, delta_se, m_sh, delta_sh, m_se of the PI alone);
    ``p`` is the UPFC's record (``UPFC_PARAMS``).

    Series: quadrature injection v_q from the line-power error, in-phase v_d from the
    reactive error, m_se = |v_d + j v_q| / (k_se v_dc) plus the add-on u (itself within
    +-u_limit), within [m_se_min, m_se_max]. Shunt: m_sh from the |V7| error, delta_sh from
    the v_dc error.
    With a converter's loops off its injection stays at its initial value.
    """
    base = x.shape[0] - N_UPFC
    v_dc = max(x[base + U_VDC], 1e-3)
    series_on = p.series_on
    v_q = p.v_q0 + series_on * (p.kp_p * (p.p_ref - x[base + U_PM]) + x[base + U_XP])
    v_d = p.v_d0 + series_on * (p.kp_q * (p.q_ref - x[base + U_QM]) + x[base + U_XQ])
    m_pi = abs(complex(v_d, v_q)) / (p.k_se * v_dc)
    addon = _clip(u, -p.u_limit, p.u_limit)
    out[0] = _clip(m_pi + addon, p.m_se_min, p.m_se_max)
    out[1] = np.arctan2(v_q, v_d)
    out[4] = m_pi
    m_sh = p.m_sh0 + p.voltage_on * (p.kp_v * (p.v_ref - x[base + U_VM]) + x[base + U_XV])
    out[2] = _clip(m_sh, 0.0, p.m_sh_max)
    out[3] = p.delta_sh0 - (p.kp_dc * (p.v_dc_ref - v_dc) + x[base + U_XDC])


@njit(cache=True, nogil=True)
def converter_sources(x: np.ndarray, p: Record, setting: np.ndarray) -> tuple[complex, complex]:
    """(rho_se, rho_sh): each converter's voltage per unit of V/|V| at its bus (the PLL
    frame), from the settings and v_dc; the UPFC's states are the last ``N_UPFC`` of x."""
    v_dc = x[x.shape[0] - N_UPFC + U_VDC]
    return (setting[0] * p.k_se * v_dc * np.exp(1j * setting[1]),
            setting[2] * p.k_sh * v_dc * np.exp(1j * setting[3]))


@njit(cache=True, nogil=True)
def pll_unit(a: complex, w: complex) -> complex:
    """V/|V| at the converters' bus from V = a + w V/|V| (a: every other injection's
    voltage there, w: the converters' own coupling), in closed form:
    |V| = Re w + sqrt(|a|^2 - (Im w)^2), V/|V| = a / (|V| - w)."""
    mag = w.real + np.sqrt(max(abs(a) ** 2 - w.imag ** 2, 0.0))
    if not mag > 1e-6:
        mag = 1e-6
    return a / (mag - w)


@njit(cache=True, nogil=True)
def _add_upfc(x, n_gen, p, Zc, r7, setting, v_bus):
    """Add the converters' response to v_bus (which holds every other injection's)."""
    rho_se, rho_sh = converter_sources(x, p, setting)
    c_sh = n_gen  # column: unit injection at bus 7
    c_se = n_gen + 1  # column: unit injection at the series node
    # per unit of V7/|V7|: the bus-vector response to each converter
    g_se = rho_se / complex(0.0, p.x_se)
    g_sh = rho_sh / complex(0.0, p.x_sh)
    unit = pll_unit(v_bus[r7], Zc[r7, c_sh] * g_sh + (Zc[r7, c_se] - Zc[r7, c_sh]) * g_se)
    for i in range(v_bus.shape[0]):
        v_bus[i] += (Zc[i, c_sh] * g_sh + (Zc[i, c_se] - Zc[i, c_sh]) * g_se) * unit
    return rho_se * unit


@njit(cache=True, nogil=True)
def solve_network(x: np.ndarray, machines: np.ndarray, p: Record, Zc: np.ndarray, r7: int,
                  loads: np.ndarray, setting: np.ndarray, cwork: np.ndarray,
                  v_bus: np.ndarray) -> complex:
    """Bus voltages for the present state and converter settings; returns the series voltage.

    V = Zc I with I the machines' Norton currents, the shunt converter's V_sh / (j x_sh) at bus
    7 (bus vector entry ``r7``), the series converter's -+ V_se / (j x_se) at bus 7 and its
    line node, and the constant-current part of the loads. Both converter voltages are
    rho V7 / |V7| (rho fixed by m, delta, v_dc), so V7 = A + w V7 / |V7| with A from every
    other injection and w the sum of rho times the Z couplings:
    |V7| = Re w + sqrt(|A|^2 - (Im w)^2), V7 = A |V7| / (|V7| - w), exact. Constant-current
    loads (``loads``, ``LOAD_PARAMS`` records) make A depend on the load-bus angles: a
    fixed-point iteration on those angles, started from the machines-only solution, converges
    to 1e-14. ``p`` is the UPFC's record.
    ``cwork`` (complex) holds E'' of each machine first (read by ``evaluate``), then scratch.
    """
    n_gen = machines.shape[0]
    n_bus = v_bus.shape[0]
    n_loads = loads.shape[0]
    for i in range(n_bus):
        v_bus[i] = 0.0
    for k in range(n_gen):
        o = k * N_STATES
        m = machines[k]
        e = complex(x[o + ED2], x[o + EQ2]) * np.exp(1j * (x[o + DELTA] - 0.5 * np.pi))
        cwork[k] = e
        i_norton = e * m.base / complex(m.ra, m.x2)
        for i in range(n_bus):
            v_bus[i] += Zc[i, k] * i_norton
    present = p.present
    if n_loads == 0:
        return _add_upfc(x, n_gen, p, Zc, r7, setting, v_bus) if present else 0.0
    v_machines = cwork[n_gen : n_gen + n_bus]
    units = cwork[n_gen + n_bus : n_gen + n_bus + n_loads]
    for i in range(n_bus):
        v_machines[i] = v_bus[i]
    for k in range(n_loads):
        v = v_bus[loads[k].row]
        units[k] = v / abs(v)
    v_se = 0.0j
    for _ in range(100):
        for i in range(n_bus):
            v_bus[i] = v_machines[i]
        for k in range(n_loads):
            load = loads[k]
            col = load.column
            draw = -load.i0 * units[k]
            for i in range(n_bus):
                v_bus[i] += Zc[i, col] * draw
        if present:
            v_se = _add_upfc(x, n_gen, p, Zc, r7, setting, v_bus)
        change = 0.0
        for k in range(n_loads):
            v = v_bus[loads[k].row]
            new = v / abs(v)
            change = max(change, abs(new - units[k]))
            units[k] = new
        if change < 1e-14:
            break
    return v_se


@njit(cache=True, nogil=True)
def upfc_derivatives(x: np.ndarray, p: Record, setting: np.ndarray, v7: complex,
                     v_se: complex, i_line: complex, s_line: complex, dx: np.ndarray
                     ) -> tuple[float, float]:
    """The UPFC's state derivatives into dx (its last ``N_UPFC`` entries), from the bus
    voltage v7 at the converters, the series voltage v_se, the line current i_line and power
    s_line at the series node; returns the converters' real powers (p_se, p_sh). The DC
    link's energy balance, the measurement lags and the Fig. 2 PI integrators (with
    anti-windup at the series modulation's limits)."""
    base = x.shape[0] - N_UPFC
    v_dc = x[base + U_VDC]
    v_sh = setting[2] * p.k_sh * v_dc * np.exp(1j * setting[3]) * (v7 / abs(v7))
    i_sh = (v7 - v_sh) / complex(0.0, p.x_sh)
    p_se = (v_se * np.conj(i_line)).real
    p_sh = (v_sh * np.conj(i_sh)).real
    t_m = p.t_meas
    dx[base + U_VDC] = (p_sh - p_se - p.g_loss * v_dc * v_dc) / (
        2.0 * p.h_dc * max(v_dc, 1e-3))
    dx[base + U_PM] = (s_line.real - x[base + U_PM]) / t_m
    dx[base + U_QM] = (s_line.imag - x[base + U_QM]) / t_m
    dx[base + U_VM] = (abs(v7) - x[base + U_VM]) / t_m
    dx[base + U_XP] = p.series_on * p.ki_p * (p.p_ref - x[base + U_PM])
    dx[base + U_XQ] = p.series_on * p.ki_q * (p.q_ref - x[base + U_QM])
    # anti-windup: at a modulation limit, stop integrating in the direction that presses it
    v_q = p.v_q0 + x[base + U_XP]
    v_d = p.v_d0 + x[base + U_XQ]
    growing = v_d * dx[base + U_XQ] + v_q * dx[base + U_XP] > 0.0
    if (setting[4] >= p.m_se_max and growing) or (
            setting[4] <= p.m_se_min and not growing):
        dx[base + U_XP] = 0.0
        dx[base + U_XQ] = 0.0
    dx[base + U_XV] = p.voltage_on * p.ki_v * (p.v_ref - x[base + U_VM])
    dx[base + U_XDC] = p.ki_dc * (p.v_dc_ref - v_dc)
    return p_se, p_sh


@njit(cache=True, nogil=True)
def converter_outputs(p: Record, setting: np.ndarray, s_line: complex, v7: complex,
                      p_se: float, p_sh: float, alg: np.ndarray) -> None:
    """The UPFC's outputs named in ALG_NAMES from the line's power to the converters'
    settings (all but P78 and Q78, which the plant's tie defines)."""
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
    alg[A_U] = setting[0] - _clip(setting[4], p.m_se_min, p.m_se_max)


@njit(cache=True, nogil=True)
def evaluate(x: np.ndarray, params: np.ndarray, Zc: np.ndarray, tie: np.ndarray, u: float,
             dx: np.ndarray, cwork: np.ndarray, v_bus: np.ndarray, setting: np.ndarray,
             alg: np.ndarray) -> None:
    """dx = f(x, u) with the network solved; ``alg`` receives the outputs named in ALG_NAMES.

    ``params`` is the plant's ``plant_params`` and ``tie`` the topology's ``TIE_PARAMS``, both
    of length 1 (numba passes an array faster than a record); ``setting`` is a 5-float
    scratch for the converter settings.
    """
    machines = params[0].machines
    loads = params[0].loads
    p = params[0].upfc
    t = tie[0]
    converter_settings(x, p, u, setting)
    v_se = solve_network(x, machines, p, Zc, t.bus7, loads, setting, cwork, v_bus)
    n_gen = machines.shape[0]
    for k in range(n_gen):
        o = k * N_STATES
        m = machines[k]
        v = v_bus[m.row]
        i_mach = (cwork[k] - v) / complex(m.ra, m.x2)
        i_dq = i_mach * np.exp(-1j * (x[o + DELTA] - 0.5 * np.pi))
        i_d = i_dq.real
        i_q = i_dq.imag
        te = x[o + ED2] * i_d + x[o + EQ2] * i_q
        err = m.vref - x[o + VM]
        lead_lag = x[o + XLL] + m.tc / m.tb * (err - x[o + XLL])
        efd = _clip(m.ka * lead_lag, m.efd_min, m.efd_max)
        dx[o + VM] = (abs(v) - x[o + VM]) / m.tr
        dx[o + XLL] = (err - x[o + XLL]) / m.tb
        dx[o + DELTA] = OMEGA_BASE * (x[o + OMEGA] - 1.0)
        tm = x[o + Z1] * m.k2 + x[o + Z2] * m.k3 + x[o + Z3] * m.k4
        dx[o + OMEGA] = (tm - te - m.d * (x[o + OMEGA] - 1.0)) / (2.0 * m.h)
        dx[o + EQ1] = (efd - x[o + EQ1] - (m.xd - m.xd1) * i_d
                       - saturation(m, v, i_mach)) / m.td01
        dx[o + ED1] = (-x[o + ED1] + (m.xq - m.xq1) * i_q) / m.tq01
        dx[o + EQ2] = (x[o + EQ1] - x[o + EQ2] - (m.xd1 - m.x2) * i_d) / m.td02
        dx[o + ED2] = (x[o + ED1] - x[o + ED2] + (m.xq1 - m.x2) * i_q) / m.tq02
        demand = m.pref - (x[o + OMEGA] - 1.0) / m.droop
        dx[o + XG1] = (demand - x[o + XG1]) / m.t1
        dx[o + XG2] = (x[o + XG1] - x[o + XG2]) / m.t3
        dx[o + Z1] = (x[o + XG2] - x[o + Z1]) / m.t4
        dx[o + Z2] = (x[o + Z1] - x[o + Z2]) / m.t5
        dx[o + Z3] = (x[o + Z2] - x[o + Z3]) / m.t6
    # the tie flow out of bus 7: circuit a (through the series converter) plus circuit b
    v7 = v_bus[t.bus7]
    v_out = v_bus[t.series_out]
    i_line = (t.y_a + 0.5j * t.b_a) * v_out - t.y_a * v_bus[t.bus8]
    i_b = (t.y_b + 0.5j * t.b_b) * v7 - t.y_b * v_bus[t.mid]
    s_line = v_out * np.conj(i_line)
    s78 = v7 * np.conj(i_line + i_b)
    p_se = 0.0
    p_sh = 0.0
    if p.present:
        p_se, p_sh = upfc_derivatives(x, p, setting, v7, v_se, i_line, s_line, dx)
    else:
        base = x.shape[0] - N_UPFC
        for i in range(N_UPFC):
            dx[base + i] = 0.0
    alg[A_P78] = s78.real
    alg[A_Q78] = s78.imag
    converter_outputs(p, setting, s_line, v7, p_se, p_sh, alg)


@njit(cache=True, nogil=True)
def rk4_step(x: np.ndarray, dt: float, params: np.ndarray, Zc: np.ndarray, tie: np.ndarray,
             u: float, work: np.ndarray, cwork: np.ndarray, v_bus: np.ndarray,
             setting: np.ndarray, alg: np.ndarray, alg_start: np.ndarray) -> None:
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
    evaluate(x, params, Zc, tie, u, k1, cwork, v_bus, setting, alg)
    for i in range(alg.shape[0]):
        alg_start[i] = alg[i]
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    evaluate(xs, params, Zc, tie, u, k2, cwork, v_bus, setting, alg)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    evaluate(xs, params, Zc, tie, u, k3, cwork, v_bus, setting, alg)
    for i in range(n):
        xs[i] = x[i] + dt * k3[i]
    evaluate(xs, params, Zc, tie, u, k4, cwork, v_bus, setting, alg)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


REC_ALG, REC_STATE, REC_STATE_DIFF, REC_START_TIME = range(4)
"""What a recorded column holds (a row of a recording's columns: kind, i, j): ``alg_start[i]``
(an algebraic output at the step's start), ``x[i]`` or ``x[i] - x[j]`` at its end, the step's
start time as its end time less dt."""


@njit(cache=True, nogil=True)
def record_step(columns: np.ndarray, alg_start: np.ndarray, x: np.ndarray, t_end: float,
                dt: float, out: np.ndarray, row: int) -> None:
    """One step's recording into out[row, :len(columns)] (``columns``: (kind, i, j) rows)."""
    for c in range(columns.shape[0]):
        kind = columns[c, 0]
        if kind == REC_ALG:
            out[row, c] = alg_start[columns[c, 1]]
        elif kind == REC_STATE:
            out[row, c] = x[columns[c, 1]]
        elif kind == REC_STATE_DIFF:
            out[row, c] = x[columns[c, 1]] - x[columns[c, 2]]
        else:
            out[row, c] = t_end - dt


@njit(cache=True, nogil=True)
def rk4_run(n: int, x: np.ndarray, dt: float, t: float, params: np.ndarray, Zc: np.ndarray,
            tie: np.ndarray, u: float, work: np.ndarray, cwork: np.ndarray, v_bus: np.ndarray,
            setting: np.ndarray, alg: np.ndarray, alg_start: np.ndarray, out: np.ndarray,
            at: int, columns: np.ndarray) -> float:
    """``n`` calls of ``rk4_step`` from time ``t`` in one (a batch driver's stretch without
    events or ambient updates), recording each step's ``columns`` (``record_step``) into
    out[at + k]; returns the time at the end, summed step by step as the plant's clock is."""
    for k in range(n):
        rk4_step(x, dt, params, Zc, tie, u, work, cwork, v_bus, setting, alg, alg_start)
        t += dt
        record_step(columns, alg_start, x, t, dt, out, at + k)
    return t

"""Machine, exciter and governor-turbine equations, the network solution, and RK4, as kernels.

Positive-sequence phasor model. Each machine is a 6th-order subtransient d-q model (Anderson &
Fouad / Sauer & Pai two-axis with damper windings; x''d = x''q in Table III, so the stator is a
constant Norton admittance and the whole network, loads as constant impedances, is one constant
matrix per topology), an IEEE ST1A static exciter and a GE mechanical-hydraulic governor with a
tandem-compound single-reheat steam turbine (IEEE 1973 committee report, the paper's "IEEE
type 2" data K2..K4, T4..T6). Machine quantities are per unit on the machine base; the network
is per unit on 100 MVA.

State layout, ``N_STATES`` per machine, machine k at ``k * N_STATES``:
delta (rad), omega (pu), e'q, e'd, e''q, e''d, exciter filter v_m, exciter lead-lag x_ll,
governor x_g1, gate x_g2, turbine steam chest z1, reheater z2, crossover z3.
"""

import numpy as np
from numba import njit

OMEGA_BASE = 2.0 * np.pi * 60.0

DELTA, OMEGA, EQ1, ED1, EQ2, ED2, VM, XLL, XG1, XG2, Z1, Z2, Z3 = range(13)
N_STATES = 13
STATE_NAMES = ("delta", "omega", "eq1", "ed1", "eq2", "ed2", "v_meas", "x_leadlag",
               "x_gov", "gate", "z_chest", "z_reheat", "z_cross")

# machine parameter columns
(G_RA, G_XD, G_XQ, G_XD1, G_XQ1, G_X2, G_TD01, G_TQ01, G_TD02, G_TQ02, G_H, G_D,
 G_TR, G_TC, G_TB, G_KA, G_EMAX, G_EMIN, G_R, G_T1, G_T3, G_K2, G_K3, G_K4, G_T4, G_T5,
 G_T6, G_VREF, G_PREF, G_BASE) = range(30)
N_GPAR = 30


@njit(cache=True, nogil=True)
def stator_currents(x: np.ndarray, gpar: np.ndarray, Zg: np.ndarray, e_sys: np.ndarray,
                    v_bus: np.ndarray) -> None:
    """Network solution: machine Norton injections -> every bus voltage (v_bus).

    ``Zg`` = Z[:, generator buses] of the augmented network (loads and machine admittances
    included), so V = Zg I_Norton. ``e_sys`` receives E'' of each machine in the network frame.
    """
    n_gen = gpar.shape[0]
    for i in range(v_bus.shape[0]):
        v_bus[i] = 0.0
    for k in range(n_gen):
        o = k * N_STATES
        rot = np.exp(1j * (x[o + DELTA] - 0.5 * np.pi))
        e = complex(x[o + ED2], x[o + EQ2]) * rot
        e_sys[k] = e
        z_sys = complex(gpar[k, G_RA], gpar[k, G_X2]) / gpar[k, G_BASE]
        i_norton = e / z_sys
        for i in range(v_bus.shape[0]):
            v_bus[i] += Zg[i, k] * i_norton


@njit(cache=True, nogil=True)
def derivatives(x: np.ndarray, gpar: np.ndarray, Zg: np.ndarray, gen_rows: np.ndarray,
                dx: np.ndarray, e_sys: np.ndarray, v_bus: np.ndarray, pe: np.ndarray) -> None:
    """dx = f(x) with the network solved for the present state; pe = air-gap power (pu mach)."""
    stator_currents(x, gpar, Zg, e_sys, v_bus)
    n_gen = gpar.shape[0]
    for k in range(n_gen):
        o = k * N_STATES
        p = gpar[k]
        v = v_bus[gen_rows[k]]
        z_sys = complex(p[G_RA], p[G_X2]) / p[G_BASE]
        i_mach = (e_sys[k] - v) / z_sys / p[G_BASE]
        back = np.exp(-1j * (x[o + DELTA] - 0.5 * np.pi))
        i_dq = i_mach * back
        i_d = i_dq.real
        i_q = i_dq.imag
        te = x[o + ED2] * i_d + x[o + EQ2] * i_q
        pe[k] = te
        v_t = abs(v)
        # exciter: ST1A, transducer lag, lead-lag TC/TB, gain KA, output limits
        err = p[G_VREF] - x[o + VM]
        lead_lag = x[o + XLL] + p[G_TC] / p[G_TB] * (err - x[o + XLL])
        efd = min(max(p[G_KA] * lead_lag, p[G_EMIN]), p[G_EMAX])
        dx[o + VM] = (v_t - x[o + VM]) / p[G_TR]
        dx[o + XLL] = (err - x[o + XLL]) / p[G_TB]
        # machine
        dx[o + DELTA] = OMEGA_BASE * (x[o + OMEGA] - 1.0)
        tm = x[o + Z1] * p[G_K2] + x[o + Z2] * p[G_K3] + x[o + Z3] * p[G_K4]
        dx[o + OMEGA] = (tm - te - p[G_D] * (x[o + OMEGA] - 1.0)) / (2.0 * p[G_H])
        dx[o + EQ1] = (efd - x[o + EQ1] - (p[G_XD] - p[G_XD1]) * i_d) / p[G_TD01]
        dx[o + ED1] = (-x[o + ED1] + (p[G_XQ] - p[G_XQ1]) * i_q) / p[G_TQ01]
        dx[o + EQ2] = (x[o + EQ1] - x[o + EQ2] - (p[G_XD1] - p[G_X2]) * i_d) / p[G_TD02]
        dx[o + ED2] = (x[o + ED1] - x[o + ED2] + (p[G_XQ1] - p[G_X2]) * i_q) / p[G_TQ02]
        # governor (two lags T1, T3 on the speed-droop signal) and tandem reheat turbine
        demand = p[G_PREF] - (x[o + OMEGA] - 1.0) / p[G_R]
        dx[o + XG1] = (demand - x[o + XG1]) / p[G_T1]
        dx[o + XG2] = (x[o + XG1] - x[o + XG2]) / p[G_T3]
        dx[o + Z1] = (x[o + XG2] - x[o + Z1]) / p[G_T4]
        dx[o + Z2] = (x[o + Z1] - x[o + Z2]) / p[G_T5]
        dx[o + Z3] = (x[o + Z2] - x[o + Z3]) / p[G_T6]


@njit(cache=True, nogil=True)
def rk4_step(x: np.ndarray, dt: float, gpar: np.ndarray, Zg: np.ndarray,
             gen_rows: np.ndarray, work: np.ndarray, e_sys: np.ndarray,
             v_bus: np.ndarray, pe: np.ndarray, v_save: np.ndarray,
             pe_save: np.ndarray) -> None:
    """Advance x by dt with classical RK4; the network is solved at every stage.

    On return ``v_bus`` and ``pe`` hold the network solution of the state *before* the step
    (the first stage's): the measurement at the step's start time, at no extra cost.
    ``work`` is (5, n_states): four stage derivatives and the stage state; ``v_save`` and
    ``pe_save`` are scratch copies of v_bus and pe.
    """
    n = x.shape[0]
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    derivatives(x, gpar, Zg, gen_rows, k1, e_sys, v_bus, pe)
    for i in range(v_bus.shape[0]):
        v_save[i] = v_bus[i]
    for i in range(pe.shape[0]):
        pe_save[i] = pe[i]
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    derivatives(xs, gpar, Zg, gen_rows, k2, e_sys, v_bus, pe)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    derivatives(xs, gpar, Zg, gen_rows, k3, e_sys, v_bus, pe)
    for i in range(n):
        xs[i] = x[i] + dt * k3[i]
    derivatives(xs, gpar, Zg, gen_rows, k4, e_sys, v_bus, pe)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(v_bus.shape[0]):
        v_bus[i] = v_save[i]
    for i in range(pe.shape[0]):
        pe[i] = pe_save[i]

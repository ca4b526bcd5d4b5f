"""Kundur's two-area system as a plant: initialised from the power flow, stepped by RK4.

The Python object builds the parameter table, the initial state and the network matrix of the
topology once; ``step`` calls one numba kernel over preallocated arrays.
"""

from dataclasses import dataclass

import numpy as np

from emulator.dynamics import (
    DELTA,
    ED1,
    ED2,
    EQ1,
    EQ2,
    G_BASE,
    G_D,
    G_EMAX,
    G_EMIN,
    G_H,
    G_K2,
    G_K3,
    G_K4,
    G_KA,
    G_PREF,
    G_R,
    G_RA,
    G_T1,
    G_T3,
    G_T4,
    G_T5,
    G_T6,
    G_TB,
    G_TC,
    G_TD01,
    G_TD02,
    G_TQ01,
    G_TQ02,
    G_TR,
    G_VREF,
    G_X2,
    G_XD,
    G_XD1,
    G_XQ,
    G_XQ1,
    N_GPAR,
    N_STATES,
    OMEGA,
    VM,
    XG1,
    XG2,
    XLL,
    Z1,
    Z2,
    Z3,
    derivatives,
    rk4_step,
)
from emulator.network import S_BASE_MVA, Network, admittance_matrix, kundur_network
from emulator.power_flow import PowerFlowResult, solve_power_flow

PAPER_INERTIA_S = {"G1": 6.5, "G2": 6.5, "G3": 6.15, "G4": 6.15}
"""Table III (the textbook has 6.175 for G3 and G4)."""


@dataclass(frozen=True)
class MachineModel:
    """Table III data for one machine, exciter, governor and turbine (machine base)."""

    s_mva: float = 900.0
    ra: float = 0.0025
    xd: float = 1.8
    xq: float = 1.7
    xd1: float = 0.3
    xq1: float = 0.55
    x2: float = 0.25
    td01: float = 8.0
    tq01: float = 0.4
    td02: float = 0.03
    tq02: float = 0.05
    damping: float = 0.0
    tr: float = 0.01
    tc: float = 1.0
    tb: float = 10.0
    ka: float = 50.0
    efd_max: float = 9.0
    efd_min: float = -9.0
    droop: float = 0.04
    t1: float = 0.1
    t3: float = 0.25
    k2: float = 0.25
    k3: float = 0.25
    k4: float = 0.5
    t4: float = 0.42
    t5: float = 4.25
    t6: float = 0.72


def load_admittances(pf: PowerFlowResult) -> dict[int, complex]:
    """Constant-impedance loads equal to the power-flow loads at the solved voltages."""
    net = pf.network
    return {bus: complex(net.load_p.get(bus, 0.0), -net.load_q.get(bus, 0.0))
            / abs(pf.bus_voltage(bus)) ** 2 for bus in set(net.load_p) | set(net.load_q)}


class TwoAreaPlant:
    """The textbook two-area system (no UPFC yet) at dt, initialised at its power flow."""

    def __init__(self, network: Network | None = None, dt: float = 1e-3,
                 machine: MachineModel | None = None,
                 inertia_s: dict[str, float] | None = None) -> None:
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be a positive time step, got {dt}")
        self.network = kundur_network() if network is None else network
        self.dt = dt
        self.machine = MachineModel() if machine is None else machine
        self.inertia_s = PAPER_INERTIA_S if inertia_s is None else inertia_s
        self.power_flow = solve_power_flow(self.network)
        self.gen_rows = np.array([self.network.index(g.bus) for g in self.network.generators])
        self.gpar, self.x0 = self._initialise()
        self.Zg = self.network_matrix(self.network)
        n = self.x0.size
        self.x = self.x0.copy()
        self.time = 0.0
        self._work = np.zeros((5, n))
        self._e_sys = np.zeros(len(self.gen_rows), dtype=complex)
        self.v_bus = np.zeros(len(self.network.buses), dtype=complex)
        self.pe = np.zeros(len(self.gen_rows))
        self._v_save = np.zeros_like(self.v_bus)
        self._pe_save = np.zeros_like(self.pe)

    def _initialise(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.machine
        gens = self.network.generators
        gpar = np.zeros((len(gens), N_GPAR))
        x0 = np.zeros(len(gens) * N_STATES)
        base = m.s_mva / S_BASE_MVA
        for k, g in enumerate(gens):
            p = gpar[k]
            p[[G_RA, G_XD, G_XQ, G_XD1, G_XQ1, G_X2]] = [m.ra, m.xd, m.xq, m.xd1, m.xq1, m.x2]
            p[[G_TD01, G_TQ01, G_TD02, G_TQ02]] = [m.td01, m.tq01, m.td02, m.tq02]
            p[[G_H, G_D, G_BASE]] = [self.inertia_s[g.name], m.damping, base]
            p[[G_TR, G_TC, G_TB, G_KA, G_EMAX, G_EMIN]] = [m.tr, m.tc, m.tb, m.ka, m.efd_max,
                                                          m.efd_min]
            p[[G_R, G_T1, G_T3, G_K2, G_K3, G_K4, G_T4, G_T5, G_T6]] = [
                m.droop, m.t1, m.t3, m.k2, m.k3, m.k4, m.t4, m.t5, m.t6]
            v = self.power_flow.bus_voltage(g.bus)
            i_mach = np.conj(self.power_flow.s_gen[g.name] / v) / base
            e_q = v + complex(m.ra, m.xq) * i_mach
            delta = float(np.angle(e_q))
            back = np.exp(-1j * (delta - 0.5 * np.pi))
            i_dq = i_mach * back
            v_dq = v * back
            i_d, i_q = i_dq.real, i_dq.imag
            ed1 = (m.xq - m.xq1) * i_q
            ed2 = ed1 + (m.xq1 - m.x2) * i_q
            eq2 = v_dq.imag + m.ra * i_q + m.x2 * i_d
            eq1 = eq2 + (m.xd1 - m.x2) * i_d
            efd = eq1 + (m.xd - m.xd1) * i_d
            te = ed2 * i_d + eq2 * i_q
            o = k * N_STATES
            x0[o + DELTA] = delta
            x0[o + OMEGA] = 1.0
            x0[[o + EQ1, o + ED1, o + EQ2, o + ED2]] = [eq1, ed1, eq2, ed2]
            x0[o + VM] = abs(v)
            x0[o + XLL] = efd / m.ka
            x0[[o + XG1, o + XG2, o + Z1, o + Z2, o + Z3]] = te
            p[G_VREF] = abs(v) + efd / m.ka
            p[G_PREF] = te
        return gpar, x0

    def network_matrix(self, network: Network) -> np.ndarray:
        """Z[:, generator buses] of a topology: loads and machine admittances included."""
        Y = admittance_matrix(network)
        for bus, y in load_admittances(self.power_flow).items():
            Y[network.index(bus), network.index(bus)] += y
        for k, row in enumerate(self.gen_rows):
            Y[row, row] += self.gpar[k, G_BASE] / complex(self.gpar[k, G_RA], self.gpar[k, G_X2])
        return np.ascontiguousarray(np.linalg.inv(Y)[:, self.gen_rows])

    def reset(self) -> None:
        self.x[:] = self.x0
        self.time = 0.0

    def step(self) -> None:
        """Advance one dt; v_bus and pe then hold the solution at the step's start."""
        rk4_step(self.x, self.dt, self.gpar, self.Zg, self.gen_rows, self._work, self._e_sys,
                 self.v_bus, self.pe, self._v_save, self._pe_save)
        self.time += self.dt

    def f(self, x: np.ndarray) -> np.ndarray:
        """The state derivative at x (for linearisation and checks)."""
        dx = np.zeros_like(x)
        derivatives(x, self.gpar, self.Zg, self.gen_rows, dx, self._e_sys.copy(),
                    self.v_bus.copy(), self.pe.copy())
        return dx

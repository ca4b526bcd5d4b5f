"""Kundur's two-area system with the UPFC as a plant: operating point, parameters, topologies.

The Python object finds the operating point (power flow with the UPFC's injections and the
dispatch that gives the condition's inter-area transfer), fills the kernel's parameter records
(``emulator.dynamics``) and the initial state, and factorises the network matrix of every
topology the scenario can reach; ``step`` is one call of the RK4 kernel over preallocated
arrays.
"""

import copy
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np

from bridge.records import make_record, make_records
from bridge.settings import PLANT_WITH_ADDON, parse_setting
from bridge.wire import WITHOUT_ADDON
from emulator import dynamics as dyn
from emulator.ambient import Ambient, AmbientSource, perturbed_network
from emulator.faults import fault_admittance, zero_sequence_impedance
from emulator.network import (
    MIDPOINT_BUS,
    S_BASE_MVA,
    SERIES_NODE,
    Network,
    NetworkDataError,
    admittance_matrix,
    kundur_network,
)
from emulator.power_flow import PowerFlowError, PowerFlowResult, solve_power_flow
from emulator.upfc import (
    SOFT_GAINS,
    UpfcModel,
    absent,
    upfc_injection,
    upfc_parameters,
    upfc_powers,
)

PAPER_INERTIA_S = {"G1": 6.5, "G2": 6.5, "G3": 6.15, "G4": 6.15}
"""Table III (the textbook has 6.175 for G3 and G4)."""

KUNDUR_LINE = "L13_8a"
"""Tie circuit 7-8a beyond the UPFC's series node (the line the series loops control)."""
LOAD_MODELS = ("impedance", "current-p")
"""impedance: constant impedance (the paper); current-p: the textbook's constant-current P
with constant-impedance Q."""
SETTINGS = (*WITHOUT_ADDON, PLANT_WITH_ADDON)
"""none: no UPFC control action (the series converter held at its initial injection, the
shunt converter's m_sh at its operating point; only its DC-link loop runs, which the
capacitor needs); pi: the Fig. 2 PI controls with Table IV's gains; pi-soft: the same loops
with this project's earlier gains (``SOFT_GAINS``); pi+st: ``pi`` plus an add-on (composed
by the driver, which feeds u)."""


TRACE = ("p78", "u", "delta_G1-delta_G3")
"""What ``TwoAreaPlant.run`` records by default: P78 and the add-on input (pu) at each step's
start, and the G1 - G3 rotor angle (rad) at its end (G1 and G3, one machine of each area:
their angle apart tells a lost synchronism)."""


def plant_setting(setting: str) -> str:
    """The plant's own setting for a run's: every add-on variant (bridge.wire.ADDON_VARIANTS)
    and every law as the add-on of pi (``pi+LAW``) is pi+st to the plant (``bridge.settings``)."""
    return parse_setting(setting).plant


@dataclass(frozen=True)
class MachineModel:
    """Table III data for each machine, exciter, governor and turbine (machine base)."""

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
    saturation: bool = False
    """The textbook's exponential d-axis saturation (Asat, Bsat, psi_T1 below, x_l = 0.2)."""
    a_sat: float = 0.015
    b_sat: float = 9.6
    psi_t1: float = 0.9
    xl: float = 0.2


@dataclass(frozen=True)
class Condition:
    """An operating condition: inter-area transfer P78 (MW, both circuits, at bus 7) and the
    length of each 7-8 circuit (km)."""

    name: str
    p78_mw: float
    tie_km: float


def p78(pf: PowerFlowResult, upfc: UpfcModel | None = None) -> float:
    """Inter-area transfer out of bus 7 over both circuits (MW)."""
    circuit_b = pf.branch_flow("L7_12b")[0].real
    if upfc is None:
        return float(pf.branch_flow("L7_8a")[0].real + circuit_b)
    i_series, _, _ = upfc_powers(pf, upfc, 7, SERIES_NODE, KUNDUR_LINE)
    return float((pf.bus_voltage(7) * np.conj(i_series)).real * S_BASE_MVA + circuit_b)


def operating_point(condition: Condition, upfc: UpfcModel) -> tuple[PowerFlowResult, float]:
    """Power flow with the UPFC, G1 = G2 dispatched so that P78 meets the condition.

    Returns the solution and the series converter's real power (pu). Secant on the area-1
    generation; the shunt converter's draw follows the series power (fixed point).
    """
    area1 = [1400.0, 1400.0 + (condition.p78_mw - 400.0)]
    p_shunt = 0.0
    results = []
    for _ in range(30):
        try:
            net = kundur_network(condition.tie_km, x_series=upfc.x_se, area1_mw=area1[-1])
            pf = solve_power_flow(net, injection=upfc_injection(net, upfc, p_shunt, 7, SERIES_NODE),
                                  injection_rows=(net.index(7), net.index(SERIES_NODE)))
        except (PowerFlowError, NetworkDataError) as exc:
            raise PowerFlowError(
                f"condition {condition.name} (P78 = {condition.p78_mw} MW over "
                f"{condition.tie_km} km): {exc}") from None
        _, _, p_se = upfc_powers(pf, upfc, 7, SERIES_NODE, KUNDUR_LINE)
        results.append(p78(pf, upfc) - condition.p78_mw)
        p_new = p_se + upfc.g_loss
        if abs(results[-1]) < 1e-3 and abs(p_new - p_shunt) < 1e-10:
            return pf, p_se
        p_shunt = p_new
        if len(results) >= 2 and results[-1] != results[-2]:
            slope = (results[-1] - results[-2]) / (area1[-1] - area1[-2])
            area1.append(area1[-1] - results[-1] / slope)
        else:
            area1.append(area1[-1] - results[-1])
    raise PowerFlowError(f"condition {condition.name}: dispatch for P78 = "
                         f"{condition.p78_mw} MW did not converge")


def load_admittances(pf: PowerFlowResult, load_model: str = "impedance") -> dict[int, complex]:
    """The impedance part of each load at the power-flow voltages (all of it by default; only
    Q with ``current-p``, whose P is a constant current, see ``load_currents``)."""
    net = pf.network
    p_share = 1.0 if load_model == "impedance" else 0.0
    return {bus: complex(p_share * net.load_p.get(bus, 0.0), -net.load_q.get(bus, 0.0))
            / abs(pf.bus_voltage(bus)) ** 2 for bus in set(net.load_p) | set(net.load_q)}


def load_currents(pf: PowerFlowResult, load_model: str) -> dict[int, float]:
    """Constant-current magnitudes i0 = P0 / |V0| of the loads' P (``current-p`` only)."""
    if load_model == "impedance":
        return {}
    net = pf.network
    return {bus: p / abs(pf.bus_voltage(bus)) for bus, p in sorted(net.load_p.items())}


class TwoAreaPlant:
    """The two-area system at dt: the textbook (``condition=None``) or a Table I condition
    with the UPFC under one of ``SETTINGS``; implements ``emulator.plant.Plant``.

    Events may overlap (a line out of service for minutes and a fault during it): the
    topology in force is every branch open at that time plus every fault shunt on.
    ``ambient`` adds seeded load fluctuations and measurement noise (``emulator.ambient``)."""

    def __init__(self, condition: Condition | None = None, setting: str = "pi",
                 dt: float = 1e-3, events: tuple = (), machine: MachineModel | None = None,
                 upfc: UpfcModel | None = None, inertia_s: dict[str, float] | None = None,
                 load_model: str = "impedance", ambient: Ambient | None = None) -> None:
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be a positive time step, got {dt}")
        if setting not in SETTINGS:
            raise ValueError(f"controller setting must be one of {SETTINGS}, got {setting!r}")
        if load_model not in LOAD_MODELS:
            raise ValueError(f"load model must be one of {LOAD_MODELS}, got {load_model!r}")
        self.load_model = load_model
        self.condition = condition
        self.setting = setting
        self.dt = dt
        self.machine = MachineModel() if machine is None else machine
        self.upfc = UpfcModel() if upfc is None else upfc
        if setting == "pi-soft":
            self.upfc = replace(self.upfc, **SOFT_GAINS)
        self.inertia_s = PAPER_INERTIA_S if inertia_s is None else inertia_s
        self.has_upfc = condition is not None
        if condition is not None:
            self.power_flow, p_se = operating_point(condition, self.upfc)
        else:
            self.power_flow, p_se = solve_power_flow(kundur_network()), 0.0
        self.network = self.power_flow.network
        net = self.network
        self.gen_rows = np.array([net.index(g.bus) for g in net.generators])
        line_a = net.branch(KUNDUR_LINE if self.has_upfc else "L7_8a")
        half_b = net.branch("L7_12b")
        self.tie_params = make_record(dyn.TIE_PARAMS, asdict(dyn.TieParams(
            bus7=net.index(7), series_out=net.index(SERIES_NODE if self.has_upfc else 7),
            bus8=net.index(8), mid=net.index(MIDPOINT_BUS), y_a=line_a.series_admittance,
            b_a=line_a.b, y_b=half_b.series_admittance, b_b=half_b.b)))
        """The intact network's; each topology has its own (``_topology``)."""
        currents = load_currents(self.power_flow, load_model)
        n_fixed = len(self.gen_rows) + 2
        loads = make_records(dyn.LOAD_PARAMS, (
            asdict(dyn.LoadParams(row=net.index(bus), column=n_fixed + k, i0=i0))
            for k, (bus, i0) in enumerate(currents.items())))
        self._ambient_setup(ambient, n_fixed + len(currents))
        machines, x_machines = self._machines()
        upfc_record, x_upfc = self._upfc(p_se)
        self.params = dyn.plant_params(machines, upfc_record, loads)
        """The kernel's parameters that no topology changes (``dynamics.plant_params``); the
        three below are views of its fields, so what is set there reaches the kernel."""
        self.machine_params = self.params["machines"][0]
        self.upfc_params = self.params["upfc"]
        self.load_params = self.params["loads"][0]
        self.x0 = np.concatenate([x_machines, x_upfc])
        self.Zc = self.network_matrix(net)
        self._base_topology = (self.Zc, self.tie_params)
        self._topologies: dict[tuple, tuple[np.ndarray, np.ndarray]] = {(): self._base_topology}
        self.events = tuple(sorted(events, key=lambda e: e.start_s))
        self._segments = self._topology_segments()
        n = self.x0.size
        self.x = self.x0.copy()
        self.time = 0.0
        self.u = 0.0
        self._work = np.zeros((5, n))
        self.v_bus = np.zeros(len(net.buses), dtype=complex)
        self._cwork = np.zeros(len(self.gen_rows) + len(net.buses) + len(self.load_params),
                               dtype=complex)
        self._setting = np.zeros(5)
        self._alg = np.zeros(dyn.N_ALG)
        self.alg = np.zeros(dyn.N_ALG)
        """Algebraic outputs (dynamics.ALG_NAMES) at the start of the last step."""
        self._zc_now = self.Zc
        self._trace = self.recording(TRACE)
        self.reset()
        self.p78_scheduled = self._p78_at_rest()
        """P78 (pu) of the operating point: the add-on regulates the tie-line flow's deviation."""

    def _ambient_setup(self, ambient: Ambient | None, first_column: int) -> None:
        """The fluctuating loads: their rows, injection columns (after every other one) and
        G0, B0 at the power-flow voltages; nothing without ``ambient``."""
        self.ambient = ambient
        self._source = None if ambient is None else AmbientSource(ambient, self.dt)
        net = self.network
        buses = () if ambient is None else ambient.buses
        for bus in buses:
            if bus not in net.load_p and bus not in net.load_q:
                raise ValueError(f"ambient bus {bus} carries no load (loads: "
                                 f"{sorted(set(net.load_p) | set(net.load_q))})")
        self._ambient_rows = np.array([net.index(b) for b in buses], dtype=np.int64)
        self._ambient_cols = np.arange(first_column, first_column + len(buses), dtype=np.int64)
        v2 = [abs(self.power_flow.bus_voltage(b)) ** 2 for b in buses]
        self._ambient_g = np.array([net.load_p.get(b, 0.0) / v for b, v in zip(buses, v2,
                                                                               strict=True)])
        self._ambient_b = np.array([net.load_q.get(b, 0.0) / v for b, v in zip(buses, v2,
                                                                               strict=True)])
        self._ambient_work = np.zeros((len(buses), 2 * len(buses) + 1), dtype=complex)
        self._deviation = np.zeros(2 * len(buses))

    def _p78_at_rest(self) -> float:
        """P78 at the initial state on the intact network without ambient deviations."""
        alg = np.zeros(dyn.N_ALG)
        dyn.evaluate(self.x0.copy(), self.params, self.Zc, self.tie_params, 0.0,
                     np.zeros_like(self.x0), self._cwork, self.v_bus.copy(), self._setting, alg)
        return float(alg[dyn.A_P78])

    def _machines(self) -> tuple[np.ndarray, np.ndarray]:
        """The machines' parameter records and initial states. Their set points vref and
        pref are what holds the operating point, so they are filled in after it."""
        m = self.machine
        gens = self.network.generators
        base = m.s_mva / S_BASE_MVA
        machines = make_records(dyn.MACHINE_PARAMS, (asdict(dyn.MachineParams(
            row=row, base=base, ra=m.ra, xd=m.xd, xq=m.xq, xd1=m.xd1, xq1=m.xq1, x2=m.x2,
            td01=m.td01, tq01=m.tq01, td02=m.td02, tq02=m.tq02, h=self.inertia_s[g.name],
            d=m.damping, tr=m.tr, tc=m.tc, tb=m.tb, ka=m.ka, efd_max=m.efd_max,
            efd_min=m.efd_min, vref=0.0, droop=m.droop, t1=m.t1, t3=m.t3, k2=m.k2, k3=m.k3,
            k4=m.k4, t4=m.t4, t5=m.t5, t6=m.t6, pref=0.0,
            a_sat=m.a_sat if m.saturation else 0.0, b_sat=m.b_sat, psi_t1=m.psi_t1, xl=m.xl))
            for g, row in zip(gens, self.gen_rows, strict=True)))
        x0 = np.zeros(len(gens) * dyn.N_STATES)
        for k, g in enumerate(gens):
            p = machines[k]
            v = self.power_flow.bus_voltage(g.bus)
            i_mach = np.conj(self.power_flow.s_gen[g.name] / v) / base
            delta = float(np.angle(v + complex(m.ra, m.xq) * i_mach))
            back = np.exp(-1j * (delta - 0.5 * np.pi))
            i_d, i_q = (i_mach * back).real, (i_mach * back).imag
            ed1 = (m.xq - m.xq1) * i_q
            ed2 = ed1 + (m.xq1 - m.x2) * i_q
            eq2 = (v * back).imag + m.ra * i_q + m.x2 * i_d
            eq1 = eq2 + (m.xd1 - m.x2) * i_d
            efd = eq1 + (m.xd - m.xd1) * i_d + dyn.saturation(p, v, i_mach)
            te = ed2 * i_d + eq2 * i_q
            o = k * dyn.N_STATES
            x0[[o + dyn.DELTA, o + dyn.OMEGA]] = [delta, 1.0]
            x0[[o + dyn.EQ1, o + dyn.ED1, o + dyn.EQ2, o + dyn.ED2]] = [eq1, ed1, eq2, ed2]
            x0[[o + dyn.VM, o + dyn.XLL]] = [abs(v), efd / m.ka]
            x0[[o + dyn.XG1, o + dyn.XG2, o + dyn.Z1, o + dyn.Z2, o + dyn.Z3]] = te
            p["vref"] = abs(v) + efd / m.ka
            p["pref"] = te
        return machines, x0

    def _upfc(self, p_se: float) -> tuple[np.ndarray, np.ndarray]:
        """The UPFC's parameter record and initial state; without a UPFC, only its hardware
        constants (``dynamics.UpfcParams``)."""
        if not self.has_upfc:
            return absent(self.upfc)
        _, s_line, _ = upfc_powers(self.power_flow, self.upfc, 7, SERIES_NODE, KUNDUR_LINE)
        return upfc_parameters(self.upfc, self.power_flow.bus_voltage(7), s_line, p_se,
                               self.setting != "none")

    def network_matrix(self, network: Network, shunts: dict[int, complex] | None = None,
                       isolated: list[int] | None = None) -> np.ndarray:
        """Z[:, injection nodes] of a topology: loads, machine and converter admittances in.

        Columns: the generators, bus 7 and the series node (the UPFC's injections), the
        constant-current load buses, then the fluctuating load buses (ambient).
        ``shunts`` are fault admittances by bus.
        """
        Y = self._augmented(network, isolated)
        for bus, y in (shunts or {}).items():
            Y[network.index(bus), network.index(bus)] += y
        out = SERIES_NODE if self.has_upfc else 7
        columns = [*self.gen_rows, network.index(7), network.index(out),
                   *(int(row) for row in self.load_params["row"]),
                   *(int(row) for row in self._ambient_rows)]
        return np.ascontiguousarray(np.linalg.inv(Y)[:, columns])

    def _topology_segments(self) -> list[tuple[float, tuple[np.ndarray, np.ndarray]]]:
        """(start time, topology) of every interval between event edges, in time order; a
        topology is computed once per set of events in force (whatever their times)."""
        edges = sorted({0.0, *(t for e in self.events for t in (e.start_s, e.end_s)
                               if np.isfinite(t))})
        segments = []
        for t in edges:
            active = [e for e in self.events if e.start_s <= t + 1e-12 < e.end_s]
            key = tuple(sorted((e.kind, e.fault_type, e.bus, e.impedance, e.branches)
                               for e in active))
            if key not in self._topologies:
                self._topologies[key] = self._topology(active)
            segments.append((t, self._topologies[key]))
        return segments

    def schedule(self, events: tuple) -> None:
        """Replace the scheduled events (a study branching one quiet run into several
        disturbances); those already past at the present time are ignored."""
        self.events = tuple(sorted(events, key=lambda e: e.start_s))
        self._segments = self._topology_segments()
        self._edges = [t for t, _ in self._segments[1:]]
        self._next = sum(1 for t in self._edges if t <= self.time + 1e-12)
        self._set_topology(self.time)

    def snapshot(self) -> dict:
        """The plant's whole dynamic state (``restore`` puts it back, here or in another
        plant of the same condition and models)."""
        return {"x": self.x.copy(), "time": self.time, "u": self.u, "alg": self.alg.copy(),
                "source": copy.deepcopy(self._source), "deviation": self._deviation.copy()}

    def restore(self, state: dict) -> None:
        self.x[:] = state["x"]
        self.time = state["time"]
        self.u = state["u"]
        self.alg[:] = state["alg"]
        self._source = copy.deepcopy(state["source"])
        self._deviation[:] = state["deviation"]
        self._next = sum(1 for t in self._edges if t <= self.time + 1e-12)
        self._set_topology(self.time)

    def _topology(self, active: list) -> tuple[np.ndarray, np.ndarray]:
        """(Zc, tie record) with every event in ``active`` on: branches out of service, and
        fault shunts, each from the sequence impedances of the network then in service."""
        if not active:
            return self._base_topology
        opened_names = sorted({b for e in active if e.kind == "open" for b in e.branches})
        net = self.network.without(*opened_names) if opened_names else self.network
        isolated = [b for b in net.buses
                    if not any(b in (br.from_bus, br.to_bus) for br in net.branches)]
        shunts: dict[int, complex] = {}
        for event in (e for e in active if e.kind == "fault"):
            if event.bus not in net.buses or event.bus in isolated:
                raise ValueError(f"fault at bus {event.bus}: no such bus in service")
            z2 = complex(self.full_impedance(net, isolated)[net.index(event.bus),
                                                            net.index(event.bus)])
            z0 = event.z0 if event.z0 is not None else zero_sequence_impedance(
                net, event.bus, {7: 1.0 / (1j * self.upfc.x_sh)} if self.has_upfc else None,
                isolated)
            zf = event.impedance if event.impedance != 0 else 1e-5
            shunts[event.bus] = shunts.get(event.bus, 0.0) + fault_admittance(
                event.fault_type, z2, z0, zf)
        tie = self.tie_params.copy()
        if "L7_12b" in opened_names:
            tie[["y_b", "b_b"]] = 0.0
        if {"L13_8a", "L7_8a"} & set(opened_names):
            tie[["y_a", "b_a"]] = 0.0
        return self.network_matrix(net, shunts, isolated), tie

    def full_impedance(self, network: Network, isolated: list[int] | None = None
                       ) -> np.ndarray:
        """inv(Y) of the augmented positive-sequence network (also the negative sequence)."""
        return np.linalg.inv(self._augmented(network, isolated))

    def _augmented(self, network: Network, isolated: list[int] | None = None) -> np.ndarray:
        Y = admittance_matrix(network)
        for bus, y in load_admittances(self.power_flow, self.load_model).items():
            Y[network.index(bus), network.index(bus)] += y
        for m in self.machine_params:
            Y[m["row"], m["row"]] += m["base"] / complex(m["ra"], m["x2"])
        if self.has_upfc:
            Y[network.index(7), network.index(7)] += 1.0 / (1j * self.upfc.x_sh)
        for bus in isolated or ():
            Y[network.index(bus), network.index(bus)] += 1.0  # a dead node: V = 0
        return Y

    def reset(self) -> None:
        self.x[:] = self.x0
        self.time = 0.0
        self.u = 0.0
        self._edges = [t for t, _ in self._segments[1:]]
        self._next = 0
        if self._source is not None:
            self._source.restart()
            self._deviation[:] = self._source.state
        self._set_topology(0.0)

    def _set_topology(self, t: float) -> None:
        """The topology in force at ``t``, with the loads' present ambient deviations."""
        for start, topology in reversed(self._segments):
            if start <= t + 1e-12:
                self._topology_now = topology
                break
        if self._source is None:
            self._zc_now = self._topology_now[0]
            return
        Zc = self._topology_now[0]
        if self._zc_now is Zc or self._zc_now.shape != Zc.shape:
            self._zc_now = np.empty_like(Zc)
        perturbed_network(Zc, self._ambient_rows, self._ambient_cols, self._ambient_g,
                          self._ambient_b, self._deviation, self._ambient_work, self._zc_now)

    def _advance(self, h: float) -> None:
        dyn.rk4_step(self.x, h, self.params, self._zc_now, self._topology_now[1], self.u,
                     self._work, self._cwork, self.v_bus, self._setting, self._alg, self.alg)

    def step(self) -> None:
        """Advance one dt under the held input u; ``alg`` then holds the start-of-step outputs.

        A topology change inside the step splits it at the event time, so events act at
        their exact plant times whatever dt is. The ambient processes move on at its end when
        their hold is over (``emulator.ambient.HOLD_S``): the measurement at that instant and
        the next steps see the new deviations.
        """
        t0 = self.time
        t1 = t0 + self.dt
        if self._next >= len(self._edges) or self._edges[self._next] >= t1 - 1e-12:
            self._advance(self.dt)
        else:
            t = t0
            start_alg = None
            while self._next < len(self._edges) and self._edges[self._next] < t1 - 1e-12:
                edge = self._edges[self._next]
                self._advance(edge - t)
                start_alg = self.alg.copy() if start_alg is None else start_alg
                t = edge
                self._next += 1
                self._set_topology(t)
            self._advance(t1 - t)
            self.alg[:] = start_alg
        if self._next < len(self._edges) and self._edges[self._next] <= t1 + 1e-12:
            self._next += 1
            self._set_topology(t1)
        if self._source is not None and self._source.advance():
            self._deviation[:] = self._source.state
            self._set_topology(t1)
        self.time = t1

    def recording(self, names: Sequence[str]) -> np.ndarray:
        """The columns ``run`` records for ``names`` (``dynamics.record_step``): "t" (a step's
        start time), an algebraic output (``dynamics.ALG_NAMES``) at the step's start, "v_dc",
        "omega_G1", "delta_G1" at its end, or a difference of two of those ("delta_G1-delta_G3")."""
        base = self.x.size - dyn.N_UPFC
        rows = {"v_dc": base + dyn.U_VDC}
        for k, g in enumerate(self.network.generators):
            rows[f"omega_{g.name}"] = k * dyn.N_STATES + dyn.OMEGA
            rows[f"delta_{g.name}"] = k * dyn.N_STATES + dyn.DELTA
        columns = np.zeros((len(names), 3), dtype=np.int64)
        for c, name in enumerate(names):
            first, minus, second = name.partition("-")
            if name == "t":
                columns[c, 0] = dyn.REC_START_TIME
            elif name in dyn.ALG_NAMES:
                columns[c, :2] = dyn.REC_ALG, dyn.ALG_NAMES.index(name)
            elif name in rows:
                columns[c, :2] = dyn.REC_STATE, rows[name]
            elif minus and first in rows and second in rows:
                columns[c] = dyn.REC_STATE_DIFF, rows[first], rows[second]
            else:
                raise ValueError(f"cannot record {name!r}: t, {', '.join(dyn.ALG_NAMES)}, "
                                 f"{', '.join(rows)} or a difference of two states")
        return columns

    def run(self, n: int, out: np.ndarray, at: int = 0, columns: np.ndarray | None = None
            ) -> None:
        """``n`` steps exactly as ``step`` takes them, bit for bit, recording into out[at + k]
        the step's ``columns`` (``recording``; default ``TRACE``: the start-of-step P78 and
        add-on input (pu) and the G1 - G3 rotor angle (rad) at its end). Stretches without an
        ambient update or an event run in one kernel call: the per-step Python work of
        ``step`` is what a long batch run pays for most (measured: as much as the RK4 step
        itself)."""
        columns = self._trace if columns is None else columns
        done = 0
        while done < n:
            chunk = n - done
            if self._source is not None:
                chunk = min(chunk, self._source.steps_to_update())
            if self._next < len(self._edges):
                # the steps that end well before the next edge (step() splits the one that
                # holds it)
                chunk = min(chunk, max(0, int((self._edges[self._next] - self.time)
                                              / self.dt) - 1))
            if chunk == 0:
                self.step()
                dyn.record_step(columns, self.alg, self.x, self.time, self.dt, out, at + done)
                done += 1
                continue
            self.time = dyn.rk4_run(chunk, self.x, self.dt, self.time, self.params,
                                    self._zc_now, self._topology_now[1], self.u, self._work,
                                    self._cwork, self.v_bus, self._setting, self._alg,
                                    self.alg, out, at + done, columns)
            if self._source is not None:
                self._source.skip(chunk)
            done += chunk

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return (*dyn.ALG_NAMES, "v_dc", *(f"omega_{g.name}" for g in self.network.generators))

    def measurement(self) -> np.ndarray:
        """The outputs at the present state and input (dynamics.ALG_NAMES, v_dc, speeds)."""
        alg = np.zeros(dyn.N_ALG)
        dyn.evaluate(self.x, self.params, self._zc_now, self._topology_now[1], self.u,
                     self._work[4], self._cwork, self.v_bus, self._setting, alg)
        base = self.x.size - dyn.N_UPFC
        speeds = self.x[[k * dyn.N_STATES + dyn.OMEGA for k in range(len(self.gen_rows))]]
        return np.concatenate([alg, [self.x[base + dyn.U_VDC]], speeds])

    def controller_inputs(self, measured: np.ndarray | None = None) -> tuple[float, float, float]:
        """The add-on's inputs now: (tie-line power P78 at bus 7, both circuits, less its
        scheduled value (pu); its reference 0; the add-on input the modulation limit let through
        during the last step). Not the UPFC line's own power: the series PI's integral holds
        that at P_desired, washing the add-on's effect out of it (docs/ARCHITECTURE.md).
        ``measured`` is this instant's ``measurement()`` when the caller already has it."""
        p78 = (self.measurement() if measured is None else measured)[dyn.A_P78]
        noise = 0.0 if self._source is None else self._source.meas_noise_pu
        return float(p78 + noise - self.p78_scheduled), 0.0, float(self.alg[dyn.A_U])

    @property
    def tie_in_force(self) -> np.ndarray:
        """The tie record (``dynamics.TIE_PARAMS``, length 1) of the topology in force: where
        circuit 7-8 a runs in the bus vector and its data (0 while it is open). Shared, not
        copied: a topology's record never changes."""
        return self._topology_now[1]

    def outputs(self, x: np.ndarray, u: float = 0.0) -> np.ndarray:
        """The algebraic outputs (dynamics.ALG_NAMES) at (x, u) on the intact network, for
        linearisation (P78 is ``outputs(x, u)[dynamics.A_P78]``)."""
        alg = np.zeros(dyn.N_ALG)
        dyn.evaluate(x, self.params, self.Zc, self.tie_params, u, np.zeros_like(x),
                     self._cwork.copy(), self.v_bus.copy(), np.zeros(5), alg)
        return alg

    def f(self, x: np.ndarray, u: float = 0.0, in_force: bool = False) -> np.ndarray:
        """The state derivative at (x, u), for linearisation and checks: on the intact
        network, or (``in_force``) on the topology in force (a line out for good)."""
        dx = np.zeros_like(x)
        Zc, tie = self._topology_now if in_force else (self.Zc, self.tie_params)
        dyn.evaluate(x, self.params, Zc, tie, u, dx, self._cwork.copy(), self.v_bus.copy(),
                     np.zeros(5), np.zeros(dyn.N_ALG))
        return dx

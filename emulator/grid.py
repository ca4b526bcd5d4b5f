"""Any case as a plant: its machines, exciters and governors from the model library, the
network solved at every RK4 stage.

The shell (``GridPlant``) solves the power flow, initialises every model from it, and turns
the network (constant-impedance loads, the machines' source admittances) into the matrix
that maps the machines' Norton currents to their bus voltages, one per topology. The kernels
(``evaluate``, ``rk4_step``, ``rk4_run``) step the state over preallocated arrays; batch runs,
eigenvalues and benchmarks all go through them.
"""

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from emulator.case import Case, CaseError, DynamicModel
from emulator.dynamics import (
    A_P78,
    A_Q78,
    N_ALG,
    UPFC_STATE_NAMES,
    converter_outputs,
    converter_settings,
    converter_sources,
    pll_unit,
    upfc_derivatives,
)
from emulator.faults import fault_admittance, zero_sequence_impedance
from emulator.models import (
    esdc2a,
    esst1a,
    esst3a,
    exdc,
    exst1,
    gencls,
    genrou,
    gensal,
    ieeeg1,
    ieeest,
    ieeet1,
    machine,
    sexs,
    sixth,
    st2cut,
    tgov1,
)
from emulator.models.machine import OperatingPoint, rotation, rotor_frame
from emulator.network import admittance_matrix
from emulator.power_flow import PowerFlowResult, solve_power_flow
from emulator.scenarios import Event
from emulator.upfc import (
    UpfcModel,
    absent,
    branch_operating_point,
    kundur_tie_flow,
    scaled_to_branch,
    upfc_parameters,
    upfc_powers,
    with_series_node,
)

MACHINES = {"GENCLS": (machine.GENCLS, gencls), "GENROU": (machine.GENROU, genrou),
            "GENSAL": (machine.GENSAL, gensal), "SIXTH": (machine.SIXTH, sixth)}
EXC_DC, EXC_ESDC2A, EXC_EXST1, EXC_ESST3A, EXC_SEXS, EXC_IEEET1, EXC_ESST1A = range(7)
EXCITERS = {"EXDC2": (EXC_DC, exdc), "IEEEX1": (EXC_DC, exdc), "ESDC2A": (EXC_ESDC2A, esdc2a),
            "EXST1": (EXC_EXST1, exst1), "ESST3A": (EXC_ESST3A, esst3a),
            "SEXS": (EXC_SEXS, sexs), "IEEET1": (EXC_IEEET1, ieeet1),
            "ESST1A": (EXC_ESST1A, esst1a)}
GOV_TGOV1, GOV_IEEEG1 = range(2)
GOVERNORS = {"TGOV1": (GOV_TGOV1, tgov1), "IEEEG1": (GOV_IEEEG1, ieeeg1)}
PSS_IEEEST, PSS_ST2CUT = range(2)
STABILISERS = {"IEEEST": (PSS_IEEEST, ieeest), "ST2CUT": (PSS_ST2CUT, st2cut)}
ROLE = {"machine": MACHINES, "exciter": EXCITERS, "governor": GOVERNORS,
        "stabiliser": STABILISERS}
KIND, OFFSET, GEN_BUS, EXCITER, GOVERNOR, STABILISER = range(6)
"""Columns of the machines' integer table (the controls' tables: KIND, OFFSET, MACHINE)."""
Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
               np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""The kernels' model tables (``GridPlant.tables``): machines, exciters, governors and
stabilisers, each an integer table and its parameter rows; then the UPFC's record and its two
ports."""
FAULT_REACTANCE_PU = 1e-4
"""A bolted fault's reactance Zf (of any type), as ANDES's Fault model has it by default."""


@dataclass(frozen=True)
class BusFault:
    """A fault at a bus: its type (``emulator.faults.FAULT_TYPES``), fault impedance Zf (pu
    on the system base; 0: bolted, j FAULT_REACTANCE_PU) and zero-sequence Thevenin impedance
    there (None: the assumed zero-sequence network's, ``GridPlant.sequence_impedances``)."""

    bus: int
    kind: str = "3ph"
    impedance: complex = 0j
    z0: complex | None = None


Topology = tuple[float, tuple[BusFault, ...], tuple[str, ...], tuple[tuple[int, complex], ...]]
"""From a time on: the faults on, the branches open, the load steps in."""


class GridModelError(CaseError):
    """A case the model library cannot simulate (a model without a kernel, a generator
    without a machine model), named by its record."""


@dataclass
class GridPlant:
    """A case ready to step: initial state, parameter tables and the network matrices."""

    case: Case
    power_flow: PowerFlowResult
    units: list[str]
    """The machines, as BUS-ID."""
    x0: np.ndarray
    state_names: list[str]
    machines: np.ndarray
    machine_params: np.ndarray
    exciters: np.ndarray
    exciter_params: np.ndarray
    governors: np.ndarray
    governor_params: np.ndarray
    stabilisers: np.ndarray
    stabiliser_params: np.ndarray
    gen_bus_rows: np.ndarray
    """Network rows of the buses with machines (the Norton currents' buses)."""
    y_network: np.ndarray
    """The network's admittance with loads, the machines' source admittances and the shunt
    converter's."""
    port_rows: np.ndarray
    """Network rows of the ports, the buses whose voltages the kernel solves for: those with
    machines (``gen_bus_rows``) first, then the UPFC's bus and series node, then the buses
    observed (``port``)."""
    upfc: np.ndarray
    """The UPFC's record (``dynamics.UPFC_PARAMS``, length 1; ``present`` False: none)."""
    upfc_ports: np.ndarray
    """Its bus's and series node's ports."""
    upfc_branch: str = ""
    upfc_bus: int = 0
    """The bus at the converters (the branch's from bus)."""
    upfc_model: UpfcModel | None = None
    _z_cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_case(cls, case: Case, upfc: str = "", model: UpfcModel | None = None,
                  controls_on: bool = True, observe: Iterable[int | str] = ()) -> "GridPlant":
        """The case as a plant; ``upfc``: a branch to put the UPFC on (its series converter
        at the from end) with ``model``'s constants and gains (default: Table IV's UPFC rated
        to the branch's flow, ``emulator.upfc.scaled_to_branch``),
        its PI loops acting (``controls_on``) or held; ``observe``: buses whose voltages the
        kernel solves for besides (a signal's)."""
        return _build(case, upfc, model, controls_on, tuple(observe))

    @property
    def tables(self) -> Tables:
        """The kernels' model tables, in their argument order."""
        return (self.machines, self.machine_params, self.exciters, self.exciter_params,
                self.governors, self.governor_params, self.stabilisers, self.stabiliser_params,
                self.upfc, self.upfc_ports)

    @property
    def has_upfc(self) -> bool:
        return bool(self.upfc_branch)

    def port(self, bus: int) -> int:
        """The port of a bus the kernel solves for (a machine's, the UPFC's or an observed
        one)."""
        row = self.power_flow.network.index(self.case.bus(bus).number)
        hits = np.flatnonzero(self.port_rows == row)
        if not hits.size:
            raise ValueError(f"bus {bus} is not among the plant's ports (observe it)")
        return int(hits[0])

    @property
    def omega_rows(self) -> np.ndarray:
        return self.machines[:, OFFSET] + machine.OMEGA

    @property
    def delta_rows(self) -> np.ndarray:
        return self.machines[:, OFFSET] + machine.DELTA

    def z_matrix(self, faults: int | BusFault | tuple[int | BusFault, ...] | None = None,
                 open_branches: tuple[str, ...] = (),
                 load_steps: tuple[tuple[int, complex], ...] = ()) -> np.ndarray:
        """Norton currents at the machine buses to their voltages, for a topology: faults
        (one, several or None; a bus number is a bolted three-phase fault there), each the
        shunt admittance Y_D that ``fault_shunt`` gives, the named branches open, and load
        steps (bus, MW + j Mvar) added as constant impedance at the bus's power-flow voltage.
        As the kernels take it, (2, n, n): Z's real and imaginary parts, transposed (Z[r, c]
        at [., c, r]), so that the product's inner loop runs down contiguous columns and
        vectorises."""
        listed = () if faults is None else (faults,) if isinstance(faults, int | BusFault) \
            else faults
        on = _in_order(BusFault(f) if isinstance(f, int) else f for f in listed)
        key = (on, tuple(sorted(open_branches)),
               tuple(sorted(load_steps, key=lambda s: (s[0], s[1].real, s[1].imag))))
        if key not in self._z_cache:
            net = self.power_flow.network
            shunts = [(net.index(self.case.bus(f.bus).number),
                       self.fault_shunt(f, open_branches, load_steps)) for f in on]
            y = self._admittance(open_branches, load_steps, shunts)
            rows = self.port_rows
            rhs = np.zeros((y.shape[0], rows.size), dtype=complex)
            rhs[rows, np.arange(rows.size)] = 1.0
            z = np.linalg.solve(y, rhs)[rows, :].T
            self._z_cache[key] = np.ascontiguousarray(np.stack([z.real, z.imag]))
        return self._z_cache[key]

    def _admittance(self, open_branches: tuple[str, ...],
                    load_steps: tuple[tuple[int, complex], ...],
                    shunts: list[tuple[int, complex]] | None = None) -> np.ndarray:
        """``y_network`` with the named branches open, then the shunts (row, Y) on, then the
        load steps in."""
        y = self.y_network.copy()
        net = self.power_flow.network
        for name in open_branches:
            br = net.branch(name)
            i, j = net.index(br.from_bus), net.index(br.to_bus)
            yff, yft, ytf, ytt = br.terminal_admittances()
            y[i, i] -= yff
            y[j, j] -= ytt
            y[i, j] -= yft
            y[j, i] -= ytf
        for k, y_d in shunts or ():
            y[k, k] += y_d
        for bus, step in load_steps:
            k = net.index(self.case.bus(bus).number)
            y[k, k] += np.conj(step) / self.case.s_base_mva \
                / abs(self.power_flow.voltage[k]) ** 2
        return y

    def fault_shunt(self, fault: BusFault, open_branches: tuple[str, ...] = (),
                    load_steps: tuple[tuple[int, complex], ...] = ()) -> complex:
        """Y_D of ``fault`` in the positive-sequence network of a topology (Kundur ch. 13,
        ``emulator.faults.fault_admittance``): 1 / Zf for a three-phase fault, else from
        ``sequence_impedances`` at its bus."""
        zf = fault.impedance if fault.impedance != 0 else complex(0.0, FAULT_REACTANCE_PU)
        z2, z0 = (0j, 0j) if fault.kind == "3ph" else \
            self.sequence_impedances(fault, open_branches, load_steps)[:2]
        return fault_admittance(fault.kind, z2, z0, zf)

    def sequence_impedances(self, fault: BusFault, open_branches: tuple[str, ...] = (),
                            load_steps: tuple[tuple[int, complex], ...] = ()
                            ) -> tuple[complex, complex, bool]:
        """(Z2, Z0, whether Z0 was given): the Thevenin impedances at the fault's bus in a
        topology, pu on the system base.

        Z2: the negative-sequence network taken as the positive-sequence one with the
        machines behind their source impedance (the case's ZSORCE: r_source + j x_source of a
        GENCLS, r_source + j X''d of a GENROU, whose X''q = X''d makes x2 = X''d) and the
        loads (and load steps in) as impedances, which is what ``y_network`` holds; Z2 is
        the bus's diagonal element of its inverse. Z0: the fault's own (``z0_pu`` on
        the event), else the assumed zero-sequence network's, a case carrying none
        (``emulator.faults.zero_sequence_impedance``: lines r0 = 3 r1, x0 = 3 x1,
        b0 = 0.6 b1; a transformer with a generator bus at one end delta there and grounded
        wye at the other, every other transformer grounded wye-wye; machines, loads and
        shunts ungrounded; the open branches out; inf where there is no path to ground)."""
        net = self.power_flow.network
        bus = self.case.bus(fault.bus).number
        k = net.index(bus)
        unit = np.zeros(len(net.buses), dtype=complex)
        unit[k] = 1.0
        z2 = complex(np.linalg.solve(self._admittance(open_branches, load_steps), unit)[k])
        if fault.z0 is not None:
            return z2, fault.z0, True
        live = net.without(*open_branches) if open_branches else net
        isolated = [b for b in live.buses
                    if not any(b in (br.from_bus, br.to_bus) for br in live.branches)]
        transformers = {br.name for br in self.case.branches if br.transformer}
        return z2, zero_sequence_impedance(live, bus, None, isolated, transformers), False

    def workspace(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(work (8, width): RK4's slopes and stage state, then ``evaluate``'s ``v_parts``;
        complex work (4, n_machines + n_ports): its ``cwork``; the outputs, N_ALG) for the
        kernels."""
        n_c = self.machines.shape[0] + self.port_rows.size
        width = max(self.x0.size, self.port_rows.size, 5)
        return np.zeros((8, width)), np.zeros((4, n_c), dtype=complex), np.zeros(N_ALG)

    def f(self, x: np.ndarray, z: np.ndarray | None = None, u: float = 0.0) -> np.ndarray:
        """dx/dt at (x, u) (the intact network unless ``z`` says otherwise)."""
        return self.outputs(x, z, u)[2]

    def outputs(self, x: np.ndarray, z: np.ndarray | None = None, u: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(the outputs ``dynamics.ALG_NAMES`` (with a UPFC), the ports' voltages (complex),
        dx/dt) at (x, u)."""
        dx = np.zeros_like(x)
        work, cwork, alg = self.workspace()
        evaluate(x, dx, *self.tables, self.z_matrix() if z is None else z, u, cwork, work[5:],
                 alg)
        n = self.port_rows.size
        return alg, work[5, :n] + 1j * work[6, :n], dx

    def modes(self) -> list:
        """The electromechanical modes (0.1-3 Hz, mostly in rotor angles and speeds, as the
        ANDES comparison classifies them) of the intact network at the operating point."""
        from emulator.modes import electromechanical_modes

        rows = [[int(d), int(w)] for d, w in zip(self.delta_rows, self.omega_rows, strict=True)]
        return electromechanical_modes(self.state_matrix(), self.units, 0.1, 3.0, rows, 0.5)

    def state_matrix(self) -> np.ndarray:
        """A = df/dx at the operating point, the limits on states left out (a state that
        sits on its limit there, as a governor's valve at VMIN can, is linearised as ANDES
        linearises it: free)."""
        from emulator.modes import jacobian

        tables = list(self.tables)
        for role, column in (("exciter", 3), ("governor", 5)):
            table = tables[column].copy()
            kinds = tables[column - 1][:, KIND]
            for _, (kind, module) in ROLE[role].items():
                for lo, hi in module.LIMITS:
                    table[kinds == kind, lo] = -1e9
                    table[kinds == kind, hi] = 1e9
            tables[column] = table
        free: Tables = tuple(tables)  # type: ignore[assignment]
        dx = np.zeros_like(self.x0)
        work, cwork, alg = self.workspace()
        z = self.z_matrix()

        def f(x: np.ndarray) -> np.ndarray:
            evaluate(x, dx, *free, z, 0.0, cwork, work[5:], alg)
            return dx.copy()

        return jacobian(f, self.x0)

    def topologies(self, events: tuple[Event, ...]) -> tuple[Topology, ...]:
        """A scenario's events as the topology in force from each change on: every fault
        on, every branch open and every load step in at that time (events overlap as in the
        Kundur plant's); ``z_matrix(*topology[1:])`` is its matrix."""
        changes = sorted({t for e in events for t in (e.start_s, e.end_s)})
        out = []
        for t in changes:
            live = [e for e in events if e.start_s <= t < e.end_s]
            out.append((t, _in_order({BusFault(e.bus, e.fault_type, e.impedance, e.z0)
                                      for e in live if e.kind == "fault"}),
                        tuple(sorted({b for e in live if e.kind == "open"
                                      for b in e.branches})),
                        tuple((e.bus, e.load_mva) for e in live if e.kind == "load")))
        return tuple(out)

    def simulate(self, duration_s: float, dt: float = 1e-3,
                 events: tuple[tuple, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
        """(t, omega per machine) of a batch run: ``events`` are (time, faults (as
        ``z_matrix`` takes them) or None, open branches[, load steps]), each the topology
        from its time on (``topologies`` makes them from a scenario's)."""
        n = round(duration_s / dt)
        x = self.x0.copy()
        work, cwork, alg = self.workspace()
        omega = np.zeros((n + 1, len(self.units)))
        omega[0] = x[self.omega_rows]
        schedule = sorted(events, key=lambda e: e[0])
        z = self.z_matrix()
        step, t = 0, 0.0
        for when, bus, opened, *steps in [*schedule, (duration_s, None, ())]:
            stop = min(n, round(when / dt))
            if stop > step:
                t = rk4_run(stop - step, x, dt, t, self.tables, z, 0.0, work, cwork, alg,
                            self.omega_rows, omega, step + 1)
                step = stop
            z = self.z_matrix(bus, opened, steps[0] if steps else ())
        return np.arange(n + 1) * dt, omega


def _in_order(faults: Iterable[BusFault]) -> tuple[BusFault, ...]:
    """Faults in one order (by bus, then by their fields) for a topology and its matrix."""
    return tuple(sorted(faults, key=lambda f: (f.bus, repr(f))))


def _unit_powers(case: Case, pf: PowerFlowResult) -> dict[tuple[int, str], complex]:
    """Each in-service unit's P + jQ (system base): units at one bus share what the power
    flow left to them as the file's values plus an equal share of the difference, as ANDES
    does."""
    out: dict[tuple[int, str], complex] = {}
    base = case.s_base_mva
    for g in pf.network.generators:
        units = [u for u in case.generators if u.bus == g.bus and u.in_service]
        total = pf.s_gen[g.name]
        given = complex(sum(u.p_mw for u in units), sum(u.q_mvar for u in units)) / base
        share = (total - given) / len(units)
        if not g.slack:
            share = complex(0.0, share.imag)
        for u in units:
            out[(u.bus, u.id)] = complex(u.p_mw, u.q_mvar) / base + share
    return out


def _role_of(dyn: DynamicModel) -> str:
    for role, table in ROLE.items():
        if dyn.model in table:
            return role
    known = sorted(m for table in ROLE.values() for m in table)
    raise GridModelError(
        f"{dyn.model} at line {dyn.line} (generator {dyn.bus}-{dyn.id}): the model library "
        f"has no kernel for it yet (it has {', '.join(known)})")


def _control(roles: dict[str, DynamicModel], role: str, label: str, offset: int,
             rows: list, params: list, machine_index: int, names: list[str],
             states: list[np.ndarray], init_args: tuple) -> int:
    """Append the unit's ``role`` model (if any) to its tables; returns its index or -1."""
    if role not in roles:
        return -1
    dyn = roles[role]
    kind, module = ROLE[role][dyn.model]
    try:
        p = module.row(dyn.params, init_args[1]) if role == "governor" else \
            module.row(dyn.model, dyn.params)
        x = module.initial_state(p, init_args[0])
    except ValueError as exc:
        raise GridModelError(f"{dyn.model} at line {dyn.line} (generator {label}): {exc}") \
            from None
    rows.append([kind, offset, machine_index])
    params.append(p)
    states.append(x)
    names += [f"{dyn.model}.{label}.{s}" for s in module.STATES]
    return len(rows) - 1


def _upfc_operating_point(case: Case, branch: str, model: UpfcModel | None
                          ) -> tuple[PowerFlowResult, UpfcModel, int, int, complex, float]:
    """(power flow with the UPFC on ``branch``, its model, its bus, its series node, the
    line's power at the node, the series converter's real power). Without a model, Table
    IV's UPFC rated to the branch's flow without it (``emulator.upfc.scaled_to_branch``)."""
    net = case.network()
    try:
        bus = net.branch(branch).from_bus
    except KeyError:
        raise CaseError(f"--upfc {branch}: case {case.name} has no in-service branch of that "
                        "name") from None
    if model is None:
        flow = solve_power_flow(net).branch_flow(branch)[0] / case.s_base_mva
        model = scaled_to_branch(UpfcModel(), flow, kundur_tie_flow())
    net, node = with_series_node(net, branch, model.x_se)
    pf, p_se = branch_operating_point(net, model, bus, node, branch)
    return pf, model, bus, node, upfc_powers(pf, model, bus, node, branch)[1], p_se


def _build(case: Case, upfc_branch: str = "", model: UpfcModel | None = None,
           controls_on: bool = True, observe: tuple[int | str, ...] = ()) -> GridPlant:
    if upfc_branch:
        pf, model, upfc_bus, node, s_line, p_se = _upfc_operating_point(case, upfc_branch,
                                                                        model)
    else:
        pf = solve_power_flow(case.network())
    net = pf.network
    powers = _unit_powers(case, pf)
    base, fn = case.s_base_mva, case.frequency_hz
    tables: dict[str, tuple[list, list]] = {r: ([], []) for r in ROLE}
    states: list[np.ndarray] = []
    names: list[str] = []
    units: list[str] = []
    gen_buses: list[int] = []
    y = admittance_matrix(net)
    for bus, p_load in net.load_p.items():
        k = net.index(bus)
        y[k, k] += complex(p_load, -net.load_q.get(bus, 0.0)) / abs(pf.voltage[k]) ** 2
    for unit in case.generators:
        key = (unit.bus, unit.id)
        if not unit.in_service:
            continue
        label = f"{unit.bus}-{unit.id}"
        if key not in powers:
            raise GridModelError(f"generator {label} is in service at a bus the power flow "
                                 "has no generator at (kind pq or isolated)")
        roles: dict[str, DynamicModel] = {}
        for dyn in case.dynamics:
            if (dyn.bus, dyn.id) == key:
                roles[_role_of(dyn)] = dyn
        if "machine" not in roles:
            raise GridModelError(f"generator {label} has no machine model "
                                 f"({', '.join(MACHINES)}) in case {case.name}")
        dyn = roles["machine"]
        kind, module = MACHINES[dyn.model]
        if kind == machine.GENCLS and "exciter" in roles and \
                EXCITERS[roles["exciter"].model][0] != EXC_DC:
            raise GridModelError(f"{roles['exciter'].model} at line {roles['exciter'].line} "
                                 f"on the classical machine {label}: only the DC exciters "
                                 "drive a GENCLS here")
        if "stabiliser" in roles and "exciter" not in roles:
            raise GridModelError(f"{roles['stabiliser'].model} at line "
                                 f"{roles['stabiliser'].line}: generator {label} has no "
                                 "exciter for it to act on")
        try:
            row = module.row(dyn.params, unit.mbase_mva, unit.r_source, unit.x_source, base, fn)
        except ValueError as exc:
            raise GridModelError(f"{dyn.model} at line {dyn.line} (generator {label}): "
                                 f"{exc}") from None
        v = complex(pf.voltage[net.index(unit.bus)])
        s_unit = powers[key]
        x = module.initial_state(row, v, s_unit)
        vd, vq, id_, iq, te = rotor_frame(rotation(x[machine.DELTA]), v,
                                          np.conj(s_unit / v), row)
        xad = module.circuits(x, 0, row, id_, iq, np.zeros_like(x))  # its derivatives unused
        op = OperatingPoint(abs(v), row[machine.VF0], xad, vd, vq, id_, iq, te,
                            row[machine.RATIO])
        units.append(label)
        if unit.bus not in gen_buses:
            gen_buses.append(unit.bus)
        k = net.index(unit.bus)
        y[k, k] += 1.0 / complex(row[machine.RA], row[machine.XS])
        m_rows, m_params = tables["machine"]
        offset = sum(s.size for s in states)
        entry = [kind, offset, gen_buses.index(unit.bus), -1, -1, -1]
        states.append(x)
        names += [f"{dyn.model}.{label}.{s}" for s in module.STATES]
        for role, column, args in (("stabiliser", STABILISER, (op, None)),
                                   ("exciter", EXCITER, (op, None)),
                                   ("governor", GOVERNOR, (row[machine.TM0],
                                                           row[machine.RATIO]))):
            rows, params = tables[role]
            entry[column] = _control(roles, role, label, sum(s.size for s in states), rows,
                                     params, len(m_rows), names, states, args)
        m_rows.append(entry)
        m_params.append(row)
    if not tables["machine"][0]:
        raise GridModelError(f"case {case.name} has no machine with a dynamic model")
    ports = list(gen_buses)
    upfc_record = absent(UpfcModel())[0]
    if upfc_branch:
        assert model is not None
        k = net.index(upfc_bus)
        y[k, k] += 1.0 / complex(0.0, model.x_sh)
        upfc_record, x_upfc = upfc_parameters(model, complex(pf.voltage[k]), s_line, p_se,
                                              controls_on)
        states.append(x_upfc)
        names += [f"UPFC.{upfc_branch}.{s}" for s in UPFC_STATE_NAMES]
        ports += [b for b in (upfc_bus, node) if b not in ports]
    for ref in observe:
        number = case.bus(ref).number
        if number not in ports:
            ports.append(number)
    upfc_ports = np.array([ports.index(upfc_bus), ports.index(node)] if upfc_branch
                          else [-1, -1], dtype=np.int64)

    def table(role: str, width: int) -> tuple[np.ndarray, np.ndarray]:
        rows, params = tables[role]
        ints = np.array(rows, dtype=np.int64).reshape(len(rows), 6 if role == "machine" else 3)
        floats = np.zeros((len(params), width))
        for r, p in enumerate(params):
            floats[r, :p.size] = p
        return np.ascontiguousarray(ints), floats

    widths = {role: max(m.N_PARAMS for _, m in ROLE[role].values()) for role in ROLE
              if role != "machine"}
    return GridPlant(
        case, pf, units, np.concatenate(states), names,
        *table("machine", machine.N_PARAMS), *table("exciter", widths["exciter"]),
        *table("governor", widths["governor"]), *table("stabiliser", widths["stabiliser"]),
        np.array([net.index(b) for b in gen_buses], dtype=np.int64), y,
        np.array([net.index(b) for b in ports], dtype=np.int64), upfc_record, upfc_ports,
        upfc_branch, upfc_bus if upfc_branch else 0, model if upfc_branch else None)


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(x: np.ndarray, dx: np.ndarray, machines: np.ndarray, mp: np.ndarray,
             exciters: np.ndarray, ep: np.ndarray, governors: np.ndarray, gp: np.ndarray,
             stabilisers: np.ndarray, sp: np.ndarray, upfc: np.ndarray, upfc_ports: np.ndarray,
             z: np.ndarray, u: float, cwork: np.ndarray, v_parts: np.ndarray,
             alg: np.ndarray) -> None:
    """dx = f(x, u): internal voltages from the states, the ports' voltages from their
    Norton currents (then the UPFC's response, if the plant has one), then every model's
    derivatives. ``z`` as ``GridPlant.z_matrix`` gives it; ``cwork`` rows per machine: E, I
    (then the ports' Norton currents), V, e^{j delta}; ``v_parts`` rows: the ports' voltages'
    real and imaginary parts, then scratch (the converters' settings). ``upfc``: the UPFC's
    record (``dynamics.UPFC_PARAMS``, length 1; ``present`` False without one), its bus's and
    series node's ports in ``upfc_ports``, its states the last ``dynamics.N_UPFC`` of x, ``u``
    its add-on input (delta m_se); ``alg`` receives ``dynamics.ALG_NAMES`` (P78 and Q78: the
    power from the bus into the series converter, its branch's flow there)."""
    n_m = machines.shape[0]
    n_b = z.shape[1]
    e = cwork[0]
    i_bus = cwork[1]
    v_m = cwork[2]
    turns = cwork[3]
    z_re, z_im = z[0], z[1]
    v_re, v_im = v_parts[0], v_parts[1]
    for b in range(n_b):
        i_bus[n_m + b] = 0.0
        v_re[b] = 0.0
        v_im[b] = 0.0
    for k in range(n_m):
        o, b, ex = machines[k, OFFSET], machines[k, GEN_BUS], machines[k, EXCITER]
        p = mp[k]
        turns[k] = machine.rotation(x[o + machine.DELTA])
        if machines[k, KIND] == machine.GENROU:
            e[k] = genrou.internal_voltage(x, o, p, 0.0) * turns[k]
        elif machines[k, KIND] == machine.GENSAL:
            e[k] = gensal.internal_voltage(x, o, p, 0.0) * turns[k]
        elif machines[k, KIND] == machine.SIXTH:
            e[k] = sixth.internal_voltage(x, o, p, 0.0) * turns[k]
        else:
            vf = p[machine.VF0] if ex < 0 else \
                exdc.output(x, exciters[ex, OFFSET], ep[ex], x[o + machine.OMEGA])
            e[k] = gencls.internal_voltage(x, o, p, vf) * turns[k]
        i_bus[n_m + b] += e[k] / complex(p[machine.RA], p[machine.XS])
    for c in range(n_b):
        i_re, i_im = i_bus[n_m + c].real, i_bus[n_m + c].imag
        for r in range(n_b):
            v_re[r] += z_re[c, r] * i_re - z_im[c, r] * i_im
            v_im[r] += z_re[c, r] * i_im + z_im[c, r] * i_re
    dev = upfc[0]
    setting = v_parts[2]
    unit = 0j
    rho_se = 0j
    if dev.present:
        converter_settings(x, dev, u, setting)
        rho_se, rho_sh = converter_sources(x, dev, setting)
        g_se = rho_se / complex(0.0, dev.x_se)
        g_sh = rho_sh / complex(0.0, dev.x_sh)
        cb, cs = upfc_ports[0], upfc_ports[1]
        # each port's voltage per unit of V/|V| at the bus: shunt injection there, series
        # injection out of the bus into the series node
        unit = pll_unit(complex(v_re[cb], v_im[cb]),
                        complex(z_re[cb, cb], z_im[cb, cb]) * g_sh
                        + complex(z_re[cs, cb] - z_re[cb, cb], z_im[cs, cb] - z_im[cb, cb]) * g_se)
        for r in range(n_b):
            w = (complex(z_re[cb, r], z_im[cb, r]) * g_sh
                 + complex(z_re[cs, r] - z_re[cb, r], z_im[cs, r] - z_im[cb, r]) * g_se) * unit
            v_re[r] += w.real
            v_im[r] += w.imag
    for k in range(n_m):
        kind, o, b = machines[k, KIND], machines[k, OFFSET], machines[k, GEN_BUS]
        ex, gv, ps = machines[k, EXCITER], machines[k, GOVERNOR], machines[k, STABILISER]
        p = mp[k]
        v = complex(v_re[b], v_im[b])
        i = (e[k] - v) / complex(p[machine.RA], p[machine.XS])
        i_bus[k] = i
        v_m[k] = v
        omega = x[o + machine.OMEGA]
        vd, vq, id_, iq, te = rotor_frame(turns[k], v, i, p)
        vt = abs(v)
        if kind == machine.GENROU:
            xad = genrou.circuits(x, o, p, id_, iq, dx)
        elif kind == machine.GENSAL:
            xad = gensal.circuits(x, o, p, id_, iq, dx)
        elif kind == machine.SIXTH:
            xad = sixth.circuits(x, o, p, id_, iq, dx)
        else:
            xad = gencls.circuits(x, o, p, id_, iq, dx)
        vs = 0.0
        if ps >= 0:
            if stabilisers[ps, KIND] == PSS_IEEEST:
                vs = ieeest.derivatives(x, stabilisers[ps, OFFSET], sp[ps], omega,
                                        te / p[machine.RATIO], vt, dx)
            else:
                vs = st2cut.derivatives(x, stabilisers[ps, OFFSET], sp[ps], omega,
                                        te / p[machine.RATIO], vt, dx)
        if ex < 0:
            vf = p[machine.VF0]
        else:
            kx, ox, q = exciters[ex, KIND], exciters[ex, OFFSET], ep[ex]
            if kx == EXC_DC:
                vf = exdc.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
            elif kx == EXC_ESDC2A:
                vf = esdc2a.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
            elif kx == EXC_EXST1:
                vf = exst1.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
            elif kx == EXC_SEXS:
                vf = sexs.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
            elif kx == EXC_IEEET1:
                vf = ieeet1.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
            elif kx == EXC_ESST1A:
                vf = esst1a.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
            else:
                vf = esst3a.derivatives(x, ox, q, vt, omega, xad, vd, vq, id_, iq, vs, dx)
        if gv < 0:
            tm = p[machine.TM0]
        elif governors[gv, KIND] == GOV_TGOV1:
            tm = tgov1.derivatives(x, governors[gv, OFFSET], gp[gv], omega, dx)
        else:
            tm = ieeeg1.derivatives(x, governors[gv, OFFSET], gp[gv], omega, dx)
        if kind == machine.GENCLS:
            gencls.derivatives(x, o, p, te, vf, tm, xad, dx)
        else:  # GENROU's swing and field winding are GENSAL's and SIXTH's
            genrou.derivatives(x, o, p, te, vf, tm, xad, dx)
    if dev.present:
        cb, cs = upfc_ports[0], upfc_ports[1]
        v_bus = complex(v_re[cb], v_im[cb])
        v_node = complex(v_re[cs], v_im[cs])
        v_se = rho_se * unit
        # through the series transformer, the line's current at the series node
        i_line = (v_bus + v_se - v_node) / complex(0.0, dev.x_se)
        s_line = v_node * np.conj(i_line)
        p_se, p_sh = upfc_derivatives(x, dev, setting, v_bus, v_se, i_line, s_line, dx)
        s_in = v_bus * np.conj(i_line)
        alg[A_P78] = s_in.real
        alg[A_Q78] = s_in.imag
        converter_outputs(dev, setting, s_line, v_bus, p_se, p_sh, alg)


@njit(cache=True, nogil=True, error_model="numpy")
def rk4_step(x: np.ndarray, dt: float, tables: Tables, z: np.ndarray, u: float,
             work: np.ndarray, cwork: np.ndarray, alg: np.ndarray) -> None:
    """Advance x by dt (classical RK4, the network solved at every stage) under the UPFC's
    input u (held); ``tables`` as ``GridPlant.tables``, ``z`` as ``GridPlant.z_matrix``, the
    work arrays as ``GridPlant.workspace`` (``alg``: the outputs' scratch, N_ALG; the
    outputs at a state are ``GridPlant.outputs``')."""
    n = x.shape[0]
    # the state's own length: a UPFC's states are the last of the vector evaluate is given
    k1, k2, k3, k4, xs = work[0, :n], work[1, :n], work[2, :n], work[3, :n], work[4, :n]
    v_parts = work[5:]
    evaluate(x, k1, *tables, z, u, cwork, v_parts, alg)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    evaluate(xs, k2, *tables, z, u, cwork, v_parts, alg)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    evaluate(xs, k3, *tables, z, u, cwork, v_parts, alg)
    for i in range(n):
        xs[i] = x[i] + dt * k3[i]
    evaluate(xs, k4, *tables, z, u, cwork, v_parts, alg)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, nogil=True, error_model="numpy")
def rk4_run(n: int, x: np.ndarray, dt: float, t: float, tables: Tables, z: np.ndarray,
            u: float, work: np.ndarray, cwork: np.ndarray, alg: np.ndarray, rows: np.ndarray,
            out: np.ndarray, at: int) -> float:
    """``n`` steps from time ``t`` under u, recording x[rows] after each into out[at + k]."""
    for k in range(n):
        rk4_step(x, dt, tables, z, u, work, cwork, alg)
        t += dt
        for c in range(rows.size):
            out[at + k, c] = x[rows[c]]
    return t

"""Any case behind the plant interface (``emulator.plant.Plant``): what the emulator process
paces in real time or lockstep, and what a batch run of a case steps.

The case's machines step on ``GridPlant``'s kernel (``rk4_step``), one step of ``dt`` per
``step()``. A scenario's topology changes act at the step boundary nearest their time, as
``GridPlant.simulate`` takes them, so a paced run's trajectory is the batch run's bit for bit.

With a UPFC on one of its branches (``upfc``, ``emulator.upfc``) the add-on input ``u`` that
comes over the wire is its series modulation's delta m_se, as on the Kundur plant; without one
it is held and recorded but acts on nothing. The controller's input ``y`` is the declared
signal's deviation from its operating point (``emulator.signals``: default the UPFC branch's
power, or the centre-of-inertia speed deviation without a UPFC). The measurement is the
centre-of-inertia speed deviation and every machine's speed (pu), then, with a declared
signal or a UPFC, the signal's value and, with a UPFC, its line's power, m_se and v_dc.
"""

import cmath
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bridge.documents import read_document
from bridge.wire import MAX_VALUES
from emulator import dynamics as dyn
from emulator.case import Case
from emulator.grid import GridPlant, evaluate, rk4_step
from emulator.models import machine
from emulator.plant import measurement_columns, run_measured
from emulator.scenarios import Scenario, ScenarioError, parse_case_scenario
from emulator.signals import COI as COI_SIGNAL
from emulator.signals import Signal, parse_signal, wrapped

FLAT = "flat"
"""The scenario of a case without events: its operating point held."""
MAX_MACHINES = MAX_VALUES - 4
"""The machines a measurement frame carries without a declared signal or a UPFC: its values
are the controller's three inputs, the centre-of-inertia deviation and one speed per machine
(each declared signal and UPFC output takes one more)."""
COI = "speed_coi_dev"
UPFC_OUTPUTS = ("p_line", "m_se", "v_dc")


def load_case_scenario(name_or_path: str | None, case: Case) -> Scenario:
    """``flat`` (or None), or a JSON scenario file whose events name the case's buses and
    branches (``emulator.scenarios.parse_case_scenario``)."""
    if name_or_path is None or name_or_path == FLAT:
        return parse_case_scenario({"name": FLAT}, case)
    path = Path(name_or_path)
    if path.suffix != ".json" and not path.exists():
        raise ScenarioError(f"scenario {name_or_path!r} on case {case.name}: give {FLAT!r} or "
                            "a scenario .json file whose events name the case's buses and "
                            "branches (the built-in scenarios are the Kundur plant's)")
    return parse_case_scenario(read_document(path, "scenario file", ScenarioError, "json"), case)


class CasePlant:
    """A case's machines (and a UPFC, if it has one) stepping at ``dt`` under a scenario's
    events, the controller's input the declared ``signal``; ``observe``: buses whose
    voltages it solves for besides (a PMU's stations)."""

    def __init__(self, case: Case, dt: float = 1e-3, scenario: Scenario | None = None,
                 upfc: str = "", signal: str | None = None, controls_on: bool = True,
                 observe: Sequence[int | str] = ()) -> None:
        declared = parse_signal(signal or (f"p:{upfc}" if upfc else COI_SIGNAL), case)
        self.grid = GridPlant.from_case(case, upfc, controls_on=controls_on,
                                        observe=(*declared.buses, *observe))
        self.signal: Signal = declared
        n = len(self.grid.units)
        extra = (signal is not None or bool(upfc)) + (len(UPFC_OUTPUTS) if upfc else 0)
        if n > MAX_MACHINES - extra:
            raise ValueError(f"case {case.name} has {n} machines: a measurement frame carries "
                             f"the speeds of {MAX_MACHINES - extra} at most here")
        self._extra = extra
        self.case = case
        self.dt = dt
        self.scenario = scenario or load_case_scenario(FLAT, case)
        self.events = self.scenario.events
        self.u = 0.0
        self.time = 0.0
        self.x = self.grid.x0.copy()
        self._work, self._cwork, self._alg = self.grid.workspace()
        self._scratch = self.grid.workspace()
        """The present outputs' own work arrays (``_present``), apart from RK4's."""
        self._dx = np.zeros_like(self.x)
        self._voltages = np.zeros(self.grid.port_rows.size, dtype=complex)
        self._tables = self.grid.tables
        self._omega_rows = self.grid.omega_rows
        inertia = self.grid.machine_params[:, machine.M]
        self._weights = inertia / inertia.sum()
        self._deviations = np.zeros(inertia.size)
        self._rate = declared.kind == "f"
        """A frequency signal needs the angles of the step before."""
        topologies = self.grid.topologies(self.events)
        self._changes = [(round(topology[0] / dt), self.grid.z_matrix(*topology[1:]),
                          topology[2]) for topology in topologies]
        self._ports = [self.grid.port(b) for b in declared.buses]
        if declared.kind == "p" and declared.branch != upfc:
            br = self.grid.power_flow.network.branch(declared.branch)
            self._terminal = br.terminal_admittances()[:2]
        self.reset()
        self.operating_value = self.signal_at(self.grid.x0)
        """The signal at the operating point (intact network): y is the deviation from it."""

    @property
    def measurement_names(self) -> tuple[str, ...]:
        names = (COI, *(f"omega_{unit}" for unit in self.grid.units))
        if self._extra:
            names = (*names, self.signal.text)
        return (*names, *UPFC_OUTPUTS) if self.grid.has_upfc else names

    def reset(self) -> None:
        self.x[:] = self.grid.x0
        self.u = 0.0
        self.time = 0.0
        self._k = 0
        self._next = 0
        self._z = self.grid.z_matrix()
        self._open: tuple[str, ...] = ()
        self._previous: list[float] | None = None
        self._now_k, self._now_u = -1, 0.0
        self._measured: np.ndarray = np.zeros(0)
        self._measured_k, self._measured_u = -1, 0.0
        """The step and input ``_present``'s arrays hold the outputs of."""
        self._switch()

    def _switch(self) -> None:
        """The topology in force from step ``_k`` on."""
        while self._next < len(self._changes) and self._changes[self._next][0] <= self._k:
            _, self._z, self._open = self._changes[self._next]
            self._next += 1

    def step(self) -> None:
        if self._rate:
            self._previous = self._angles()
        rk4_step(self.x, self.dt, self._tables, self._z, self.u, self._work, self._cwork,
                 self._alg)
        self._k += 1
        self.time = self._k * self.dt
        self._switch()

    def recording(self, names: Sequence[str]) -> np.ndarray:
        """The measurement entries ``run`` records for ``names`` (of ``measurement_names``)."""
        return measurement_columns(self, names)

    def run(self, n: int, out: np.ndarray, at: int = 0, columns: np.ndarray | None = None
            ) -> None:
        run_measured(self, n, out, at, columns)

    def _present(self) -> tuple[np.ndarray, np.ndarray]:
        """The outputs and the ports' voltages at the present state and input (computed
        once per step and input)."""
        work, cwork, alg = self._scratch
        if self._now_k != self._k or self._now_u != self.u:
            evaluate(self.x, self._dx, *self._tables, self._z, self.u, cwork, work[5:], alg)
            n = self._voltages.size
            self._voltages.real = work[5, :n]
            self._voltages.imag = work[6, :n]
            self._now_k, self._now_u = self._k, self.u
        return alg, self._voltages

    def port_voltages(self) -> np.ndarray:
        """The complex voltages (pu) of the plant's ports at the present state and input:
        ``grid.port(bus)`` indexes them (the machines' buses, the UPFC's bus and series
        node, the signal's and the ``observe`` buses)."""
        return self._present()[1]

    def line_power(self) -> complex:
        """The UPFC line's complex power (pu) at its series node at the present state and
        input (a PMU's current there is conj(S / V))."""
        alg = self._present()[0]
        return complex(alg[dyn.A_PLINE], alg[dyn.A_QLINE])

    def _angles(self) -> list[float]:
        voltages = self._present()[1]
        return [cmath.phase(voltages[i]) for i in self._ports]

    def signal_at(self, x: np.ndarray, u: float = 0.0) -> float:
        """The declared signal at (x, u) on the intact network, for linearisation; for a
        frequency, the angle (or angle difference) whose rate it is."""
        alg, voltages, _ = self.grid.outputs(x, None, u)
        return self._signal(x, alg, voltages, (), rate=False)

    def _signal(self, x: np.ndarray, alg: np.ndarray, voltages: np.ndarray,
                opened: tuple[str, ...], rate: bool = True) -> float:
        """The declared signal's value from the state, the outputs and the ports' voltages
        (``rate`` False: a frequency's angle)."""
        s = self.signal
        if s.kind == COI_SIGNAL:
            return float(self._weights @ (x[self._omega_rows] - 1.0))
        if s.kind == "p":
            if s.branch == self.grid.upfc_branch:
                return float(alg[dyn.A_PLINE])
            if s.branch in opened:
                return 0.0
            v_from, v_to = voltages[self._ports]
            yff, yft = self._terminal
            return float((v_from * np.conj(yff * v_from + yft * v_to)).real)
        angles = [cmath.phase(voltages[i]) for i in self._ports]
        if s.kind == "angle" or not rate:
            return wrapped(angles[0] - angles[1]) if len(angles) == 2 else float(angles[0])
        if self._previous is None:
            return 0.0
        rates = [wrapped(a - b) / (2 * np.pi * self.case.frequency_hz * self.dt)
                 for a, b in zip(angles, self._previous, strict=True)]
        return float(rates[0] - rates[1]) if len(rates) == 2 else float(rates[0])

    def measurement(self) -> np.ndarray:
        """The measurement at the present state and input, computed once per step and input
        (the emulator asks for it to record and to publish); read-only."""
        if self._measured_k == self._k and self._measured_u == self.u:
            return self._measured
        n = self._omega_rows.size
        values = np.empty(n + 1 + self._extra)
        speeds = values[1:n + 1]
        np.take(self.x, self._omega_rows, out=speeds)
        np.subtract(speeds, 1.0, out=self._deviations)
        values[0] = self._weights @ self._deviations
        if self._extra:
            alg, voltages = self._present()
            values[n + 1] = self._signal(self.x, alg, voltages, self._open)
            if self.grid.has_upfc:
                values[n + 2] = alg[dyn.A_PLINE]
                values[n + 3] = alg[dyn.A_MSE]
                values[n + 4] = self.x[self.x.size - dyn.N_UPFC + dyn.U_VDC]
        values.flags.writeable = False
        self._measured, self._measured_k, self._measured_u = values, self._k, self.u
        return values

    def controller_inputs(self, measured: np.ndarray | None = None) -> tuple[float, float, float]:
        """(the declared signal's deviation from its operating point, its reference 0, the
        add-on input: with a UPFC what the modulation limits let through now, else the input
        held)."""
        values = self.measurement() if measured is None else measured
        if not self._extra:
            return float(values[0]), 0.0, float(self.u)
        y = values[len(self.grid.units) + 1] - self.operating_value
        u = self._present()[0][dyn.A_U] if self.grid.has_upfc else self.u
        return float(y), 0.0, float(u)

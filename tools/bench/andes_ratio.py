"""ANDES against this emulator: time-domain simulation wall time on the textbook system.

One run measures both sides on Kundur's two-area system without the UPFC (ANDES has none),
a 3-phase bolted fault at bus 8 (the tie's midpoint) from 1.0 s for 4 cycles, ``duration_s``
simulated. ANDES gets the very same network and machine data, built in memory from
``emulator.network`` and ``emulator.two_area.MachineModel`` (its power flow then equals ours;
its shipped Kundur cases are a modified system: ``SHIPPED_CASE`` is timed too, for scale).
Ours: ``TwoAreaPlant.run`` after a warm-up, stepping only. ANDES: ``TDS.run`` after a warm-up
run in the same process (code generation and imports happen there), at its default step (the
headline) and at ours. The setups (plant construction; ANDES build and power flow) are
reported apart. A rough sanity comparison (the first swing of P78, of the G1 - G3 angle and
of G1's speed) shows the two systems match.
"""

import gc
import importlib
import math
import statistics
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

from emulator import dynamics as dyn
from emulator.network import MIDPOINT_BUS, S_BASE_MVA
from emulator.scenarios import Event
from emulator.two_area import TwoAreaPlant

FAULT_BUS = 8
FAULT_START_S = 1.0
FAULT_END_S = FAULT_START_S + 4 / 60
"""4 cycles at 60 Hz."""
FAULT_IMPEDANCE_PU = 1e-5
"""Bolted: what our plant puts in for a fault impedance of 0 (``TwoAreaPlant._topology``)."""
SWING_WINDOW_S = 3.0
"""The first P78 swing is the largest flow within this long after the fault is cleared."""
SAMPLE_STEPS = 10
"""Our sanity pass reads G1's speed every this many steps (run() does not record it)."""
SHIPPED_CASE = "kundur/kundur_full.xlsx"
INSTALL_HINT = "pip install -e '.[andes]'"
SETTING = "none"
"""The textbook has no UPFC: every setting gives the same plant (checked), none says so."""
GENERATOR_KV = 20.0
NETWORK_KV = 230.0


def fault_event() -> Event:
    return Event("fault", FAULT_START_S, FAULT_END_S, fault_type="3ph", bus=FAULT_BUS)


def textbook_plant(dt: float = 1e-3) -> TwoAreaPlant:
    """The published system (condition None: no UPFC) with the benchmark's fault."""
    return TwoAreaPlant(condition=None, setting=SETTING, dt=dt, events=(fault_event(),))


def _first_swing(t: np.ndarray, values: np.ndarray) -> int:
    """Index of the largest value within ``SWING_WINDOW_S`` after the fault is cleared (the
    first swing: over a whole run the growing inter-area mode's later peaks compete)."""
    window = np.flatnonzero((t >= FAULT_END_S) & (t <= FAULT_END_S + SWING_WINDOW_S))
    return int(window[np.argmax(values[window])]) if window.size else int(np.argmax(values))


def swing_summary(t_p78: np.ndarray, p78_pu: np.ndarray, t_angle: np.ndarray,
                  angle13_rad: np.ndarray, t_speed: np.ndarray, omega_g1: np.ndarray) -> dict:
    """The first-swing figures both sides are compared on, from their trajectories (each on
    its own time grid)."""
    k_p78 = _first_swing(t_p78, p78_pu)
    k_angle = _first_swing(t_angle, angle13_rad)
    k_speed = _first_swing(t_speed, np.abs(omega_g1 - 1.0))
    return {"p78_initial_mw": float(p78_pu[0] * S_BASE_MVA),
            "p78_first_peak_mw": float(p78_pu[k_p78] * S_BASE_MVA),
            "p78_first_peak_t_s": float(t_p78[k_p78]),
            "angle_g1_g3_initial_deg": float(np.degrees(angle13_rad[0])),
            "angle_g1_g3_first_peak_deg": float(np.degrees(angle13_rad[k_angle])),
            "angle_g1_g3_first_peak_t_s": float(t_angle[k_angle]),
            "omega_g1_max_dev_pu": float(omega_g1[k_speed] - 1.0),
            "omega_g1_max_dev_t_s": float(t_speed[k_speed])}


def _ours_trace(plant: TwoAreaPlant, n: int) -> dict:
    """An untimed pass for the sanity figures: run() in chunks, G1's speed after each."""
    g1 = [g.name for g in plant.network.generators].index("G1")
    chunks = -(-n // SAMPLE_STEPS)
    out = np.zeros((n, 3))
    t_speed = np.zeros(chunks)
    omega = np.zeros(chunks)
    plant.reset()
    for c in range(chunks):
        at = c * SAMPLE_STEPS
        steps = min(SAMPLE_STEPS, n - at)
        plant.run(steps, out, at)
        t_speed[c] = (at + steps) * plant.dt
        omega[c] = plant.x[g1 * dyn.N_STATES + dyn.OMEGA]
    k = np.arange(n) * plant.dt
    return swing_summary(k, out[:, 0], k + plant.dt, out[:, 2], t_speed, omega)


def ours(duration_s: float = 20.0, repeats: int = 3, dt: float = 1e-3) -> dict:
    """Our side: plant construction and ``duration_s`` of stepping (reset, then one run()
    call), medians over ``repeats`` after a warm-up plant and run (the numba kernels)."""
    n = round(duration_s / dt)
    out = np.zeros((n, 3))
    plant = textbook_plant(dt)
    plant.run(n, out)  # every kernel it takes, through the fault's edges too
    setup, stepping = [], []
    for _ in range(repeats):
        gc.collect()
        started = time.perf_counter()
        plant = textbook_plant(dt)
        setup.append(time.perf_counter() - started)
        plant.reset()
        gc.collect()
        started = time.perf_counter()
        plant.run(n, out)
        stepping.append(time.perf_counter() - started)
    return {"ours_s": statistics.median(stepping), "ours_setup_s": statistics.median(setup),
            "ours_steps": n, "ours_dt_s": dt, "ours_all_s": stepping,
            "sanity": _ours_trace(plant, n)}


def _import_andes() -> tuple[ModuleType | None, str | None]:
    try:
        andes = importlib.import_module("andes")
    except ImportError as exc:
        return None, f"andes is not installed ({exc}): {INSTALL_HINT}"
    andes.config_logger(stream_level=50)
    return andes, None


def andes_textbook(andes: ModuleType, plant: TwoAreaPlant) -> Any:
    """An ANDES system (set up, no power flow yet) of ``plant``'s network, machines,
    exciters, governors and turbines, with the benchmark's fault."""
    net, m = plant.network, plant.machine
    ss = andes.System(default_config=True, no_output=True)

    def kv(bus: int) -> float:
        return GENERATOR_KV if bus in {g.bus for g in net.generators} else NETWORK_KV

    for bus in net.buses:
        ss.add("Bus", {"idx": bus, "name": str(bus), "Vn": kv(bus)})
    for br in net.branches:
        ss.add("Line", {"idx": br.name, "bus1": br.from_bus, "bus2": br.to_bus, "r": br.r,
                        "x": br.x, "b": br.b, "Vn1": kv(br.from_bus), "Vn2": kv(br.to_bus),
                        "trans": int(kv(br.from_bus) != kv(br.to_bus))})
    for g in net.generators:
        static = {"idx": g.name, "bus": g.bus, "Vn": GENERATOR_KV, "Sn": m.s_mva,
                  "p0": g.p_pu, "v0": g.v_pu}
        if g.slack:
            ss.add("Slack", static | {"a0": math.radians(g.angle_deg)})
        else:
            ss.add("PV", static)
        ss.add("GENROU", {
            "idx": g.name, "bus": g.bus, "gen": g.name, "Sn": m.s_mva, "Vn": GENERATOR_KV,
            "fn": 60.0, "D": m.damping, "M": 2.0 * plant.inertia_s[g.name], "ra": m.ra,
            "xl": m.xl, "xd": m.xd, "xq": m.xq, "xd1": m.xd1, "xq1": m.xq1, "xd2": m.x2,
            "xq2": m.x2, "Td10": m.td01, "Tq10": m.tq01, "Td20": m.td02, "Tq20": m.tq02,
            "S10": 0.0, "S12": 0.0})
        ss.add("EXST1", {"syn": g.name, "TR": m.tr, "VIMAX": 99.0, "VIMIN": -99.0, "TC": m.tc,
                         "TB": m.tb, "KA": m.ka, "TA": 0.0, "VRMAX": m.efd_max,
                         "VRMIN": m.efd_min, "KC": 0.0, "KF": 0.0, "TF": 1.0})
        ss.add("IEEEG1", {"syn": g.name, "K": 1.0 / m.droop, "T1": m.t1, "T2": 0.0,
                          "T3": m.t3, "UO": 99.0, "UC": -99.0, "PMAX": 99.0, "PMIN": -99.0,
                          "T4": m.t4, "K1": m.k2, "K2": 0.0, "T5": m.t5, "K3": m.k3,
                          "K4": 0.0, "T6": m.t6, "K5": m.k4, "K6": 0.0, "T7": 0.05,
                          "K7": 0.0, "K8": 0.0})
    for bus, p in net.load_p.items():
        ss.add("PQ", {"bus": bus, "Vn": NETWORK_KV, "p0": p, "q0": net.load_q.get(bus, 0.0)})
    for bus, b in net.shunt_b.items():
        ss.add("Shunt", {"bus": bus, "Vn": NETWORK_KV, "b": b})
    ss.add("Fault", {"bus": FAULT_BUS, "tf": FAULT_START_S, "tc": FAULT_END_S,
                     "xf": FAULT_IMPEDANCE_PU, "rf": 0.0})
    ss.setup()
    return ss


def andes_shipped(andes: ModuleType) -> Any:
    """ANDES's own Kundur case, its line trip (Toggle) off, the benchmark's fault at its
    bus 8 (there: the area-2 load bus; that system has no tie midpoint)."""
    ss = andes.load(andes.get_case(SHIPPED_CASE), setup=False, no_output=True,
                    default_config=True)
    for k in range(len(ss.Toggle.u.v)):
        ss.Toggle.u.v[k] = 0
    ss.add("Fault", {"bus": FAULT_BUS, "tf": FAULT_START_S, "tc": FAULT_END_S,
                     "xf": FAULT_IMPEDANCE_PU, "rf": 0.0})
    ss.setup()
    return ss


def andes_trace(ss: Any, plant: TwoAreaPlant) -> dict:
    """The sanity figures from an ANDES run of ``andes_textbook``: P78 from its bus voltages
    over the tie circuits at bus 7 (ours: both circuits, at bus 7)."""
    ts = ss.dae.ts
    rows = {b: k for k, b in enumerate(ss.Bus.idx.v)}

    def voltage(bus: int) -> np.ndarray:
        k = rows[bus]
        return ts.y[:, ss.Bus.v.a[k]] * np.exp(1j * ts.y[:, ss.Bus.a.a[k]])

    v7 = voltage(7)
    p78 = np.zeros(ts.t.size)
    for br in plant.network.branches:
        if br.from_bus == 7 and br.to_bus in (8, MIDPOINT_BUS):
            current = (v7 - voltage(br.to_bus)) / complex(br.r, br.x) + v7 * 0.5j * br.b
            p78 += (v7 * np.conj(current)).real
    gens = {g: k for k, g in enumerate(ss.GENROU.idx.v)}
    delta = ts.x[:, ss.GENROU.delta.a]
    angle = delta[:, gens["G1"]] - delta[:, gens["G3"]]
    omega = ts.x[:, ss.GENROU.omega.a[gens["G1"]]]
    return swing_summary(ts.t, p78, ts.t, angle, ts.t, omega)


def _andes_timed(make: Callable[[], Any], duration_s: float, tstep: float | None,
                 repeats: int) -> tuple[dict, Any]:
    """Medians of ``repeats`` fresh systems: setup (build or load, setup, power flow) and
    TDS.run (its initialisation included) at ``tstep`` (None: ANDES's default)."""
    setup, tds = [], []
    ss: Any = None
    for _ in range(repeats):
        gc.collect()
        started = time.perf_counter()
        ss = make()
        ss.PFlow.run()
        setup.append(time.perf_counter() - started)
        ss.TDS.config.no_tqdm = 1
        ss.TDS.config.tf = duration_s
        if tstep is not None:
            ss.TDS.config.tstep = tstep
        gc.collect()
        started = time.perf_counter()
        ss.TDS.run()
        tds.append(time.perf_counter() - started)
    t = ss.dae.ts.t
    return {"tds_s": statistics.median(tds), "setup_s": statistics.median(setup),
            "tstep_s": float(ss.TDS.config.tstep), "steps": int(t.size - 1),
            "completed": bool(ss.exit_code == 0 and abs(t[-1] - duration_s) < 1e-6),
            "power_flow_converged": bool(ss.PFlow.converged), "all_tds_s": tds}, ss


def _warm(make: Callable[[], Any]) -> None:
    """One untimed short run through the fault: ANDES generates or imports its code here."""
    ss = make()
    ss.PFlow.run()
    ss.TDS.config.no_tqdm = 1
    ss.TDS.config.tf = FAULT_END_S + 0.2
    ss.TDS.run()


WHAT = (
    "ours: TwoAreaPlant(condition=None) (the textbook network, no UPFC), fixed-step RK4 at "
    "dt, the network solved at every stage through one precomputed impedance matrix per "
    "topology; ours_s = reset() + one plant.run(n) over the whole duration (numba, kernels "
    "warmed first), ours_setup_s = plant construction (power flow, topologies). ANDES: the "
    "same network, loads, shunts, dispatch and machine data built in memory as GENROU + "
    "EXST1 + IEEEG1 (its power flow then matches ours), PQ loads as constant impedance (ANDES "
    "default, as ours), implicit trapezoid with Newton at a fixed step plus the fault edges; "
    "andes_tds_s = TDS.run (its initialisation included) at ANDES's default step (the "
    "headline ratio), andes_setup_s = System build + setup + PFlow; a first untimed run in "
    "this process does ANDES's code generation/import. Model differences: our 6th-order "
    "Sauer-Pai subtransient machine against GENROU (the PSS/E flux model, xl = 0.2), both "
    "unsaturated; our ST1A (TR lag, TC/TB lead-lag, KA, efd clipped at +-9) against EXST1 with "
    "TA = 0, KC = KF = 0 (ANDES applies EXST1's output limit to the KF feedback path, so no "
    "limit acts; efd stays near 3 here); our two governor lags and tandem reheat turbine "
    "against IEEEG1 with T2 = 0, K1/K3/K5 = Table III's K2/K3/K4, rate and gate limits at "
    "+-99 (none in ours); the bolted fault is a 1e-5 pu shunt (ours resistive, ANDES's "
    "reactive). shipped_case: ANDES's own kundur_full, a modified 10-bus system (loads "
    "1159/1575 MW, 3 tie circuits, EXDC2 + TGOV1), timed only for scale.")


def andes_ratio(duration_s: float = 20.0, repeats: int = 3, dt: float = 1e-3, *,
                fine_repeats: int = 1, shipped: bool = True) -> dict:
    """ANDES's TDS wall time over ours on the textbook system with the bus-8 fault.

    ``fine_repeats`` runs of ANDES at tstep = dt as well (0: skip; about 5 ms a step on the
    2-core VM, so 100 s for 20 s at 1 ms); ``shipped`` also times ANDES's own Kundur case.
    Without ANDES: available False and the reason, our side still measured."""
    if not (duration_s > FAULT_END_S and math.isfinite(duration_s)):
        raise ValueError(f"duration_s must run past the fault ({FAULT_END_S:.4f} s), "
                         f"got {duration_s}")
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive time step, got {dt}")
    if repeats < 1 or fine_repeats < 0:
        raise ValueError(f"repeats must be >= 1 and fine_repeats >= 0, got {repeats}, "
                         f"{fine_repeats}")
    mine = ours(duration_s, repeats, dt)
    result: dict[str, Any] = {
        "available": False, "reason": None, "andes_version": None,
        "case": "in memory: emulator.network.kundur_network() and two_area.MachineModel as "
                "ANDES Bus/Line/PV/Slack/PQ/Shunt/GENROU/EXST1/IEEEG1/Fault (no case file)",
        "fault": f"3-phase bolted, bus {FAULT_BUS}, {FAULT_START_S} s to {FAULT_END_S:.4f} s",
        "duration_s": duration_s, "repeats": repeats,
        "andes_tds_s": None, "andes_setup_s": None, "andes_step_s": None, "andes_steps": None,
        "andes_completed": None, "andes_power_flow_converged": None, "andes_all_tds_s": None,
        "ours_s": mine["ours_s"], "ours_setup_s": mine["ours_setup_s"],
        "ours_dt_s": dt, "ours_steps": mine["ours_steps"], "ours_all_s": mine["ours_all_s"],
        "ratio": None, "ratio_config": "ANDES at its default TDS step against ours at dt",
        "andes_fine": None, "shipped_case": None, "what": WHAT,
        "sanity": {"ours": mine["sanity"], "andes": None, "andes_fine": None}}
    andes, reason = _import_andes()
    if andes is None:
        result["reason"] = reason
        return result
    result["available"] = True
    result["andes_version"] = str(andes.__version__)
    plant = textbook_plant(dt)

    def make() -> Any:
        return andes_textbook(andes, plant)

    _warm(make)
    default, ss = _andes_timed(make, duration_s, None, repeats)
    result.update({"andes_tds_s": default["tds_s"], "andes_setup_s": default["setup_s"],
                   "andes_step_s": default["tstep_s"], "andes_steps": default["steps"],
                   "andes_completed": default["completed"],
                   "andes_power_flow_converged": default["power_flow_converged"],
                   "andes_all_tds_s": default["all_tds_s"],
                   "ratio": default["tds_s"] / mine["ours_s"]})
    result["sanity"]["andes"] = andes_trace(ss, plant)
    del ss
    if fine_repeats:
        fine, ss = _andes_timed(make, duration_s, dt, fine_repeats)
        result["andes_fine"] = fine | {"ratio": fine["tds_s"] / mine["ours_s"]}
        result["sanity"]["andes_fine"] = andes_trace(ss, plant)
        del ss
    if shipped:
        def load() -> Any:
            return andes_shipped(andes)

        _warm(load)
        case, _ = _andes_timed(load, duration_s, None, repeats)
        result["shipped_case"] = case | {"case": SHIPPED_CASE,
                                         "ratio": case["tds_s"] / mine["ours_s"]}
    return result

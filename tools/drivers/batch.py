"""Batch runs of the two-area system: plant and (for pi+st and its variants, or a law) the
add-on in the one closed loop (``tools.drivers.stepping.ClosedLoop``: ARCHITECTURE, batch
mode), every step recorded (``COLUMNS``) and summarised, as fast as the machine allows."""

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bridge.delay import DelayOptions
from bridge.entities import BATCH, legends
from bridge.recording import save_columns
from bridge.settings import PLANT_WITH_ADDON, parse_setting
from bridge.wire import ADDON_VARIANTS, CONTROL_STATUS, LAYOUT_TWO_AREA
from controller.addon import SelfTuningAddon
from controller.laws import Addon, GuardedLaw, guarded
from controller.profiles import make_addon
from controller.self_tuning import SelfTuningController
from emulator import dynamics as dyn
from emulator.scenarios import Scenario
from emulator.two_area import MachineModel, TwoAreaPlant, UpfcModel, plant_setting
from tools.drivers.stepping import ClosedLoop

COLUMNS = ("t", "p78_mw", "q78_mvar", "p_line_mw", "q_line_mvar", "v7_pu", "v_dc_pu", "m_se",
           "delta_m_se", "m_sh", "delta_sh", "omega_g1", "omega_g2", "omega_g3", "omega_g4",
           "alpha", "status", "mode_hz", "mode_damping", "validity", "validity_identifier")
"""The plant and add-on columns of every run (NaN without an add-on; the add-on's held
between its samples): alpha, its status code (``bridge.wire.CONTROL_STATUS``), the frequency
and damping ratio of the mode its law works on, and the validity scores of its model in
service and of its identifier's estimate. An add-on run then adds the identified parameters
(``a1`` .. ``a_n``, ``b1`` .. ``b_n``)."""
SATURATED = 0.549
"""|u| at or above this counts as saturated (the limit is 0.55)."""
COLUMN = {name: k for k, name in enumerate(COLUMNS)}
"""Each column's index: code addresses columns by name, never by position."""
FLOWS = slice(COLUMN["p78_mw"], COLUMN["q_line_mvar"] + 1)
"""P78, Q78 and the UPFC line's P and Q: the plant's ``alg`` order (``A_P78 .. A_QLINE``)."""
SPEEDS = slice(COLUMN["omega_g1"], COLUMN["omega_g4"] + 1)
RECORDED = ("t", "p78", "q78", "p_line", "q_line", "v7", "v_dc", "m_se", "u", "m_sh",
            "delta_sh", "omega_G1", "omega_G2", "omega_G3", "omega_G4")
"""The plant's names (``TwoAreaPlant.recording``) of COLUMNS up to alpha, which its run
records (the flows then in MW)."""


@dataclass
class SimulationResult:
    scenario: Scenario
    setting: str
    dt: float
    data: np.ndarray
    """One row per step, ``columns``."""
    wall_s: float
    summary: dict
    columns: tuple[str, ...] = COLUMNS
    model: dict | None = None
    """The self-tuning add-on's model in service at the end (for ``--model-out``)."""
    law_state_space: tuple | None = None
    """The law's small-signal form at the end of the run, when it has one
    (``controller.laws.Law``): what the closed-loop eigenvalues are computed with."""

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


def make_plant(scenario: Scenario, setting: str, dt: float = 1e-3,
               load_model: str = "impedance", saturation: bool = False,
               upfc: UpfcModel | None = None) -> TwoAreaPlant:
    """The plant of ``scenario``: its condition, events and ambient excitation, the chosen
    models and gains."""
    return TwoAreaPlant(scenario.condition, plant_setting(setting), dt, events=scenario.events,
                        machine=MachineModel(saturation=saturation), upfc=upfc,
                        load_model=load_model, ambient=scenario.ambient)


def simulate(scenario: Scenario, setting: str = "pi", dt: float = 1e-3,
             duration: float | None = None, plant: TwoAreaPlant | None = None,
             st_params: dict | None = None, delay_s: float = 0.0, jitter_s: float = 0.0,
             delay_seed: int = 1, meas_delay_s: float = 0.0, meas_jitter_s: float = 0.0,
             addon_model: dict | None = None, law: GuardedLaw | None = None,
             loss: float = 0.0, meas_loss: float = 0.0) -> SimulationResult:
    """Run ``scenario`` under ``setting`` (none, pi, an add-on variant of
    ``controller.profiles.ADDON_VARIANTS``, or pi+LAW: ``controller.laws``); the plant may be
    passed in already built.
    ``st_params`` override the add-on's parameters, ``addon_model`` starts pi+st warm.
    ``delay_s`` (+ up to ``jitter_s``) delays each add-on control on its way to the plant,
    ``meas_delay_s`` (+ ``meas_jitter_s``) each measurement on its way to the add-on, and
    ``loss`` / ``meas_loss`` lose a share of either, as the emulator's ``--delay``,
    ``--meas-delay``, ``--loss`` and ``--meas-loss`` do (bridge.delay). ``law`` (with ``pi``)
    is a plug-in law behind its guard (``controller.laws``) as the add-on."""
    duration = scenario.duration_s if duration is None else duration
    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration}")
    if setting in ADDON_VARIANTS and scenario.condition is None:
        raise ValueError("the textbook system has no UPFC: use --controller none")
    late = [e.start_s for e in scenario.events if e.start_s >= duration]
    if late:
        raise ValueError(f"{scenario.name}: an event starts at {late[0]} s, not before the end "
                         f"of a {duration} s run")
    parsed = parse_setting(setting, warm=False)
    if law is None and parsed.law is not None:
        law = guarded(parsed.law)
    elif law is not None and setting != "pi":
        raise ValueError(f"a law is the add-on of the pi setting, got {setting!r} with it")
    plant = (make_plant(scenario, PLANT_WITH_ADDON if law else setting, dt) if plant is None
             else plant)
    plant.reset()
    n = round(duration / dt)
    ctl: Addon | None = None
    columns: tuple[str, ...] = COLUMNS
    if setting in ADDON_VARIANTS:
        ctl = make_addon(LAYOUT_TWO_AREA, setting, st_params, addon_model)
        columns += tuple(ctl.theta_names)
    elif law is not None:
        ctl = law
    data = np.full((n, len(columns)), np.nan)
    addon = np.full(len(columns) - COLUMN["alpha"], np.nan)
    p78_col, g1_col = COLUMN["p78_mw"], COLUMN["omega_g1"]
    addon_cols = slice(COLUMN["alpha"], None)
    recorded = plant.recording(RECORDED)
    events: list[dict] = []

    def sampled(k: int, _inputs: tuple, _u: float) -> None:
        assert ctl is not None
        status = ctl.status_code
        if not events or events[-1]["code"] != status:
            events.append({"t": k * dt, "code": status, "status": CONTROL_STATUS[status]})
        addon[:] = (ctl.alpha, status, *ctl.mode, *ctl.validity, *ctl.theta)

    def accept(first: int, stop: int) -> bool:
        """Scale and complete the rows just recorded; False once the run has diverged (P78
        not finite or G1 20 % off speed: the run stops at that row)."""
        nonlocal data
        rows = data[first:stop]
        rows[:, FLOWS] *= 100.0
        if ctl is not None:
            rows[:, addon_cols] = addon
        bad = ~np.isfinite(rows[:, p78_col]) | (np.abs(rows[:, g1_col] - 1.0) > 0.2)
        if bad.any():
            data = data[: first + int(np.argmax(bad)) + 1]
            return False
        return True

    _warm_up(plant, ctl, recorded)
    link = DelayOptions(delay=delay_s, delay_jitter=jitter_s, delay_seed=delay_seed,
                        meas_delay=meas_delay_s, meas_delay_jitter=meas_jitter_s, loss=loss,
                        meas_loss=meas_loss)
    control_line, measurement_line = link.lines(dt)
    loop = ClosedLoop(plant, ctl, data, columns=recorded, control_line=control_line,
                      measurement_line=measurement_line,
                      sampled=sampled if ctl is not None else None, stretch=n)
    started = time.perf_counter()
    loop.run(n, accept)
    wall = time.perf_counter() - started
    model = ctl.model() if isinstance(ctl, SelfTuningAddon) and ctl.in_service else None
    small_signal = getattr(ctl.law if isinstance(ctl, GuardedLaw) else ctl, "state_space",
                           None)
    result = SimulationResult(scenario, setting, dt, data, wall, {}, columns, model,
                              small_signal() if small_signal is not None else None)
    result.summary = {**summarise(result, n, ctl, events),
                      **link.report(control_line, measurement_line)}
    return result


def _warm_up(plant: TwoAreaPlant, ctl: Addon | None, recorded: np.ndarray) -> None:
    """Load (or compile) every kernel the loop calls, so wall_s times the loop alone."""
    scratch = np.empty((1, len(recorded)))
    plant.run(1, scratch, 0, recorded)
    plant.step()
    dyn.record_step(recorded, plant.alg, plant.x, plant.time, plant.dt, scratch, 0)
    plant.measurement()
    plant.reset()
    if isinstance(ctl, SelfTuningAddon | SelfTuningController):
        type(ctl)().step(0.0)


def summarise(result: SimulationResult, n_planned: int, ctl, events: list[dict]) -> dict:
    t = result.column("t")
    p78 = result.column("p78_mw")
    completed = len(t) == n_planned
    last = t >= t[-1] - 5.0
    first = (t >= 1.5) & (t < 6.5)
    swing_first = float(np.ptp(p78[first])) if first.any() else float("nan")
    swing_last = float(np.ptp(p78[last]))
    windows = [float(np.ptp(p78[(t >= a) & (t < a + 5.0)]))
               for a in np.arange(1.5, t[-1] - 4.999, 5.0)]
    summary = {
        "scenario": result.scenario.name,
        "controller": result.setting,
        "dt": result.dt,
        "steps": len(t),
        "duration_s": float(len(t) * result.dt),
        "completed": bool(completed),
        "wall_s": result.wall_s,
        "real_time_factor": float(len(t) * result.dt / result.wall_s),
        "p78_initial_mw": float(p78[0]),
        "p78_final_mw": float(p78[-1]),
        "p78_swing_first_5s_mw": swing_first,
        "p78_swing_last_5s_mw": swing_last,
        "p78_swing_by_5s_window_mw": windows,
        "max_speed_deviation": float(np.max(np.abs(result.data[:, SPEEDS] - 1.0))),
        "max_abs_delta_m_se": float(np.max(np.abs(result.column("delta_m_se")))),
        **_fig13_and_effort(result, t),
    }
    if ctl is not None:
        summary["st_counters"] = ctl.counters
        summary["addon_events"] = events
        alpha = result.column("alpha")
        summary["alpha_range"] = ([float(np.nanmin(alpha)), float(np.nanmax(alpha))]
                                  if np.isfinite(alpha).any() else None)
        freq, damping = ctl.mode
        summary["addon_mode"] = {"freq_hz": float(freq), "damping_ratio": float(damping)}
        if isinstance(ctl, SelfTuningAddon):
            summary["largest_step"] = ctl.largest_step
            freq, damping = ctl.identified_mode
            summary["addon_identified_mode"] = {"freq_hz": float(freq),
                                                "damping_ratio": float(damping)}
    return summary


def _fig13_and_effort(result: SimulationResult, t: np.ndarray) -> dict:
    """The paper's Fig. 13 figures of merit (the shunt bus voltage held within 0.05 pu, the
    DC link regulated) and the add-on's control effort, over the run and from the end of the
    last disturbance on."""
    after = t >= result.scenario.disturbance_end_s(float(t[-1]))
    v7, v_dc, u = (result.column(name) for name in ("v7_pu", "v_dc_pu", "delta_m_se"))

    def largest(x: np.ndarray) -> float:
        return float(np.max(np.abs(x))) if x.size else float("nan")

    return {"fig13": {"v7_max_dev_pu": largest(v7 - v7[0]),
                      "v7_max_dev_after_pu": largest(v7[after] - v7[0]),
                      "v_dc_max_dev_pu": largest(v_dc - 1.0),
                      "v_dc_max_dev_after_pu": largest(v_dc[after] - 1.0)},
            "control_effort": {"u_max_abs": largest(u), "u_rms": float(np.sqrt(np.mean(u * u))),
                               "saturated_share": float(np.mean(np.abs(u) >= SATURATED)),
                               "u_rms_after": float(np.sqrt(np.mean(u[after] ** 2)))
                               if after.any() else float("nan")}}


def write_outputs(result: SimulationResult, out: Path) -> dict[str, Path]:
    """run.csv, run.rrd and run.json (the summary) in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / "run.csv", "rrd": out / "run.rrd", "json": out / "run.json"}
    np.savetxt(paths["csv"], result.data, delimiter=",", header=",".join(result.columns),
               comments="", fmt="%.9g")
    paths["json"].write_text(json.dumps(result.summary, indent=2) + "\n")
    col = result.column
    save_columns(paths["rrd"], f"{result.scenario.name}-{result.setting}", col("t"), {
        "plant/output": np.column_stack([col("p78_mw"), col("p_line_mw")]),
        "plant/m_se": np.column_stack([col("m_se"), col("delta_m_se")]),
        "plant/voltages": np.column_stack([col("v7_pu"), col("v_dc_pu")]),
        "plant/speeds": result.data[:, SPEEDS],
        "controller/alpha": col("alpha"),
        "controller/mode": np.column_stack([col("mode_hz"), 100.0 * col("mode_damping")]),
        "controller/validity": np.column_stack([col("validity"),
                                                col("validity_identifier")]),
        "controller/status": col("status"),
        **({"controller/theta": result.data[:, len(COLUMNS):]}
           if len(result.columns) > len(COLUMNS) else {}),
    }, names={**legends(BATCH), "controller/theta": list(result.columns[len(COLUMNS):])},
        notes=[(e["t"], "events/controller", f"add-on: {e['status']}")
               for e in result.summary.get("addon_events", [])])
    return paths

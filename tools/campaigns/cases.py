"""One campaign case run and measured: in batch (the one closed loop, on a study worker), or
as the emulator and controller processes in lockstep or real time (``tools.drivers.pair``),
the figures the criteria judge read from the same signals either way.

A case's row is its identity, a status (``ok``; ``lost``: the run lost synchronism;
``skipped``: not applicable, with the reason; ``error``: it could not run, with the reason)
and its figures, plus P78 and u at 50 Hz for the report's figures.
"""

import json
import math
import os
import socket
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from bridge.settings import parse_setting
from controller.laws import guarded
from controller.profiles import WARM_MODEL_FILES, warm_model
from emulator.power_flow import PowerFlowError
from emulator.scenarios import parse_scenario
from tools.analysis.ringdown import (
    INTER_AREA_BAND_HZ,
    WINDOW_DELAY_S,
    RingdownError,
    analyse,
    dominant_mode,
)
from tools.campaigns.spec import Case
from tools.drivers.batch import SATURATED, simulate
from tools.studies.engine import package_version

SIGNAL_EVERY_S = 0.02
"""The report's signals: one sample per control period."""
SETTLING_BAND = 0.1
"""Settled: P78 within this share of its largest deviation after the disturbance."""
REALTIME_FLAGS = ("--rt-priority", "80", "--mlock")
"""A real-time case's processes: SCHED_FIFO 80 and memory locked, each pinned to a core of
its own, as ``make demo`` runs (refused without the privileges: the run warns and goes on)."""
FIGURES = ("freq_hz", "damping_ratio", "p78_rms_mw", "settling_s", "saturated_share",
           "control_effort", "law_failures")


def controller_process(setting: str) -> bool:
    """Whether ``setting`` has a law for a controller process to run (pi alone has none)."""
    return parse_setting(setting).acts


def warm_start(setting: str) -> str | None:
    """The add-on variant a campaign starts warm from its packaged condition-II
    commissioning (``pi+st``, ``pi+st-frozen``), else None: a campaign judges a law in
    service, not its 40 s of probing."""
    addon = parse_setting(setting).addon
    return addon if addon in WARM_MODEL_FILES else None


def measure(t: np.ndarray, p78_mw: np.ndarray, u: np.ndarray, disturbance_end_s: float
            ) -> dict[str, Any]:
    """The figures of one run's P78 (MW) and add-on input u over its analysis window (from
    ``WINDOW_DELAY_S`` after the disturbance to the end), as the studies read them."""
    start = disturbance_end_s + WINDOW_DELAY_S
    window = t >= start
    after = t >= disturbance_end_s
    deviation = np.abs(p78_mw[after] - p78_mw[-1])
    outside = np.flatnonzero(deviation > SETTLING_BAND * deviation.max()) \
        if deviation.size and deviation.max() > 0 else np.zeros(0, int)
    last_out = t[after][outside[-1]] if outside.size else disturbance_end_s
    settled = not outside.size or last_out < t[-1] - 1.0
    row: dict[str, Any] = {
        "p78_rms_mw": float(np.sqrt(np.mean((p78_mw[window] - p78_mw[-1]) ** 2))),
        "settling_s": float(last_out - disturbance_end_s) if settled else math.inf,
        "saturated_share": float(np.mean(np.abs(u[window]) >= SATURATED)),
        "control_effort": float(np.sqrt(np.mean(u[after] ** 2))),
        "freq_hz": None, "damping_ratio": None, "snr_db": None, "note": ""}
    try:
        fit = analyse(t, p78_mw, start=start, end=float(t[-1]))
        mode = dominant_mode(fit, *INTER_AREA_BAND_HZ)
    except RingdownError as exc:
        row["note"] = f"no mode estimate: {exc}"
        return row
    row.update(freq_hz=mode.freq_hz, damping_ratio=mode.damping_ratio, snr_db=fit.snr_db)
    return row


def signals(t: np.ndarray, p78_mw: np.ndarray, u: np.ndarray) -> dict[str, list[float]]:
    every = max(1, round(SIGNAL_EVERY_S / float(t[1] - t[0]))) if t.size > 1 else 1
    return {"t": [round(float(v), 4) for v in t[::every]],
            "p78_mw": [round(float(v), 4) for v in p78_mw[::every]],
            "u": [round(float(v), 6) for v in u[::every]]}


def run_case(task: dict[str, Any]) -> dict[str, Any]:
    """One case's row (runs on a worker for batch cases): every failure is a row with its
    reason. ``task``: case, setting, law_params, key, and for the processes' modes the
    folder and the floor."""
    case: Case = task["case"]
    started = time.perf_counter()
    row: dict[str, Any] = {"key": task["key"], "case": case.name, "mode": case.mode,
                           "point": case.point.name, "disturbance": case.disturbance,
                           "impairment": case.impairment.name, "setting": task["setting"],
                           "status": "ok", "reason": "", "worker":
                           f"{socket.gethostname()}:{os.getpid()}",
                           "version": package_version(), **dict.fromkeys(FIGURES)}
    try:
        if case.mode == "batch":
            _batch(case, task["setting"], task["law_params"], row)
        elif not controller_process(task["setting"]):
            row.update(status="skipped", reason=f"{task['setting']} has no law for a "
                                                f"controller process ({case.mode} is batch)")
        else:
            _pair(case, task["setting"], task["law_params"], Path(task["folder"]),
                  task.get("floor"), row)
    except PowerFlowError as exc:
        row.update(status="skipped", reason=f"no power-flow solution at {case.point.name}: "
                                            f"{exc}")
    except Exception as exc:  # a case that cannot run is a row, whatever the cause
        row.update(status="error", reason=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - started
    return row


def _batch(case: Case, setting: str, law_params: dict, row: dict) -> None:
    scenario = parse_scenario(case.scenario())
    parsed = parse_setting(setting)
    law = guarded(parsed.law, law_params) if parsed.law is not None else None
    warm = warm_start(setting)
    imp = case.impairment
    result = simulate(scenario, "pi" if law is not None else (parsed.addon or setting),
                      duration=case.duration_s, law=law, delay_s=imp.delay_s,
                      jitter_s=imp.delay_jitter_s, delay_seed=imp.seed,
                      meas_delay_s=imp.meas_delay_s, meas_jitter_s=imp.meas_delay_jitter_s,
                      loss=imp.loss, meas_loss=imp.meas_loss,
                      addon_model=warm_model(warm) if warm else None)
    t, p78, u = result.column("t"), result.column("p78_mw"), result.column("delta_m_se")
    counters = result.summary.get("st_counters") or {}
    _measured(row, t, p78, u, scenario.disturbance_end_s(float(t[-1])),
              completed=bool(result.summary["completed"]),
              failures=sum((counters.get("law_failures") or {}).values()))


def _measured(row: dict, t: np.ndarray, p78: np.ndarray, u: np.ndarray, end_s: float,
              completed: bool, failures: int) -> None:
    row["signals"] = signals(t, p78, u)
    row["law_failures"] = failures
    if not completed:
        row.update(status="lost", reason=f"lost synchronism by t = {t[-1]:.2f} s")
        return
    row.update(measure(t, p78, u, end_s))


def pair_flags(case: Case, setting: str, law_params: dict) -> tuple[list[str], list[str]]:
    """(emulator flags, controller flags) of the case's impairments and law, as
    ``upfc-hil run`` gives them to its two processes."""
    imp = case.impairment
    emulator = ["--controller", "pi+st", "--delay", f"{imp.delay_s:g}",
                "--delay-jitter", f"{imp.delay_jitter_s:g}", "--delay-seed", str(imp.seed),
                "--meas-delay", f"{imp.meas_delay_s:g}",
                "--meas-delay-jitter", f"{imp.meas_delay_jitter_s:g}",
                "--loss", f"{imp.loss:g}", "--meas-loss", f"{imp.meas_loss:g}"]
    parsed = parse_setting(setting)
    if parsed.law is not None:
        controller = ["--law", parsed.law, *(f"--law-param={k}={json.dumps(v)}"
                                             for k, v in law_params.items())]
    else:
        assert parsed.addon is not None
        controller = ["--addon", parsed.addon]
        warm = warm_start(setting)
        if warm:
            model = resources.files("controller").joinpath("data", WARM_MODEL_FILES[warm])
            controller += ["--model-in", str(model)]
    return emulator, controller


def _pair(case: Case, setting: str, law_params: dict, folder: Path, floor: dict | None,
          row: dict) -> None:
    from bridge.run_folder import load_run_summary, load_stats, read_trajectory
    from tools.drivers.pair import run_pair

    folder.mkdir(parents=True, exist_ok=True)
    scenario_file = folder / "scenario.json"
    scenario_file.write_text(json.dumps(case.scenario(), indent=2) + "\n")
    emulator, controller = pair_flags(case, setting, law_params)
    if case.mode == "realtime":  # paced as the floor it is judged against was measured
        emulator += [*REALTIME_FLAGS, "--cpu", "0"]
        controller += [*REALTIME_FLAGS, "--cpu", "1"]
    code = run_pair(str(scenario_file), case.duration_s, folder, case.mode, emulator,
                    controller, quiet=True, floor=floor)
    row["folder"] = str(folder)
    summary = load_run_summary(folder) or {}
    verdict = summary.get("verdict") or {}
    row["verdict"] = verdict.get("line")
    if code != 0:
        row.update(status="error", reason=f"the pair exited with {summary.get('exit_codes')}: "
                                          f"{verdict.get('line')}")
        return
    stats = load_stats(folder)
    trajectory = read_trajectory(folder)
    t = trajectory.column("t")
    p78 = 100.0 * trajectory.column("p78")
    u = trajectory.column("u")
    counters = (stats.get("controller", {}).get("controller") or {}).get("counters") or {}
    scenario = parse_scenario(case.scenario())
    if t.size == 0 or t[-1] < case.duration_s - 0.1:
        row.update(status="error", reason=f"the run's trajectory ends at "
                                          f"{t[-1] if t.size else 0:.2f} s of "
                                          f"{case.duration_s:g} s")
        return
    speed = trajectory.column("omega_G1")
    synchronous = bool(np.isfinite(p78).all() and np.all(np.abs(speed - 1.0) <= 0.2))
    _measured(row, t, p78, u, scenario.disturbance_end_s(float(t[-1])), synchronous,
              sum((counters.get("law_failures") or {}).values()))
    if case.mode == "realtime":
        row["timing"] = {"judged": verdict.get("timing_judged", False),
                         "note": verdict.get("timing_note", ""),
                         "figures": verdict.get("figures", {})}

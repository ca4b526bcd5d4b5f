"""Batch runs of the studies: one picklable run description, its Table II row (the
inter-area mode of P78 by the matrix pencil over a window after the disturbance), run on the
study engine (Dask: the cores, or a cluster)."""

import csv
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from bridge.wire import SAMPLE_TIME_S
from controller.profiles import warm_model
from emulator.scenarios import CONDITIONS, Scenario, load_scenario
from emulator.two_area import UpfcModel
from tools.analysis.closed_loop import (
    closed_loop,
    damping_ratio,
    discrete_plant,
    inter_area,
    linearise,
    spectral_radius,
)
from tools.analysis.ringdown import (
    INTER_AREA_BAND_HZ,
    WINDOW_DELAY_S,
    RingdownError,
    analyse,
    dominant_mode,
)
from tools.drivers.batch import SimulationResult, make_plant, simulate, write_outputs
from tools.studies.engine import EMBEDDED, EngineSpec, run_on_engine

DEFAULT_DURATION_S = 20.0
ORDER_MARGIN = 0.001
"""A setting beats another only by more than 0.1 percentage point of damping: closer than that
is within what the window and model order move the estimate."""


@dataclass(frozen=True)
class StudyRun:
    """One batch run of a study, picklable for a worker process."""

    scenario: str
    setting: str
    """none, pi or an add-on variant (bridge.wire.ADDON_VARIANTS)."""
    label: str
    """The study column it fills (the setting, or ``pi-tuned``)."""
    duration_s: float = DEFAULT_DURATION_S
    dt: float = 1e-3
    gains: tuple[tuple[str, float], ...] = ()
    """UpfcModel overrides as (name, value) pairs."""
    st_params: tuple[tuple[str, object], ...] = ()
    """SelfTuningController overrides as (name, value) pairs."""
    out: str | None = None
    """Folder for run.csv, run.rrd, run.json; None writes nothing."""
    delay_s: float = 0.0
    """Added transport delay of the add-on's controls (bridge.delay)."""
    meas_delay_s: float = 0.0
    """... and of the measurements on their way to it."""
    warm: bool = False
    """A self-tuning add-on (pi+st, pi+st-frozen) starts warm from its packaged condition-II
    commissioning (``warm_model``)."""


def analysis_window(scenario: Scenario, last_sample_s: float) -> tuple[float, float]:
    """From WINDOW_DELAY_S after the last disturbance is over (a line out for good counts
    from its start) to the run's last sample."""
    return scenario.disturbance_end_s(last_sample_s) + WINDOW_DELAY_S, last_sample_s


def upfc_model(gains: Iterable[tuple[str, float]] = ()) -> UpfcModel:
    """The default UPFC with some PI gains replaced (names checked)."""
    overrides = dict(gains)
    known = {f.name for f in fields(UpfcModel)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown UPFC parameters {unknown}; known: {sorted(known)}")
    return UpfcModel(**overrides)


def study_row(run: StudyRun) -> dict:
    """Simulate one study run (writing its folder when asked) and estimate its mode; runs in
    a worker process, so only the row travels back."""
    scenario = load_scenario(run.scenario)
    plant = make_plant(scenario, run.setting, run.dt, upfc=upfc_model(run.gains))
    result = simulate(scenario, run.setting, dt=run.dt, duration=run.duration_s, plant=plant,
                      st_params=dict(run.st_params), delay_s=run.delay_s,
                      meas_delay_s=run.meas_delay_s,
                      addon_model=warm_model(run.setting) if run.warm else None)
    if run.out is not None:
        write_outputs(result, Path(run.out))
    return inter_area_row(run, scenario, result)


def inter_area_row(run: StudyRun, scenario: Scenario, result: SimulationResult) -> dict:
    """The Table II row of one run: the dominant mode of P78 in the inter-area band."""
    condition, _, disturbance = run.scenario.partition("-")
    t = result.column("t")
    start, end = analysis_window(scenario, float(t[-1]))
    p78 = result.column("p78_mw")
    window = (t >= start) & (t <= end)
    row = {"condition": condition, "disturbance": disturbance, "setting": run.label,
           "freq_hz": None, "damping_ratio": None, "amplitude_mw": None, "snr_db": None,
           "window_s": [start, end],
           "p78_rms_mw": float(np.sqrt(np.mean((p78[window] - p78[-1]) ** 2))),
           "completed": bool(result.summary["completed"]), "wall_s": result.wall_s,
           "note": "", "alpha_range": result.summary.get("alpha_range"),
           "law_mode": result.summary.get("addon_mode"),
           "identified_mode": result.summary.get("addon_identified_mode",
                                                 result.summary.get("addon_mode")),
           "fig13": result.summary["fig13"], "control_effort": result.summary["control_effort"],
           "counters": result.summary.get("st_counters"),
           "largest_step": result.summary.get("largest_step"),
           "closed_loop": _closed_loop(condition, run, result)}
    if not row["completed"]:
        row["note"] = "the run lost synchronism before its end"
        return row
    try:
        fit = analyse(t, p78, start=start, end=end)
        mode = dominant_mode(fit, *INTER_AREA_BAND_HZ)
    except RingdownError as exc:
        row["note"] = str(exc)
        return row
    row.update(freq_hz=mode.freq_hz, damping_ratio=mode.damping_ratio,
               amplitude_mw=mode.amplitude, snr_db=fit.snr_db)
    return row


def _closed_loop(condition: str, run: StudyRun, result: SimulationResult) -> dict | None:
    """The inter-area eigenvalue of the linearised plant closed with the law as it stood at the
    end of the run (its small-signal form), for the Table I conditions at the default gains."""
    if result.law_state_space is None or run.gains or condition not in CONDITIONS:
        return None
    lin = linearise(condition)
    z = closed_loop(lin, discrete_plant(lin, SAMPLE_TIME_S), result.law_state_space)
    s = inter_area(z, lin, SAMPLE_TIME_S)
    return {"freq_hz": abs(s.imag) / (2 * np.pi), "damping_ratio": damping_ratio(s),
            "max_abs_z": spectral_radius(z)}


def run_all(runs: Sequence[StudyRun], engine: EngineSpec = EMBEDDED) -> list[dict]:
    """Rows of ``runs`` in order, computed on the study engine (``tools.studies.engine``)."""
    return run_on_engine(study_row, runs, f"{len(runs)} batch runs", engine)


def write_csv(rows: list[dict], path: Path) -> None:
    keys = ["condition", "disturbance", "setting", "freq_hz", "damping_ratio", "amplitude_mw",
            "snr_db", "p78_rms_mw", "completed", "wall_s", "note"]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def yes_no(ok: bool) -> str:
    return "yes" if ok else "no"

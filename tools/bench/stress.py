"""``upfc-hil bench --stress``: the HIL cases on a busy machine.

A CPU hog on every core (``tools.bench.busy``, bounded, started before each run and stopped
after it, by PID) while ``upfc-hil run`` drives the SISO plant and I-A in real time, at the
default settings (what ``make demo`` uses) and with ``--rt-priority 80 --pin --mlock``. What
each run must show on any machine: it reaches its end; the SISO controller answers (nearly)
every sample and y stays bounded; I-A's P78 stays within the batch run's range widened by
20 %. Timing figures (overruns, re-anchors, watchdog trips) are reported, not judged.
"""

import os
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from bridge.run_folder import Trajectory, load_stats, read_trajectory
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.drivers.pair import run_pair

_RT = ["--rt-priority", "80", "--mlock"]
SETTINGS = {"default": ([], []), "rt": ([*_RT, "--cpu", "0"], [*_RT, "--cpu", "1"])}
"""(emulator flags, controller flags) per setting: ``rt`` is ``upfc-hil run --rt-priority 80
--pin --mlock``."""
ANSWERED_TARGET = 0.95
"""Share of the SISO plant's samples the controller must answer in time."""
RANGE_MARGIN = 0.2
"""I-A's P78 must stay within the batch run's range widened by this share of its span."""


@contextmanager
def cpu_hogs(seconds: float):
    """One busy process per core for at most ``seconds``; stopped on the way out."""
    hogs = [subprocess.Popen([sys.executable, "-m", "tools.bench.busy", str(cpu),
                              str(seconds)]) for cpu in sorted(os.sched_getaffinity(0))]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def _siso_figures(trajectory: Trajectory, emulator: dict) -> dict:
    y = trajectory.column("y")
    answers = emulator.get("answers", {})
    samples = max(1, emulator["steps"])
    answered = answers.get("answered", 0) / samples
    finite = bool(np.isfinite(y).all())
    bounded = finite and float(np.abs(y).max()) < 1.0
    return {"answered_share": answered, "max_abs_y": float(np.abs(y).max()) if finite else None,
            "tracking_rms": float(np.sqrt(np.mean((y - trajectory.column("y_ref")) ** 2)))
            if finite else None,
            "holds": bool(bounded and answered >= ANSWERED_TARGET)}


def _upfc_figures(trajectory: Trajectory, duration: float, controller: str) -> dict:
    p78 = 100.0 * trajectory.column("p78")
    batch = simulate(builtin("I-A"), controller, duration=duration).column("p78_mw")
    lo, hi = float(batch.min()), float(batch.max())
    widen = RANGE_MARGIN * (hi - lo) / 2
    finite = bool(np.isfinite(p78).all())
    within = finite and bool(p78.min() >= lo - widen and p78.max() <= hi + widen)
    return {"p78_mw": {"min": float(p78.min()), "max": float(p78.max())},
            "batch_p78_mw": {"min": lo, "max": hi}, "range_margin": RANGE_MARGIN,
            "holds": within}


def stress_run(scenario: str, duration: float, setting: str, out: Path,
               controller: str = "pi+st") -> dict:
    """One real-time run of ``scenario`` under a hog on every core; its figures."""
    emulator_flags, controller_flags = SETTINGS[setting]
    with cpu_hogs(duration + 60):
        code = run_pair(scenario, duration, out, extra_emulator=emulator_flags,
                        extra_controller=controller_flags, quiet=True)
    stats = load_stats(out)
    if set(stats) != {"emulator", "controller"}:
        return {"exit_code": code, "error": f"stats files missing: found {sorted(stats)}",
                "holds": False}
    emulator, ctl = stats["emulator"], stats["controller"]
    trajectory = read_trajectory(out)
    figures: dict[str, Any] = {
        "exit_code": code, "steps": emulator["steps"], "steps_planned": emulator["steps_planned"],
        "overruns": emulator["deadline"]["misses"],
        "reanchors": emulator["overrun_policy"]["reanchors"],
        "steps_skipped": emulator["overrun_policy"]["steps_skipped"],
        "watchdog_trips": emulator["watchdog"]["trips"],
        "stale_periods": emulator["frames"]["stale"],
        "controller_cycles": ctl["cycles"], "controller_misses": ctl["deadline"]["misses"],
        "controls_published": ctl["controls_published"],
        "controls_applied": emulator["controls_applied"],
        "frames_rejected": emulator["frames"]["rejected_total"] + ctl["frames"]["rejected_total"],
    }
    plant = (_siso_figures(trajectory, emulator) if scenario == "siso"
             else _upfc_figures(trajectory, duration, controller))
    complete = code == 0 and emulator["steps"] == emulator["steps_planned"]
    return {**figures, **plant, "holds": bool(complete and plant["holds"])}


def stress_bench(duration: float, repeats: int = 3,
                 settings: tuple[str, ...] = ("default", "rt")) -> dict:
    """``repeats`` SISO runs and one I-A run of ``duration`` seconds per setting, each under
    a hog on every core; per case the runs and how many held."""
    result: dict[str, Any] = {"duration_s": duration, "hogs": len(os.sched_getaffinity(0)),
                              "answered_target": ANSWERED_TARGET}
    with tempfile.TemporaryDirectory() as tmp:
        for setting in settings:
            for scenario, count in (("siso", repeats), ("I-A", 1)):
                runs = [stress_run(scenario, duration, setting,
                                   Path(tmp) / f"{setting}-{scenario}-{i}")
                        for i in range(count)]
                result[f"{scenario}_{setting}"] = {
                    "runs": runs, "held": sum(r["holds"] for r in runs), "of": count}
    return result

"""PI tuning: the paper's UPFC PI gains were "optimised using multiple time-domain simulation
based simplex" at condition II (its ref. [19]); here scipy's Nelder-Mead minimises the summed
ITAE of the P78 deviation over that condition's disturbances (``upfc-hil study tune-pi``)."""

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from emulator.scenarios import TABLE_I, load_scenario
from emulator.two_area import UpfcModel
from tools.drivers.batch import SimulationResult, make_plant, simulate
from tools.studies.engine import EMBEDDED, Engine, EngineSpec
from tools.studies.runs import upfc_model

TUNABLE_GAINS = ("kp_p", "ki_p", "kp_q", "ki_q")
"""The series converter's d-q PI gains (the paper's Table IV "series VSC d-q control")."""
GAIN_BOUNDS = (1e-4, 100.0)


def itae(result: SimulationResult, start_s: float) -> float:
    """Integral of (t - start) |P78 - P78 before the disturbance| dt, in pu s^2."""
    t = result.column("t")
    p78 = result.column("p78_mw") / 100.0
    after = t >= start_s
    before = p78[~after][-1] if (~after).any() else p78[0]
    return float(np.sum((t[after] - start_s) * np.abs(p78[after] - before)) * result.dt)


def run_itae(args: tuple[str, dict[str, float], float, float]) -> float:
    """One objective term: the ITAE of a Table I run under pi with ``gains`` (a worker's
    task); a run that loses synchronism scores as if it had not damped at all."""
    name, gains, dt, duration_s = args
    scenario = load_scenario(name)
    plant = make_plant(scenario, "pi", dt, upfc=UpfcModel(**gains))
    result = simulate(scenario, "pi", dt=dt, duration=duration_s, plant=plant)
    start = min(e.start_s for e in scenario.events)
    return itae(result, start) if result.summary["completed"] else 1e3


@dataclass(frozen=True)
class TunePiResult:
    """The tuning, field for field tune-pi.json (``dataclasses.asdict`` writes it)."""

    condition: str
    runs: list[str]
    objective: str
    duration_s: float
    initial_gains: dict[str, float]
    initial_objective: float
    tuned_gains: dict[str, float]
    tuned_objective: float
    evaluations: int
    converged: bool
    message: str
    wall_s: float


def tune_pi(condition: str = "II", names: Sequence[str] = TUNABLE_GAINS,
            duration_s: float = 15.0, dt: float = 1e-3, max_evals: int = 80,
            progress: Callable[[int, float, dict], None] | None = None,
            engine: EngineSpec = EMBEDDED) -> TunePiResult:
    """Nelder-Mead over log10 of the series PI gains on the condition's Table I runs; each
    evaluation's runs go to the study engine together."""
    from scipy.optimize import minimize

    scenarios = [load_scenario(n) for n in TABLE_I if n.partition("-")[0] == condition]
    if not scenarios:
        raise ValueError(f"no Table I run at condition {condition!r}; conditions: "
                         f"{sorted({n.partition('-')[0] for n in TABLE_I})}")
    unknown = sorted(set(names) - set(TUNABLE_GAINS))
    if unknown:
        raise ValueError(f"cannot tune {unknown}; tunable: {list(TUNABLE_GAINS)}")
    default = UpfcModel()
    x0 = np.log10([getattr(default, n) for n in names])
    lo, hi = np.log10(GAIN_BOUNDS)
    evaluations: list[float] = []

    def objective(x: np.ndarray) -> float:
        gains = dict(zip(names, (10.0 ** np.clip(x, lo, hi)).tolist(), strict=True))
        runs = [(sc.name, gains, dt, duration_s) for sc in scenarios]
        total: float = sum(running.map(run_itae, runs, f"evaluation {len(evaluations) + 1}"))
        total += 1e3 * float(np.sum(np.abs(x - np.clip(x, lo, hi))))
        evaluations.append(total)
        if progress:
            progress(len(evaluations), total, gains)
        return total

    started = time.perf_counter()
    # its own line per evaluation (``progress``) instead of a bar per evaluation
    with Engine(replace(engine, progress=False)) as running:
        initial = objective(x0)
        best = minimize(objective, x0, method="Nelder-Mead",
                        options={"maxfev": max_evals, "xatol": 0.01, "fatol": 1e-4,
                                 "initial_simplex": _initial_simplex(x0)})
    tuned = dict(zip(names, (10.0 ** np.clip(best.x, lo, hi)).tolist(), strict=True))
    return TunePiResult(
        condition=condition, runs=[s.name for s in scenarios],
        objective="sum over the runs of integral (t - t_fault) |P78 - P78(t_fault)| dt "
                  "(pu s^2), over a run of duration_s",
        duration_s=duration_s, initial_gains={n: getattr(default, n) for n in names},
        initial_objective=initial, tuned_gains=tuned, tuned_objective=float(best.fun),
        evaluations=len(evaluations), converged=bool(best.success), message=str(best.message),
        wall_s=time.perf_counter() - started)


def _initial_simplex(x0: np.ndarray) -> np.ndarray:
    """Steps of a factor of 3 in each gain: the default (0.05 relative) is too timid in log10."""
    simplex = np.tile(x0, (x0.size + 1, 1))
    for i in range(x0.size):
        simplex[i + 1, i] += math.log10(3.0)
    return simplex


def load_tuned_gains(path: Path) -> dict:
    """The ``tuned_gains`` of a tune-pi.json (or a plain {name: value} JSON object)."""
    try:
        spec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read tuned gains from {path}: {exc}") from None
    gains = spec.get("tuned_gains", spec) if isinstance(spec, dict) else None
    if not isinstance(gains, dict) or not all(
            isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in gains.values()):
        raise ValueError(f"{path}: expected positive finite gains by name, got {gains!r}")
    upfc_model(gains.items())
    return {k: float(v) for k, v in gains.items()}

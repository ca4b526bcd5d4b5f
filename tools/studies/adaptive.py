"""``upfc-hil study adaptive``: does the self-tuning add-on tune itself anywhere in the range?

Cases: every P78 x tie-length point of the grid whose power flow solves, under disturbances
A, E and G that come a quiet time q after the add-on's commissioning ends (the same instant
for every setting), and cases where circuit 7-8b opens for good and a second fault follows
30 s later; ambient excitation on, several seeds (a case's figure is its median over seeds).
Settings, paired on the same realisation of the ambient processes:

- ``pi``: the PI controls alone (Table IV's gains), the reference of every ratio;
- ``pi+st-fixed``: the add-on of the first round (a model commissioned offline at II);
- ``pi+st-spec``: the paper's algorithm as docs/CONTROLLER-SPEC.md specifies it;
- ``pi+st-frozen``: the self-tuning add-on with its model frozen between commissionings,
  from no model;
- ``pi+st``: the self-tuning add-on from no model (it probes, then damps, its law following
  the running estimate);
- ``pi+st-warm``: the same add-on started from the model it commissioned itself at II;
- ``oracle``: the same law on a model the add-on's identifier fitted offline at the case's
  own condition (60 s of probing without ambient), held (the law does not follow);
- ``pi+pod``: the conventional lead-lag POD tuned at condition II (``controller/pod.py``).

Besides the ratios, each run records the mode the law works on when its disturbance comes
(against the linearised plant's inter-area eigenvalue at the grid point: the identifier's
bias under the ambient load noise) and, in the line-out cases, 30 s after the opening when the
second fault comes (against the eigenvalue of the plant with 7-8b open, at its new
equilibrium: how fast the law follows the plant).

Runs share work: one quiet run per (condition, seed, setting) to the end of the longest quiet
time, snapshots at each disturbance instant, and each disturbance run from its snapshot.
A case counts when ``pi`` stays in synchronism through it in every seed (the relative rotor
angle of the two areas' machines stays within 180 degrees and the run completes).
"""

import copy
import csv
import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bridge.settings import PLANT_WITH_ADDON
from bridge.wire import LAYOUT_TWO_AREA
from controller.addon import SelfTuningAddon
from controller.profiles import make_addon, warm_model
from emulator.ambient import Ambient
from emulator.modes import electromechanical_modes, jacobian
from emulator.power_flow import PowerFlowError
from emulator.scenarios import DISTURBANCES, Event, disturbance_event, parse_scenario
from emulator.two_area import Condition, TwoAreaPlant
from tools.analysis.figures import pyplot
from tools.analysis.ringdown import INTER_AREA_BAND_HZ, RingdownError, analyse, dominant_mode
from tools.drivers.batch import SATURATED
from tools.drivers.stepping import Recorder, advance, study_addon
from tools.studies.engine import EMBEDDED, Engine, EngineSpec

SETTINGS = ("pi", "pi+st-fixed", "pi+st-spec", "pi+st-frozen", "pi+st", "pi+st-warm", "oracle",
            "pi+pod")
FOLLOWS = ("pi+st", "pi+st-frozen", "pi+st-warm", "oracle")
"""The settings whose law works on an identified mode (checked against the eigenvalues)."""
TODAY_MEDIAN = 0.767
"""pi+st's median RMS ratio in the study before its law followed the identifier (on the
plant with the earlier PI gains): the issue's bar."""
TRACK_FREQ = 0.05
TRACK_DAMPING = 0.03
"""The law's mode counts as the plant's within 5 % in frequency and 3 points of damping."""
OPEN_CASE = "open+"
"""Disturbance label prefix of the line-out cases (``open+A``: 7-8b out, then fault A)."""
PI_UNSTABLE = 1e-3
"""A grid point whose pi linearisation has an eigenvalue with a real part above this (1/s)
is one where pi itself is small-signal unstable."""


@dataclass(frozen=True)
class AdaptiveStudy:
    """What the study runs (the defaults: the full study)."""

    p78_mw: tuple[float, ...] = (150.0, 210.0, 300.0, 400.0)
    tie_km: tuple[float, ...] = (250.0, 400.0, 600.0, 800.0)
    disturbances: tuple[str, ...] = ("A", "E", "G")
    quiet_s: tuple[float, ...] = (1.0, 5.0, 20.0, 60.0)
    seeds: tuple[int, ...] = (1, 2, 3)
    settings: tuple[str, ...] = SETTINGS
    open_line: bool = True
    open_after_s: float = 5.0
    """The line-out cases: 7-8b opens this long after commissioning ends ..."""
    second_fault: str = "E"
    second_fault_after_s: float = 30.0
    """... and this disturbance follows this long after."""
    window_s: float = 20.0
    window_delay_s: float = 0.5
    dt: float = 1e-3
    addon: tuple[tuple[str, Any], ...] = ()
    """Overrides of the self-tuning add-on's parameters (pi+st, its warm start, the oracle)."""
    warm_start_seeds: tuple[int, ...] | None = (1, 2, 3)
    """The warm-start check's ambient seeds (None: no check)."""

    @property
    def commission_s(self) -> float:
        return SelfTuningAddon(**dict(self.addon)).config.commission_s


def window_rms(t: np.ndarray, p78: np.ndarray, start: float, length: float) -> float:
    """RMS over [start, start + length] of P78 less its mean over the window's last 5 s."""
    m = (t >= start) & (t <= start + length)
    x = p78[m]
    tail = x[t[m] >= start + length - 5.0]
    return float(np.sqrt(np.mean((x - tail.mean()) ** 2)))


def _damping(t: np.ndarray, p78: np.ndarray, start: float, end: float) -> float | None:
    try:
        mode = dominant_mode(analyse(t, p78, start=start, end=end), *INTER_AREA_BAND_HZ)
    except RingdownError:
        return None
    return float(mode.damping_ratio)


def growing(t: np.ndarray, p78: np.ndarray, start: float, length: float = 60.0) -> bool:
    """Over [start, start + length]: the P78 peak-to-peak of the last 10 s above 1.2 times
    that of the 10 s before the last 20 s, plus 0.1 MW for noise."""
    end = start + length
    last = np.ptp(p78[(t >= end - 10.0) & (t <= end)])
    before = np.ptp(p78[(t >= end - 30.0) & (t < end - 20.0)])
    return bool(last > 1.2 * before + 0.1)


def _controller(setting: str, condition: Condition, models: dict, addon: dict):
    if setting == "oracle":
        return make_addon(LAYOUT_TWO_AREA, "pi+st", {**addon, "probe": False,
                                                     "follow": False},
                          model=models["oracle"][condition.name])
    return study_addon(setting, addon, models["warm"])


def _open_line(start_s: float) -> Event:
    spec = {"name": "o", "condition": "II", "duration_s": start_s + 1e6,
            "events": [{"kind": "open", "branches": ["L7_12b", "L12_8b"],
                        "start_s": start_s, "duration_s": 1e6}]}
    return parse_scenario(spec).events[0]


@dataclass(frozen=True)
class Task:
    """One quiet run and its disturbance branches, or one line-out run; picklable."""

    condition: Condition
    seed: int
    setting: str
    study: AdaptiveStudy
    open_line: bool = False


def run_task(task: Task, models: dict) -> list[dict]:
    """The rows of one task (runs in a worker process)."""
    s = task.study
    ambient = Ambient(seed=task.seed)
    plant = TwoAreaPlant(task.condition, "pi", s.dt, ambient=ambient) if task.setting == "pi" \
        else TwoAreaPlant(task.condition, PLANT_WITH_ADDON, s.dt, ambient=ambient)
    plant.reset()
    ctl = _controller(task.setting, task.condition, models, dict(s.addon))
    base = {"p78_mw": task.condition.p78_mw, "tie_km": task.condition.tie_km,
            "seed": task.seed, "setting": task.setting}
    t0 = s.commission_s
    started = time.perf_counter()
    if task.open_line:
        opening = t0 + s.open_after_s
        fault = disturbance_event(s.second_fault, opening + s.second_fault_after_s)
        plant.schedule((_open_line(opening), fault))
        end = fault.end_s + s.window_delay_s + s.window_s
        rec = Recorder(round(end / s.dt) + 1, s.dt, 0.0)
        ok = advance(plant, ctl, fault.start_s, rec)
        tracked = _law_mode(ctl)
        ok = ok and advance(plant, ctl, end, rec)
        row = _branch_row(base, f"{OPEN_CASE}{s.second_fault}", s.open_after_s, rec, fault,
                          ok, s, ctl)
        row["law_mode_after_opening"] = tracked
        row["quiet_std_mw"] = float(np.std(rec.p78[(rec.t >= 1.0) & (rec.t < opening)
                                                  & (np.arange(rec.t.size) < rec.n)]))
        row["wall_s"] = time.perf_counter() - started
        return [row]
    longest = max(s.quiet_s)
    rec = Recorder(round((t0 + longest) / s.dt) + 1, s.dt, 0.0)
    snapshots = {}
    alive = True
    for q in sorted(s.quiet_s):
        alive = alive and advance(plant, ctl, t0 + q, rec)
        snapshots[q] = (plant.snapshot(), copy.deepcopy(ctl), _law_mode(ctl))
    quiet = {"growing": growing(rec.t[: rec.n], rec.p78[: rec.n], t0, longest)
             if alive else True, "quiet_alive": alive}
    branch_plant = plant
    rows = []
    for q in sorted(s.quiet_s):
        std = float(np.std(rec.p78[(rec.t >= 1.0) & (rec.t < t0 + q)]))
        for letter in s.disturbances:
            state, ctl_state, before = snapshots[q]
            branch_plant.restore(state)
            event = disturbance_event(letter, t0 + q)
            branch_plant.schedule((event,))
            branch_ctl = copy.deepcopy(ctl_state)
            end = event.end_s + s.window_delay_s + s.window_s
            brec = Recorder(round((end - branch_plant.time) / s.dt) + 2, s.dt,
                             branch_plant.time)
            ok = advance(branch_plant, branch_ctl, end, brec)
            row = _branch_row(base, letter, q, brec, event, ok, s, branch_ctl)
            rows.append({**row, "quiet_std_mw": std, "law_mode_before": before, **quiet})
    for row in rows:
        row["wall_s"] = (time.perf_counter() - started) / len(rows)
    return rows


def _branch_row(base: dict, disturbance: str, q: float, rec: Recorder, event: Event,
                ok: bool, s: AdaptiveStudy, ctl) -> dict:
    t = rec.t[: rec.n]
    p78 = rec.p78[: rec.n]
    start = event.end_s + s.window_delay_s
    row = {**base, "disturbance": disturbance, "quiet_s": q, "synchronous": ok,
           "rms_mw": None, "damping_ratio": None, "saturated": None}
    if ok:
        row["rms_mw"] = window_rms(t, p78, start, s.window_s)
        row["damping_ratio"] = _damping(t, p78, start, start + s.window_s)
        late = t >= event.end_s + 5.0
        row["saturated"] = float(np.mean(np.abs(rec.u[: rec.n][late]) >= SATURATED))
    if ctl is not None:
        row["addon_status"] = ctl.status
        row["counters"] = ctl.counters
        freq, damping = ctl.mode
        row["addon_mode"] = {"freq_hz": freq, "damping_ratio": damping}
    return row


def _law_mode(ctl) -> dict | None:
    """The mode the law works on now (None for a law without one)."""
    if ctl is None or not hasattr(ctl, "mode"):
        return None
    freq, damping = ctl.mode
    return {"freq_hz": float(freq), "damping_ratio": float(damping)}


def _worker(args: tuple[Task, dict]) -> list[dict]:
    return run_task(*args)


def conditions(study: AdaptiveStudy) -> tuple[list[Condition], list[dict], dict, dict]:
    """The grid points whose power flow solves, why the others are left out, each point's
    largest real part of the linearised plant's eigenvalues under pi (1/s: at 800 km per
    circuit the series PI's own integrators are unstable, a real mode) and its inter-area
    mode under pi (frequency, damping ratio)."""
    found, skipped, growth, modes = [], [], {}, {}
    for p78 in study.p78_mw:
        for tie in study.tie_km:
            condition = Condition(f"{p78:g}MW-{tie:g}km", p78, tie)
            try:
                plant = TwoAreaPlant(condition, "pi", study.dt)
            except PowerFlowError as exc:
                skipped.append({"p78_mw": p78, "tie_km": tie, "reason": str(exc)})
                continue
            found.append(condition)
            A = jacobian(plant.f, plant.x0)
            growth[condition.name] = float(np.linalg.eigvals(A).real.max())
            modes[condition.name] = _inter_area(A, plant)
    return found, skipped, growth, modes


def _inter_area(A: np.ndarray, plant: TwoAreaPlant) -> dict:
    mode = min(electromechanical_modes(A, [g.name for g in plant.network.generators]),
               key=lambda m: m.freq_hz)
    return {"freq_hz": mode.freq_hz, "damping_ratio": mode.damping_ratio}


def opened_mode(condition: Condition, dt: float = 1e-3, settle_s: float = 120.0
                ) -> dict | None:
    """The inter-area mode of the plant under pi after 7-8b opened for good: linearised at
    the equilibrium it settles to (``settle_s`` without ambient), on that topology; None
    when it loses synchronism."""
    plant = TwoAreaPlant(condition, "pi", dt)
    plant.reset()
    plant.schedule((_open_line(1.0),))
    if not advance(plant, None, settle_s, Recorder(round(settle_s / dt) + 2, dt, 0.0)):
        return None
    return _inter_area(jacobian(lambda x: plant.f(x, 0.0, in_force=True), plant.x.copy()),
                       plant)


def _opened_worker(args: tuple[Condition, float]) -> dict | None:
    return opened_mode(*args)


def oracle_model(condition: Condition, dt: float = 1e-3, probe_s: float = 60.0,
                 addon: dict | None = None) -> dict:
    """The add-on's own identifier fitted offline at ``condition``: ``probe_s`` of its probe
    (+-0.05) on the plant without ambient excitation."""
    identifier = SelfTuningAddon(**{**(addon or {}), "commission_s": probe_s,
                                    "probe_amplitude": 0.05})
    plant = TwoAreaPlant(condition, PLANT_WITH_ADDON, dt)
    plant.reset()
    advance(plant, identifier, probe_s + 0.1, Recorder(round(probe_s / dt) + 200, dt, 0.0))
    return identifier.model()


def _oracle_worker(args: tuple[Condition, float, dict]) -> dict:
    condition, dt, addon = args
    return oracle_model(condition, dt, addon=addon)


@dataclass(frozen=True)
class AdaptiveResult:
    """What ``run_study`` wrote, for its caller: the summary and meta (adaptive.json) and
    the figures' paths."""

    summary: dict
    meta: dict
    figures: list[Path]


def run_study(out: Path, study: AdaptiveStudy = AdaptiveStudy(),
              engine: EngineSpec = EMBEDDED) -> AdaptiveResult:
    """Run the study into ``out`` on ``engine``: adaptive.{json,csv,md} and figures/."""
    started = time.perf_counter()
    found, skipped, growth, modes = conditions(study)
    models = {"warm": warm_model(), "oracle": {}}
    tasks = [Task(c, seed, setting, study, open_line) for c in found for seed in study.seeds
             for setting in study.settings
             for open_line in ((False, True) if study.open_line else (False,))]
    # the longest tasks first, so that the workers finish together
    tasks.sort(key=lambda t: (t.open_line, t.setting == "pi"))
    with Engine(engine) as running:
        n_workers = running.n_workers
        if "oracle" in study.settings:
            fitted = running.map(_oracle_worker, [(c, study.dt, dict(study.addon))
                                                 for c in found],
                                f"{len(found)} oracle commissionings")
            models["oracle"] = {c.name: model for c, model in zip(found, fitted, strict=True)}
        opened = {} if not study.open_line else dict(zip(
            (c.name for c in found),
            running.map(_opened_worker, [(c, study.dt) for c in found],
                       f"{len(found)} plants linearised after 7-8b opened"), strict=True))
        rows = [row for rows in running.map(_worker, [(task, models) for task in tasks],
                                           f"{len(tasks)} runs")
                for row in rows]
        rows.sort(key=lambda r: (r["p78_mw"], r["tie_km"], r["disturbance"], r["quiet_s"],
                                 r["seed"], SETTINGS.index(r["setting"])))
        warm = None if study.warm_start_seeds is None else warm_start(
            running, study.warm_start_seeds)
    unstable = [(c.p78_mw, c.tie_km) for c in found if growth[c.name] > PI_UNSTABLE]
    summary = assess(rows, study)
    summary["law_modes"] = law_modes(rows, found, modes, opened, study)
    summary["excluding_pi_unstable"] = assess(
        [r for r in rows if (r["p78_mw"], r["tie_km"]) not in unstable], study)
    summary["excluding_pi_unstable"].pop("cases_table")
    if warm is not None:
        summary["warm_start"] = warm
    meta = {"study": asdict(study), "conditions": [asdict(c) for c in found],
            "pi_growth_per_s": growth, "pi_unstable": unstable, "pi_modes": modes,
            "opened_modes": opened,
            "skipped": skipped, "wall_s": time.perf_counter() - started,
            "runs": len(rows), "workers": n_workers}
    out.mkdir(parents=True, exist_ok=True)
    table = summary.pop("cases_table")
    (out / "adaptive.json").write_text(json.dumps({"meta": meta, "summary": summary,
                                                   "cases": table, "rows": rows},
                                                  indent=2) + "\n")
    _write_csv(rows, out / "adaptive.csv")
    (out / "adaptive.md").write_text(markdown(summary, meta, table))
    figures = write_figures(out, rows, summary, study)
    return AdaptiveResult(summary, meta, figures)


def _median(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def case_table(rows: list[dict], study: AdaptiveStudy) -> list[dict]:
    """One row per case (condition, disturbance, quiet time) that counts: each setting's
    median over seeds of the RMS ratio to pi (same seed), damping, saturated share and
    excitation cost (quiet std minus pi's)."""
    by: dict[tuple[float, float, str, float], dict[str, dict[int, dict]]] = {}
    for r in rows:
        by.setdefault((r["p78_mw"], r["tie_km"], r["disturbance"], r["quiet_s"]), {}) \
            .setdefault(r["setting"], {})[r["seed"]] = r
    table = []
    for (p78, tie, dist, q), settings in sorted(by.items()):
        pi = settings.get("pi", {})
        counts = len(pi) == len(study.seeds) and all(
            r["synchronous"] and r["rms_mw"] for r in pi.values())
        case = {"p78_mw": p78, "tie_km": tie, "disturbance": dist, "quiet_s": q,
                "counts": counts}
        for setting, seeds in settings.items():
            ratios, costs = [], []
            for seed, r in seeds.items():
                ref = pi.get(seed)
                if ref is None or not ref["rms_mw"]:
                    continue
                # a setting that lost synchronism where pi kept it: an infinite ratio
                ratios.append(r["rms_mw"] / ref["rms_mw"] if r["synchronous"] else math.inf)
                costs.append(r["quiet_std_mw"] - ref["quiet_std_mw"])
            case[setting] = {
                "rms_ratio": _median(ratios),
                "damping_ratio": _median([r["damping_ratio"] for r in seeds.values()]),
                "saturated": _median([r["saturated"] for r in seeds.values()]),
                "excitation_cost_mw": _median(costs),
                "synchronous": all(r["synchronous"] for r in seeds.values()),
                "growing": any(r.get("growing", False) for r in seeds.values()),
            }
        table.append(case)
    return table


def assess(rows: list[dict], study: AdaptiveStudy) -> dict:
    """The study's targets over the cases that count, for pi+st from no model."""
    table = case_table(rows, study)
    cases = [c for c in table if c["counts"] and "pi+st" in c]

    def values(setting: str, key: str) -> list[float]:
        return [c[setting][key] for c in cases if setting in c
                and c[setting][key] is not None]

    st = values("pi+st", "rms_ratio")
    summary: dict = {"cases": len(cases), "cases_left_out": len(table) - len(cases),
                     "cases_table": table}
    for setting in study.settings:
        r = values(setting, "rms_ratio") if setting != "pi" else []
        d = values(setting, "damping_ratio")
        summary[setting] = {
            "rms_ratio_median": _median(r), "rms_ratio_max": max(r) if r else None,
            "damping_median": _median(d),
            "damping_at_least_10pct_share": float(np.mean([v >= 0.10 for v in d])) if d
            else None,
            "saturated_max": max(values(setting, "saturated"), default=None),
            "excitation_cost_max_mw": max(values(setting, "excitation_cost_mw"),
                                          default=None),
            "excitation_cost_median_mw": _median(values(setting, "excitation_cost_mw")),
            "growing_cases": sum(1 for c in cases if setting in c and c[setting]["growing"]),
        }
    if st and "oracle" in study.settings and "pi+st-fixed" in study.settings:
        weak = [c for c in cases if c["pi+st-fixed"]["rms_ratio"] is not None
                and c["pi+st-fixed"]["rms_ratio"] >= 0.9]
        better = [c for c in weak if c["pi+st"]["rms_ratio"] is not None
                  and c["pi+st"]["rms_ratio"] <= c["pi+st-fixed"]["rms_ratio"] - 0.02]
        s = summary["pi+st"]
        o = summary["oracle"]
        frozen = summary.get("pi+st-frozen", {}).get("rms_ratio_median")
        summary["targets"] = {
            f"median_rms_ratio_at_most_{TODAY_MEDIAN}": s["rms_ratio_median"] <= TODAY_MEDIAN,
            "median_rms_ratio_at_most_pi+st-frozen's": frozen is not None
            and s["rms_ratio_median"] <= frozen,
            "median_rms_ratio_at_most_0.85": s["rms_ratio_median"] <= 0.85,
            "rms_ratio_at_most_1.05_everywhere": s["rms_ratio_max"] <= 1.05,
            "within_0.05_of_oracle_median": abs(s["rms_ratio_median"]
                                                - o["rms_ratio_median"]) <= 0.05,
            "fixed_weak_cases": len(weak), "fixed_weak_cases_beaten": len(better),
            "beats_fixed_in_80pct_of_its_weak_cases": (len(better) >= 0.8 * len(weak)),
            "damping_10pct_in_80pct": (s["damping_at_least_10pct_share"] or 0.0) >= 0.8,
            "saturated_below_10pct": (s["saturated_max"] or 0.0) < 0.10,
            "excitation_cost_at_most_0.5mw": (s["excitation_cost_max_mw"] or 0.0) <= 0.5,
            "no_growing_oscillation": s["growing_cases"] == 0,
        }
    return summary


def _mode_error(law: dict | None, truth: dict | None) -> dict | None:
    if law is None or truth is None or not math.isfinite(law["freq_hz"]):
        return None
    freq = law["freq_hz"] / truth["freq_hz"] - 1.0
    damping = law["damping_ratio"] - truth["damping_ratio"]
    return {"freq_hz": law["freq_hz"], "damping_ratio": law["damping_ratio"],
            "freq_error": freq, "damping_error": damping,
            "within": abs(freq) <= TRACK_FREQ and abs(damping) <= TRACK_DAMPING}


def law_modes(rows: list[dict], found: list[Condition], modes: dict, opened: dict,
              study: AdaptiveStudy) -> dict:
    """The mode each law works on against the eigenvalues: when a disturbance comes (the
    intact plant's inter-area mode; each seed's median over the quiet times: the identifier's
    bias under ambient noise) and 30 s after 7-8b opened (the opened plant's)."""
    names = {(c.p78_mw, c.tie_km): c.name for c in found}
    bias: dict = {}
    tracking: dict = {}
    for setting in (s for s in study.settings if s in FOLLOWS):
        for r in rows:
            if r["setting"] != setting:
                continue
            name = names[(r["p78_mw"], r["tie_km"])]
            if r["disturbance"].startswith(OPEN_CASE):
                err = _mode_error(r.get("law_mode_after_opening"), opened.get(name))
                if err is not None:
                    tracking.setdefault(setting, {}).setdefault(name, {})[r["seed"]] = err
            elif r.get("law_mode_before") is not None:
                err = _mode_error(r["law_mode_before"], modes[name])
                if err is not None:
                    bias.setdefault(setting, {}).setdefault(name, {}) \
                        .setdefault(r["seed"], {})[r["quiet_s"]] = err
    for points in bias.values():
        for name, seeds in points.items():
            points[name] = {seed: {key: _median([e[key] for e in by_q.values()])
                                   for key in ("freq_hz", "damping_ratio", "freq_error",
                                               "damping_error")}
                            for seed, by_q in seeds.items()}
            for err in points[name].values():
                err["within"] = (abs(err["freq_error"]) <= TRACK_FREQ
                                 and abs(err["damping_error"]) <= TRACK_DAMPING)
    share = {setting: float(np.mean([e["within"] for seeds in points.values()
                                     for e in seeds.values()]))
             for setting, points in tracking.items()}
    return {"bias": bias, "tracking": tracking, "tracking_share_within": share,
            "truth": modes, "opened": opened}


def _write_csv(rows: list[dict], path: Path) -> None:
    keys = ["p78_mw", "tie_km", "disturbance", "quiet_s", "seed", "setting", "synchronous",
            "rms_mw", "damping_ratio", "saturated", "quiet_std_mw", "growing", "addon_status",
            "wall_s"]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _fmt(value, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if value is None else f"{scale * value:.{digits}f}"


def _summary_lines(summary: dict, settings) -> list[str]:
    lines = ["| setting | RMS ratio median | max | damping median (%) | damping >= 10 % | "
             "saturated max | excitation cost max / median (MW) | growing |",
             "|---|---|---|---|---|---|---|---|"]
    for setting in settings:
        v = summary[setting]
        lines.append(f"| {setting} | {_fmt(v['rms_ratio_median'])} | {_fmt(v['rms_ratio_max'])} "
                     f"| {_fmt(v['damping_median'], 100, 1)} | "
                     f"{_fmt(v['damping_at_least_10pct_share'], 100, 0)} % | "
                     f"{_fmt(v['saturated_max'], 100, 1)} % | "
                     f"{_fmt(v['excitation_cost_max_mw'], 1, 2)} / "
                     f"{_fmt(v['excitation_cost_median_mw'], 1, 2)} | {v['growing_cases']} |")
    if "targets" in summary:
        lines += ["", "Targets (pi+st from no model):", ""]
        lines += [f"- {k.replace('_', ' ')}: **{v}**" for k, v in summary["targets"].items()]
    return lines


def _breakdown(table: list[dict], key: str, settings) -> list[str]:
    """Median RMS ratio per value of ``key`` (disturbance or quiet time), per setting."""
    values = sorted({c[key] for c in table}, key=lambda v: (isinstance(v, str), v))
    lines = [f"| {key} | " + " | ".join(s for s in settings if s != "pi") + " |",
             "|---|" + "---|" * (len(settings) - 1)]
    for value in values:
        cells = []
        for setting in settings:
            if setting == "pi":
                continue
            r = [c[setting]["rms_ratio"] for c in table if c[key] == value and setting in c
                 and c[setting]["rms_ratio"] is not None]
            cells.append(_fmt(_median(r)))
        lines.append(f"| {value} | " + " | ".join(cells) + " |")
    return lines


def _law_mode_lines(law: dict) -> list[str]:
    """The law's mode against the eigenvalues, per grid point and seed."""
    lines = ["", "## The law's mode against the linearised plant", "",
             "When the disturbance comes (each seed: the median over the quiet times; the "
             "plant intact; 'within': 5 % in frequency and 3 points of damping):", "",
             *_mode_table(law["bias"], law["truth"])]
    if law["tracking"]:
        lines += ["", "30 s after circuit 7-8b opened for good (against the opened plant's "
                  "eigenvalue at its new equilibrium):", "",
                  *_mode_table(law["tracking"], law["opened"]),
                  "", "Share of line-out cases within, by setting: " + ", ".join(
                      f"{s} {100 * v:.0f} %" for s, v in law["tracking_share_within"].items())]
    return lines


def _mode_table(by_setting: dict, truths: dict) -> list[str]:
    lines = ["| setting | grid point | eigenvalue (Hz / %) | law's mode per seed (Hz / %) | "
             "within |", "|---|---|---|---|---|"]
    for setting, points in by_setting.items():
        for name, seeds in points.items():
            truth = truths[name]
            cells = ", ".join(f"{e['freq_hz']:.3f} / {100 * e['damping_ratio']:.1f}"
                              for _, e in sorted(seeds.items()))
            within = sum(e["within"] for e in seeds.values())
            lines.append(f"| {setting} | {name} | {truth['freq_hz']:.3f} / "
                         f"{100 * truth['damping_ratio']:.2f} | {cells} | {within} of "
                         f"{len(seeds)} |")
    return lines


def markdown(summary: dict, meta: dict, table: list[dict]) -> str:
    s = meta["study"]
    quiet = ", ".join(f"{q:g}" for q in s["quiet_s"])
    seeds = ", ".join(str(x) for x in s["seeds"])
    no_flow = ", ".join(f"{x['p78_mw']:g} MW / {x['tie_km']:g} km" for x in meta["skipped"])
    unstable = ", ".join(f"{p:g} MW / {t:g} km (+{meta['pi_growth_per_s'][f'{p:g}MW-{t:g}km']:.2f}"
                         f" 1/s)" for p, t in meta["pi_unstable"])
    counted = [c for c in table if c["counts"]]
    lines = ["# The self-tuning add-on over the operating range", "",
             f"{summary['cases']} cases ({len(meta['conditions'])} conditions x disturbances "
             f"{', '.join(s['disturbances'])} x quiet times {quiet} s after commissioning"
             f"{' + line-out cases' if s['open_line'] else ''}), seeds {seeds} (a case: the "
             f"median over seeds); {meta['runs']} runs in {meta['wall_s'] / 60:.1f} min on "
             f"{meta['workers']} workers. Left out: {summary['cases_left_out']} cases where "
             f"pi lost synchronism; grid points without a power flow: {no_flow or 'none'}.",
             "", "## Every case that counts", "", *_summary_lines(summary, s["settings"]),
             "", f"## Without the grid points where pi itself is unstable "
             f"({unstable or 'none'})", "",
             *_summary_lines(summary["excluding_pi_unstable"], s["settings"]),
             "", "## Median RMS ratio by disturbance", "",
             *_breakdown(counted, "disturbance", s["settings"]),
             "", "## Median RMS ratio by quiet time before the disturbance", "",
             *_breakdown(counted, "quiet_s", s["settings"])]
    if "law_modes" in summary:
        lines += _law_mode_lines(summary["law_modes"])
    if "warm_start" in summary:
        w = summary["warm_start"]
        lines += ["", "## Warm start: I-A with the fault after 1, 5, 20 and 60 s", "",
                  "| | " + " | ".join(f"{f:g} s" for f in WARM_FAULT_S) + " | spread |",
                  "|---|" + "---|" * (len(WARM_FAULT_S) + 1)]
        for key, ratios in w["rms_ratio"].items():
            lines.append(f"| RMS ratio, {key} | " + " | ".join(
                f"{ratios[f]:.3f}" for f in WARM_FAULT_S) + f" | {w['spread'][key]:.3f} |")
        lines += ["", f"Within 0.1 of each other: **{w['within_0.1']}**"]
    return "\n".join(lines) + "\n"


def _grid(table: list[dict], study: AdaptiveStudy, setting: str, key: str, scale: float
          ) -> np.ndarray:
    """The median of ``key`` over every case at each P78 x tie grid point (NaN: none)."""
    grid = np.full((len(study.p78_mw), len(study.tie_km)), np.nan)
    for i, p78 in enumerate(study.p78_mw):
        for j, tie in enumerate(study.tie_km):
            v = [c[setting][key] for c in table if c["p78_mw"] == p78 and c["tie_km"] == tie
                 and setting in c and c[setting][key] is not None
                 and math.isfinite(c[setting][key])]
            if v:
                grid[i, j] = scale * float(np.median(v))
    return grid


def write_figures(out: Path, rows: list[dict], summary: dict, study: AdaptiveStudy
                  ) -> list[Path]:
    """RMS ratio and damping over the P78 x tie grid, one panel per setting (medians over
    every case at the grid point)."""
    plt = pyplot()
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    table = [c for c in case_table(rows, study) if c["counts"]]
    written = []
    for key, label, scale in (("rms_ratio", "P78 RMS ratio to pi", 1.0),
                              ("damping_ratio", "inter-area damping (%)", 100.0)):
        settings = [s for s in study.settings if not (s == "pi" and key == "rms_ratio")]
        grids = [_grid(table, study, setting, key, scale) for setting in settings]
        finite = np.concatenate([g[np.isfinite(g)] for g in grids] + [np.zeros(0)])
        # one colour scale for every panel, so that the settings compare at a glance
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        fig, axes = plt.subplots(1, len(settings), figsize=(3.0 * len(settings) + 1.0, 3.4),
                                 squeeze=False, layout="constrained")
        for ax, setting, grid in zip(axes[0], settings, grids, strict=True):
            image = ax.imshow(grid, origin="lower", cmap="viridis", aspect="auto", vmin=lo,
                              vmax=hi)
            for i in range(grid.shape[0]):
                for j in range(grid.shape[1]):
                    if np.isfinite(grid[i, j]):
                        light = (grid[i, j] - lo) > 0.6 * (hi - lo)
                        ax.text(j, i, f"{grid[i, j]:.2f}" if scale == 1.0 else
                                f"{grid[i, j]:.0f}", ha="center", va="center", fontsize=8,
                                color="black" if light else "white")
            ax.set_xticks(range(len(study.tie_km)), [f"{t:g}" for t in study.tie_km])
            ax.set_yticks(range(len(study.p78_mw)), [f"{p:g}" for p in study.p78_mw])
            ax.set_xlabel("tie km (per circuit)")
            ax.set_title(setting, fontsize=9)
        axes[0][0].set_ylabel("P78 (MW)")
        fig.colorbar(image, ax=list(axes[0]), shrink=0.8)
        fig.suptitle(label)
        path = folder / f"adaptive-{key.replace('_', '-')}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written


WARM_FAULT_S = (1.0, 5.0, 20.0, 60.0)
"""The warm-start check: I-A with its fault after this much quiet operation."""


def _warm_run(args: tuple[float, int | None, str, dict]) -> dict:
    fault_s, seed, setting, models = args
    spec = {"name": f"I-A@{fault_s:g}", "condition": "I",
            "duration_s": fault_s + 4 / 60 + 0.5 + 20.0 + 0.01,
            "events": [{**DISTURBANCES["A"], "start_s": fault_s}]}
    if seed is not None:
        spec["ambient"] = {"seed": seed}
    scenario = parse_scenario(spec)
    plant = TwoAreaPlant(scenario.condition, PLANT_WITH_ADDON if setting != "pi" else "pi",
                         events=scenario.events, ambient=scenario.ambient)
    plant.reset()
    ctl = None if setting == "pi" else make_addon(LAYOUT_TWO_AREA, "pi+st",
                                                  model=models["warm"])
    rec = Recorder(round(scenario.duration_s / plant.dt) + 1, plant.dt, 0.0)
    ok = advance(plant, ctl, scenario.duration_s - 0.005, rec)
    start = scenario.events[0].end_s + 0.5
    return {"fault_s": fault_s, "seed": seed, "setting": setting, "synchronous": ok,
            "rms_mw": window_rms(rec.t[: rec.n], rec.p78[: rec.n], start, 20.0) if ok
            else None}


def warm_start(engine: Engine, seeds: tuple[int, ...] = (1, 2, 3)) -> dict:
    """pi+st started warm (the packaged condition-II commissioning) on I-A with the fault at
    1, 5, 20 and 60 s, without ambient excitation (the paper's run) and with it (median over
    ``seeds``): the RMS ratio to pi must not depend on how long the add-on waited."""
    models = {"warm": warm_model()}
    jobs = [(f, seed, setting, models) for f in WARM_FAULT_S for seed in (None, *seeds)
            for setting in ("pi", "pi+st")]
    rows = engine.map(_warm_run, jobs, f"{len(jobs)} warm-start runs")
    by = {(r["fault_s"], r["seed"], r["setting"]): r["rms_mw"] for r in rows}
    ratios: dict[str, dict[float, float]] = {"no ambient": {}, "ambient": {}}
    for f in WARM_FAULT_S:
        ratios["no ambient"][f] = by[(f, None, "pi+st")] / by[(f, None, "pi")]
        ratios["ambient"][f] = float(np.median([by[(f, s, "pi+st")] / by[(f, s, "pi")]
                                                for s in seeds]))
    spread = {k: max(v.values()) - min(v.values()) for k, v in ratios.items()}
    return {"rms_ratio": ratios, "spread": spread,
            "within_0.1": all(v <= 0.1 for v in spread.values()), "rows": rows}


def reduced(study: AdaptiveStudy = AdaptiveStudy()) -> AdaptiveStudy:
    """The bench's version: two conditions, one disturbance, two quiet times, one seed."""
    return replace(study, p78_mw=(210.0, 300.0), tie_km=(400.0,), disturbances=("A",),
                   quiet_s=(1.0, 20.0), seeds=(1,), open_line=False, warm_start_seeds=(1,))

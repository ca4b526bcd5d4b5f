"""``upfc-hil study sweep``: operating-condition sweeps on the study engine.

Each point is one lean batch run (``tools.drivers.stepping``: P78, the add-on input and the
rotor angle, no recording) to the end of its analysis window, then the inter-area mode of
P78 by the matrix pencil over that window, its RMS and the add-on's saturated share. A point
that fails (no power-flow solution, lost synchronism, anything raised) is a row with its
reason, never a crash. Finished rows are appended to ``points.jsonl`` as they arrive; the
results table (``sweep.parquet``, ``sweep.csv``) is written from it at the end, after Ctrl-C
too, and a second call with the same spec runs only the points not done (a point is done
when it has a row of this version: ok or failed; a point whose worker died is run again).
"""

import csv
import json
import math
import os
import socket
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bridge.settings import parse_setting
from emulator.ambient import Ambient
from emulator.power_flow import PowerFlowError
from emulator.scenarios import disturbance_event
from emulator.two_area import Condition, TwoAreaPlant
from tools.analysis.ringdown import INTER_AREA_BAND_HZ, RingdownError, analyse, dominant_mode
from tools.drivers.batch import SATURATED
from tools.drivers.stepping import Recorder, advance, study_addon
from tools.studies.adaptive import window_rms
from tools.studies.engine import EMBEDDED, Engine, EngineSpec, package_version, warm_kernels
from tools.studies.sweep_spec import AXES, SweepPoint, SweepSpec, case_key, points

FIGURE_COLUMNS = ("status", "reason", "freq_hz", "damping_ratio", "snr_db", "p78_rms_mw",
                  "rms_ratio", "saturated_share", "simulated_s", "wall_s", "worker")
COLUMNS = ("key", *AXES, *FIGURE_COLUMNS, "version")
"""The results table's columns: a point's identity and parameters, then its figures."""
DONE = ("ok", "failed")
"""Row statuses a resumed sweep does not run again (``lost``: its worker died, it is)."""
JOURNAL = "points.jsonl"


def evaluate_point(point: SweepPoint) -> dict[str, Any]:
    """One point's row (runs on a worker): every failure is a row with its reason."""
    started = time.perf_counter()
    params = dict(point.params)
    run = dict(point.run)
    row: dict[str, Any] = {"key": point.key, **params, "status": "ok", "reason": "",
                           "freq_hz": None, "damping_ratio": None, "snr_db": None,
                           "p78_rms_mw": None, "rms_ratio": None, "saturated_share": None,
                           "simulated_s": 0.0, "worker": f"{socket.gethostname()}:{os.getpid()}",
                           "version": package_version()}
    try:
        _evaluate(params, run, row)
    except PowerFlowError as exc:
        row.update(status="failed", reason=f"no power-flow solution: {exc}")
    except Exception as exc:  # a point that fails is a row, whatever the cause
        row.update(status="failed", reason=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - started
    return row


def _evaluate(params: dict[str, Any], run: dict[str, float], row: dict[str, Any]) -> None:
    dt = run["dt"]
    condition = Condition(f"{params['p78_mw']:g}MW-{params['tie_km']:g}km",
                          params["p78_mw"], params["tie_km"])
    event = disturbance_event(params["disturbance"], params["start_s"])
    ambient = None if params["seed"] is None else Ambient(seed=params["seed"])
    setting = params["setting"]
    ctl = study_addon(setting)
    plant = TwoAreaPlant(condition, parse_setting(setting).plant, dt, events=(event,),
                         load_model=params["load_model"], ambient=ambient)
    plant.reset()
    start = event.end_s + run["window_delay_s"]
    end = start + run["window_s"]
    rec = Recorder(round(end / dt) + 2, dt, 0.0)
    synchronous = advance(plant, ctl, end, rec)
    row["simulated_s"] = rec.n * dt
    if not synchronous:
        row.update(status="failed", reason=f"diverged: lost synchronism by t = "
                                           f"{rec.n * dt:.2f} s")
        return
    t, p78 = rec.t[: rec.n], rec.p78[: rec.n]
    window = t >= start
    row["p78_rms_mw"] = window_rms(t, p78, start, run["window_s"])
    row["saturated_share"] = float(np.mean(np.abs(rec.u[: rec.n][window]) >= SATURATED))
    try:
        fit = analyse(t, p78, start=start, end=float(t[-1]))
        mode = dominant_mode(fit, *INTER_AREA_BAND_HZ)
    except RingdownError as exc:
        row["reason"] = f"no mode estimate: {exc}"
        return
    row.update(freq_hz=mode.freq_hz, damping_ratio=mode.damping_ratio, snr_db=fit.snr_db)


def read_journal(folder: Path) -> dict[str, dict]:
    """The rows already in ``folder``'s journal by key (the last row of a key wins; a line
    cut short by a crash is skipped)."""
    rows: dict[str, dict] = {}
    path = folder / JOURNAL
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "key" in row:
            rows[row["key"]] = row
    return rows


def _end_torn_line(path: Path) -> None:
    """End a journal line cut short by a crash, so that the next row starts a line."""
    if path.exists() and path.stat().st_size:
        with path.open("rb+") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                f.write(b"\n")


def with_ratios(rows: list[dict], baseline: str) -> list[dict]:
    """Each row's rms_ratio: its P78 RMS over the baseline setting's in the same case."""
    reference = {case_key(r): r["p78_rms_mw"] for r in rows
                 if r["setting"] == baseline and r["status"] == "ok"}
    out = []
    for r in rows:
        ref = reference.get(case_key(r))
        ratio = (r["p78_rms_mw"] / ref if r["p78_rms_mw"] is not None and ref else None)
        out.append({**r, "rms_ratio": ratio})
    return out


def write_table(rows: list[dict], folder: Path) -> dict[str, Path]:
    """sweep.parquet and sweep.csv, one row per point in the spec's order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths = {"parquet": folder / "sweep.parquet", "csv": folder / "sweep.csv"}
    columns = {c: [r.get(c) for r in rows] for c in COLUMNS}
    types = {c: pa.float64() for c in ("p78_mw", "tie_km", "start_s", *FIGURE_COLUMNS[2:10])}
    types.update(seed=pa.int64())
    table = pa.table({c: pa.array(v, type=types.get(c, pa.string())) for c, v in
                      columns.items()})
    pq.write_table(table, paths["parquet"])
    with paths["csv"].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return paths


@dataclass
class SweepResult:
    rows: list[dict]
    ran: int
    """Points this call finished (the others were done already, or not reached)."""
    interrupted: bool
    wall_s: float
    paths: dict[str, Path]


def run_sweep(spec: SweepSpec, out: Path, engine: EngineSpec = EMBEDDED,
              on_row: Callable[[dict], None] | None = None) -> SweepResult:
    """Run the points of ``spec`` not done in ``out`` yet, then write the table and figures
    of every finished one. Ctrl-C stops the run and still writes them (``interrupted``)."""
    from tools.studies.sweep_figures import write_figures

    started = time.perf_counter()
    version = package_version()
    todo_all = points(spec, version)
    out.mkdir(parents=True, exist_ok=True)
    done = {k: r for k, r in read_journal(out).items() if r.get("status") in DONE}
    todo = [p for p in todo_all if p.key not in done]
    ran = 0
    interrupted = False
    if todo:
        _end_torn_line(out / JOURNAL)
        with (out / JOURNAL).open("a") as journal:
            def keep(k: int, row: Any) -> None:
                nonlocal ran
                if isinstance(row, BaseException):  # the worker died: a row, run again next
                    row = {"key": todo[k].key, **dict(todo[k].params), "status": "lost",
                           "reason": f"{type(row).__name__}: {row}", "version": version}
                journal.write(json.dumps(row) + "\n")
                journal.flush()
                done[row["key"]] = row
                ran += 1
                if on_row is not None:
                    on_row(row)

            try:
                with Engine(engine) as running:
                    running.map(evaluate_point, todo, f"{len(todo)} points", on_result=keep,
                                errors="return")
            except KeyboardInterrupt:
                interrupted = True
    rows = with_ratios([done[p.key] for p in todo_all if p.key in done], spec.baseline)
    wall = time.perf_counter() - started
    paths = write_table(rows, out)
    meta = {"spec": spec.source, "version": version, "points": len(todo_all),
            "finished": len(rows), "ran": ran, "failed": sum(r["status"] != "ok" for r in rows),
            "interrupted": interrupted, "wall_s": wall,
            "scheduler": engine.scheduler, "workers": engine.workers}
    (out / "sweep-meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    paths["meta"] = out / "sweep-meta.json"
    if rows:
        paths.update(write_figures(rows, spec, out / "figures"))
    return SweepResult(rows, ran, interrupted, wall, paths)


def estimate(spec: SweepSpec, out: Path, workers: int | None = None) -> dict[str, Any]:
    """The point count and an estimated wall time: each setting's cost per simulated second
    from the rows already in ``out``, or from one point per setting evaluated here now."""
    version = package_version()
    todo_all = points(spec, version)
    journal = read_journal(out)
    done = {k for k, r in journal.items() if r.get("status") in DONE}
    todo = [p for p in todo_all if p.key not in done]
    known: dict[str, list[float]] = {}
    for r in journal.values():
        if r.get("status") == "ok" and r.get("simulated_s"):
            known.setdefault(r["setting"], []).append(r["wall_s"] / r["simulated_s"])
    source = "rows already in the output folder"
    missing = [s for s in spec.settings if s not in known]
    if missing:
        warm_kernels()
        source = "one point per setting evaluated now" if len(missing) == len(
            spec.settings) else "earlier rows, and one point per new setting evaluated now"
        for setting in missing:
            point = next(p for p in todo_all if p.param("setting") == setting)
            row = evaluate_point(point)
            known[setting] = [row["wall_s"] / max(row["simulated_s"], 1e-9)]
    per_s = {s: statistics.median(v) for s, v in known.items()}
    window = spec.run["window_delay_s"] + spec.run["window_s"]
    cost = sum(per_s[p.param("setting")] * (p.param("start_s") + 0.2 + window)
               for p in todo)
    n = workers or os.cpu_count() or 1
    return {"points": len(todo_all), "done": len(todo_all) - len(todo), "to_run": len(todo),
            "cases": len({case_key(dict(p.params)) for p in todo_all}),
            "settings": spec.settings, "workers": n,
            "wall_per_simulated_s": per_s, "estimated_s": cost / n, "estimate_from": source}


def format_estimate(e: dict[str, Any]) -> str:
    minutes = e["estimated_s"] / 60.0
    lines = [f"{e['points']} points ({e['cases']} cases x {len(e['settings'])} settings: "
             f"{', '.join(e['settings'])}); {e['done']} done, {e['to_run']} to run",
             f"estimated {e['estimated_s']:.0f} s ({minutes:.1f} min) on {e['workers']} "
             f"workers, from {e['estimate_from']} (wall per simulated second: " + ", ".join(
                 f"{s} {1e3 * v:.1f} ms" for s, v in e["wall_per_simulated_s"].items()) + ")"]
    return "\n".join(lines)


def summary_text(result: SweepResult, spec: SweepSpec) -> str:
    """Per setting: points, failures and the median figures."""
    lines = [f"| setting | points | failed | damping median (%) | P78 RMS median (MW) | "
             f"RMS ratio to {spec.baseline} median | saturated share max |",
             "|---|---|---|---|---|---|---|"]
    for setting in spec.settings:
        rows = [r for r in result.rows if r["setting"] == setting]
        ok = [r for r in rows if r["status"] == "ok"]

        def median(key: str, scale: float = 1.0, rows: list[dict] = ok) -> str:
            values = [r[key] for r in rows if r.get(key) is not None
                      and math.isfinite(r[key])]
            return f"{scale * statistics.median(values):.3g}" if values else "-"

        saturated = [r["saturated_share"] for r in ok if r["saturated_share"] is not None]
        lines.append(f"| {setting} | {len(rows)} | {len(rows) - len(ok)} | "
                     f"{median('damping_ratio', 100.0)} | {median('p78_rms_mw')} | "
                     f"{median('rms_ratio')} | "
                     f"{max(saturated) if saturated else '-'} |")
    return "\n".join(lines)

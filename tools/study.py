"""Studies over batch runs: the paper's Table II and the simplex tuning of the UPFC PI gains.

Table II: every Table I run (condition and disturbance) under ``none``, ``pi``, ``pi+st`` (the
self-tuning add-on in service, started warm from the model it commissioned itself at
condition II), ``pi+st-fixed`` and ``pi+st-spec`` (and, when tuned gains are given, ``pi``
with them), each a batch simulation in a worker process; the inter-area mode is estimated
from the tie-line power P78 by the matrix pencil (``tools.ringdown``) over a window that opens
after the disturbance is cleared, as the paper applies Prony analysis to the short-circuit
response of P78.

PI tuning: the paper's UPFC PI gains were "optimised using multiple time-domain simulation
based simplex" at condition II (its ref. [19]); here scipy's Nelder-Mead minimises the summed
ITAE of the P78 deviation over that condition's disturbances.
"""

import csv
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, fields
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from controller.profiles import warm_model
from emulator.scenarios import TABLE_I, Scenario, load_scenario
from emulator.two_area import UpfcModel
from tools.figures import pyplot
from tools.ringdown import RingdownError, analyse, dominant_mode
from tools.simulate import SimulationResult, make_plant, simulate, write_outputs

SETTINGS = ("none", "pi", "pi+st")
"""The settings the Table II targets order; the table adds pi+st-fixed and pi+st-spec."""
EXTRA_ADDONS = ("pi+st-fixed", "pi+st-spec")
TUNED_LABEL = "pi-tuned"
"""The extra Table II column: ``pi`` with the gains found by ``tune-pi``."""
PAPER_TABLE_II = {
    "I": {"none": (0.46, 2.4), "pi": (0.54, 7.61), "pi+st": (0.55, 24.0), "improvement": 22.0},
    "II": {"none": (0.44, 5.1), "pi": (0.57, 9.85), "pi+st": (0.58, 14.0), "improvement": 9.0},
    "III": {"none": (0.43, 5.3), "pi": (0.52, 5.74), "pi+st": (0.54, 18.0), "improvement": 14.0},
    "IV": {"none": (0.46, 3.8), "pi": (0.55, 6.21), "pi+st": (0.57, 21.0), "improvement": 17.0},
}
"""The paper's Table II: (frequency Hz, damping ratio %) per setting, and its "overall damping
improvement" (%), which matches pi+st minus none in percentage points."""
INTER_AREA_BAND_HZ = (0.2, 0.8)
"""Where the inter-area mode lies in every condition (paper: 0.43-0.58 Hz; ours 0.43-0.48)."""
WINDOW_DELAY_S = 0.5
"""The analysis window opens this long after the last event ends (fault cleared)."""
DEFAULT_DURATION_S = 20.0
TUNABLE_GAINS = ("kp_p", "ki_p", "kp_q", "ki_q")
"""The series converter's d-q PI gains (the paper's Table IV "series VSC d-q control")."""
GAIN_BOUNDS = (1e-4, 100.0)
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
    """pi+st starts warm from its packaged condition-II commissioning (``warm_model``)."""


def analysis_window(scenario: Scenario, last_sample_s: float) -> tuple[float, float]:
    """From WINDOW_DELAY_S after the last disturbance is over (a line out for good counts
    from its start) to the run's last sample."""
    return scenario.disturbance_end_s(last_sample_s) + WINDOW_DELAY_S, last_sample_s


def upfc_model(gains: Iterable[tuple[str, float]] = ()) -> UpfcModel:
    """The default UPFC with some PI gains replaced (names checked)."""
    gains = dict(gains)
    known = {f.name for f in fields(UpfcModel)}
    unknown = sorted(set(gains) - known)
    if unknown:
        raise ValueError(f"unknown UPFC parameters {unknown}; known: {sorted(known)}")
    return UpfcModel(**gains)


def study_row(run: StudyRun) -> dict:
    """Simulate one study run (writing its folder when asked) and estimate its mode; runs in
    a worker process, so only the row travels back."""
    scenario = load_scenario(run.scenario)
    plant = make_plant(scenario, run.setting, run.dt, upfc=upfc_model(run.gains))
    result = simulate(scenario, run.setting, dt=run.dt, duration=run.duration_s, plant=plant,
                      st_params=dict(run.st_params), delay_s=run.delay_s,
                      meas_delay_s=run.meas_delay_s,
                      addon_model=warm_model() if run.warm else None)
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
                                                 result.summary.get("addon_mode"))}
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


def run_all(runs: Sequence[StudyRun], workers: int | None = None,
            progress: bool = True) -> list[dict]:
    """Rows of ``runs`` in order, computed in worker processes across the cores."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(runs)))
    rows: list[dict | None] = [None] * len(runs)
    from rich.progress import Progress

    with Progress(disable=not progress, transient=False) as bar, ProcessPoolExecutor(
            max_workers=workers, mp_context=get_context("spawn")) as pool:
        task = bar.add_task(f"{len(runs)} batch runs on {workers} workers", total=len(runs))
        futures = {pool.submit(study_row, run): k for k, run in enumerate(runs)}
        for future in as_completed(futures):
            rows[futures[future]] = future.result()
            bar.advance(task)
    return rows


def table2_runs(out: Path | None, scenarios: Sequence[str] = TABLE_I,
                duration_s: float = DEFAULT_DURATION_S, dt: float = 1e-3,
                tuned_gains: dict | None = None, st_params: dict | None = None
                ) -> list[StudyRun]:
    """Every scenario under every setting (pi+st warm, in service), the fixed and SPEC-ST
    add-ons, and ``pi-tuned`` when gains are given; ``st_params`` override the self-tuning
    add-on's parameters in the ``pi+st`` column."""
    st = tuple(sorted((st_params or {}).items()))
    columns = [(s, s, (), st if s == "pi+st" else ()) for s in (*SETTINGS, *EXTRA_ADDONS)]
    if tuned_gains:
        columns.append(("pi", TUNED_LABEL, tuple(sorted(tuned_gains.items())), ()))
    return [StudyRun(name, setting, label, duration_s, dt, gains, params,
                     None if out is None else str(out / "runs" / name / label),
                     warm=setting == "pi+st")
            for name in scenarios for setting, label, gains, params in columns]


def table2(out: Path, scenarios: Sequence[str] = TABLE_I,
           duration_s: float = DEFAULT_DURATION_S, dt: float = 1e-3,
           tuned_gains: dict | None = None, st_params: dict | None = None,
           workers: int | None = None, progress: bool = True) -> dict:
    """Run the Table II study into ``out``: table2.{md,csv,json}, figures/, runs/."""
    for name in scenarios:
        load_scenario(name)  # a bad name fails before any worker starts
    started = time.perf_counter()
    runs = table2_runs(out, scenarios, duration_s, dt, tuned_gains, st_params)
    rows = run_all(runs, workers, progress)
    wall = time.perf_counter() - started
    verdict = assess(rows)
    meta = {"scenarios": list(scenarios), "duration_s": duration_s, "dt": dt,
            "tuned_gains": tuned_gains, "st_params": st_params or {}, "wall_s": wall,
            "band_hz": list(INTER_AREA_BAND_HZ), "window_delay_s": WINDOW_DELAY_S}
    out.mkdir(parents=True, exist_ok=True)
    (out / "table2.json").write_text(json.dumps(rows, indent=2) + "\n")
    (out / "table2-meta.json").write_text(
        json.dumps({**meta, "verdict": verdict}, indent=2) + "\n")
    write_csv(rows, out / "table2.csv")
    (out / "table2.md").write_text(table2_markdown(rows, verdict, meta))
    figures = write_figures(out, scenarios)
    return {"rows": rows, "verdict": verdict, "meta": meta, "figures": figures}


def write_csv(rows: list[dict], path: Path) -> None:
    keys = ["condition", "disturbance", "setting", "freq_hz", "damping_ratio", "amplitude_mw",
            "snr_db", "p78_rms_mw", "completed", "wall_s", "note"]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _damping(rows: list[dict], scenario: str, label: str) -> float | None:
    for r in rows:
        if f"{r['condition']}-{r['disturbance']}" == scenario and r["setting"] == label:
            return r["damping_ratio"]
    return None


def assess(rows: list[dict]) -> dict:
    """The targets: pi+st > pi > none in every run (each by more than ORDER_MARGIN); the ST's
    gain over pi at least pi's gain over none in at least three of the four conditions
    (condition means of the damping)."""
    scenarios = list(dict.fromkeys(f"{r['condition']}-{r['disturbance']}" for r in rows))
    ordered = {}
    for name in scenarios:
        z = [_damping(rows, name, s) for s in SETTINGS]
        ordered[name] = (None not in z and z[2] - z[1] > ORDER_MARGIN
                         and z[1] - z[0] > ORDER_MARGIN)
    conditions = {}
    for cond in dict.fromkeys(name.partition("-")[0] for name in scenarios):
        names = [n for n in scenarios if n.partition("-")[0] == cond]
        means = {}
        for s in SETTINGS:
            values = [_damping(rows, n, s) for n in names]
            means[s] = None if None in values else float(np.mean(values))
        if None in means.values():
            conditions[cond] = {"mean_damping": means, "st_gain_pp": None, "pi_gain_pp": None,
                                "st_gain_at_least_pi_gain": False}
            continue
        st_gain = 100 * (means["pi+st"] - means["pi"])
        pi_gain = 100 * (means["pi"] - means["none"])
        conditions[cond] = {"mean_damping": means, "st_gain_pp": st_gain, "pi_gain_pp": pi_gain,
                            "st_gain_at_least_pi_gain": st_gain >= pi_gain}
    met = sum(c["st_gain_at_least_pi_gain"] for c in conditions.values())
    return {"ordered_in_every_run": all(ordered.values()), "ordered": ordered,
            "conditions": conditions, "conditions_st_gain_at_least_pi_gain": met,
            "target_met": all(ordered.values()) and met >= min(3, len(conditions))}


def _cell(row: dict | None) -> tuple[str, str]:
    if row is None or row["damping_ratio"] is None:
        return "-", "-"
    return f"{row['freq_hz']:.3f}", f"{100 * row['damping_ratio']:.2f}"


def table2_markdown(rows: list[dict], verdict: dict, meta: dict) -> str:
    """The paper's layout, ours beside the paper's, then the targets and the caveats."""
    labels = list(dict.fromkeys(r["setting"] for r in rows))
    scenarios = list(dict.fromkeys(f"{r['condition']}-{r['disturbance']}" for r in rows))
    by_key = {(f"{r['condition']}-{r['disturbance']}", r["setting"]): r for r in rows}
    lines = ["# Table II: inter-area oscillation damping", "",
             f"Batch runs of {meta['duration_s']:g} s at dt = {meta['dt'] * 1e3:g} ms; mode of "
             f"P78 in {meta['band_hz'][0]}-{meta['band_hz'][1]} Hz by the matrix pencil over "
             f"[fault cleared + {meta['window_delay_s']} s, end]; damping ratio in %. "
             f"{len(rows)} runs in {meta['wall_s']:.0f} s.", ""]
    head = ["Condition", "Run"]
    for label in labels:
        head += [f"{label} f (Hz)", f"{label} zeta (%)"]
    head += ["improvement (pp)", "paper none f / zeta", "paper pi f / zeta",
             "paper pi+st f / zeta", "paper improvement (%)"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in scenarios:
        cond = name.partition("-")[0]
        cells = [cond, name]
        for label in labels:
            cells += list(_cell(by_key.get((name, label))))
        z_st, z_none = _damping(rows, name, "pi+st"), _damping(rows, name, "none")
        cells.append("-" if None in (z_st, z_none) else f"{100 * (z_st - z_none):+.2f}")
        paper = PAPER_TABLE_II.get(cond)
        if paper:
            cells += [f"{paper[s][0]} / {paper[s][1]}" for s in SETTINGS]
            cells.append(f"{paper['improvement']:g}")
        else:
            cells += ["-"] * 4
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "P78 oscillation RMS over the window (MW, deviation from the final value):", "",
              "| Run | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for name in scenarios:
        lines.append(f"| {name} | " + " | ".join(
            f"{by_key[(name, label)]['p78_rms_mw']:.2f}" if (name, label) in by_key else "-"
            for label in labels) + " |")
    adapted = [r for r in rows if r["setting"] == "pi+st" and r.get("alpha_range")]
    if adapted:
        lines += ["", "The self-tuning add-on (pi+st) in each run: alpha's range, the mode its "
                  "law works on, and the mode of its identifier's estimate at the end of the "
                  "run (after the fault):", "",
                  "| Run | alpha min | alpha max | law's mode (Hz / %) | identified at the end "
                  "(Hz / %) |", "|---|---|---|---|---|"]
        for r in adapted:
            law, ident = r["law_mode"], r["identified_mode"]
            lines.append(f"| {r['condition']}-{r['disturbance']} | {r['alpha_range'][0]:.4f} | "
                         f"{r['alpha_range'][1]:.4f} | {law['freq_hz']:.3f} / "
                         f"{100 * law['damping_ratio']:.1f} | {ident['freq_hz']:.3f} / "
                         f"{100 * ident['damping_ratio']:.1f} |")
    notes = [r for r in rows if r["note"]]
    if notes:
        lines += ["", "Runs without a mode estimate:", ""]
        lines += [f"- {r['condition']}-{r['disturbance']} {r['setting']}: {r['note']}"
                  for r in notes]
    lines += ["", "## Targets", "",
              f"- pi+st > pi > none in every run: **{_yes(verdict['ordered_in_every_run'])}** "
              f"({', '.join(f'{n} {_yes(ok)}' for n, ok in verdict['ordered'].items())})",
              "- pi+st gains at least as much over pi as pi over none (condition means), in at "
              f"least 3 of 4 conditions: **{verdict['conditions_st_gain_at_least_pi_gain']} of "
              f"{len(verdict['conditions'])}**"]
    for cond, c in verdict["conditions"].items():
        if c["st_gain_pp"] is not None:
            lines.append(f"  - {cond}: pi+st - pi = {c['st_gain_pp']:+.2f} pp, "
                         f"pi - none = {c['pi_gain_pp']:+.2f} pp")
    lines += [f"- all targets met: **{_yes(verdict['target_met'])}**", ""]
    return "\n".join(lines) + "\n"


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


FIGURES = (
    ("fig10", "I-A", "p78", "Tie-line power flow response to a Type A disturbance"),
    ("fig11", "I-A", "m_se", "Overall modulation of m_se for a Type A disturbance"),
    ("fig12", "I-A", "u_alpha", "ST controller output for a Type A disturbance"),
    ("fig14", "I-A", "theta", "Identified system parameters for a Type A disturbance"),
    ("fig15", "I-A", "poles", "The law's mode: model pole and shifted pole, 1-6 s"),
    ("fig16", "I-B", "p78_alpha", "Type B disturbance: tie-line power and alpha"),
    ("fig17", "II-C", "p78", "System response to a Type C disturbance"),
    ("fig18", "II-D", "p78", "Inter-area power oscillations for a Type D disturbance"),
    ("fig19a", "III-E", "p78", "System response to a Type E disturbance"),
    ("fig19b", "III-F", "p78", "System response to a Type F disturbance"),
    ("fig20", "IV-G", "p78", "Power damping comparison for a Type G disturbance"),
)
"""The paper's Figs. 10-12, 14, 16-20: (file stem, run, panels, caption)."""


def load_run(folder: Path) -> dict[str, np.ndarray]:
    """The columns of a run folder's run.csv by name."""
    path = folder / "run.csv"
    with path.open() as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, k] for k, name in enumerate(names)}


def write_figures(out: Path, scenarios: Sequence[str]) -> list[Path]:
    """The paper's figures for the runs the study holds; returns the files written."""
    plt = pyplot()
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, name, panels, caption in FIGURES:
        if name not in scenarios:
            continue
        runs = {s: load_run(out / "runs" / name / s) for s in ("pi", "pi+st")
                if (out / "runs" / name / s / "run.csv").exists()}
        if "pi+st" not in runs:
            continue
        if panels == "poles":
            written.append(_pole_figure(runs["pi+st"], folder / f"{stem}-{name}.png",
                                        f"{name}: {caption}"))
            continue
        draw = _PANELS[panels]
        fig, axes = plt.subplots(len(draw), 1, figsize=(9, 3.2 * len(draw)), sharex=True,
                                 squeeze=False)
        for ax, panel in zip(axes[:, 0], draw, strict=True):
            panel(ax, runs)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
        axes[-1, 0].set_xlabel("time (s)")
        fig.suptitle(f"{name}: {caption}")
        fig.tight_layout()
        path = folder / f"{stem}-{name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def _p78(ax, runs):
    for setting, run in runs.items():
        ax.plot(run["t"], run["p78_mw"], label=f"P78, {setting}", lw=1)
    ax.set_ylabel("P78 (MW)")


def _m_se(ax, runs):
    run = runs["pi+st"]
    ax.plot(run["t"], run["m_se"] - run["delta_m_se"], label="m_se of the PI", lw=1)
    ax.plot(run["t"], run["delta_m_se"], label="delta m_se of the ST (u)", lw=1)
    ax.plot(run["t"], run["m_se"], label="m_se applied", lw=1, alpha=0.7)
    ax.set_ylabel("modulation index")


def _u(ax, runs):
    run = runs["pi+st"]
    ax.plot(run["t"], run["delta_m_se"], label="u = delta m_se", lw=1)
    ax.set_ylabel("u")


def _alpha(ax, runs):
    run = runs["pi+st"]
    ax.plot(run["t"], run["alpha"], label="alpha", lw=1, color="tab:red")
    ax.set_ylabel("alpha")


def _theta(prefix: str) -> Callable:
    def panel(ax, runs):
        run = runs["pi+st"]
        for name in (k for k in run if k[0] == prefix and k[1:].isdigit()):
            ax.plot(run["t"], run[name], label=name, lw=1)
        ax.set_ylabel(f"identified {prefix}'s")
    return panel


def _pole_figure(run: dict[str, np.ndarray], path: Path, title: str,
                 window: tuple[float, float] = (1.0, 6.0)) -> Path:
    """The paper's Fig. 15 for the add-on: the z-plane (20 ms) pole of the mode its law works
    on, and where the pole-shift moved it (alpha p) at each sample of the window."""
    plt = pyplot()
    t = run["t"]
    m = (t >= window[0]) & (t <= window[1]) & np.isfinite(run["mode_hz"])
    f, zeta, alpha = run["mode_hz"][m], run["mode_damping"][m], run["alpha"][m]
    w = 2 * np.pi * f / np.sqrt(np.maximum(1.0 - zeta ** 2, 1e-12))
    p = np.exp((-zeta * w + 1j * 2 * np.pi * f) * 0.02)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    circle = np.exp(1j * np.linspace(0.0, np.pi / 2, 200))
    ax.plot(circle.real, circle.imag, color="0.6", lw=0.8, label="unit circle")
    ax.plot(p.real, p.imag, "*", color="tab:blue", ms=9, label="model (open loop)")
    shifted = alpha * p
    image = ax.scatter(shifted.real, shifted.imag, c=t[m], marker="x", cmap="viridis",
                       label="alpha p (closed loop, designed)")
    fig.colorbar(image, ax=ax, label="time (s)")
    if p.size:
        lo = min(shifted.real.min(), p.real.min()) - 0.01
        ax.set_xlim(lo, 1.002)
        ax.set_ylim(0.0, max(p.imag.max(), 0.01) * 1.5)
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _mode(ax, runs):
    run = runs["pi+st"]
    ax.plot(run["t"], run["mode_hz"], label="mode frequency (Hz)", lw=1)
    ax.plot(run["t"], 10.0 * run["mode_damping"], label="mode damping (x10)", lw=1)
    ax.plot(run["t"], run["validity"], label="validity, model in service", lw=1)
    ax.set_ylabel("the law's model")


_PANELS = {"p78": (_p78,), "m_se": (_m_se,), "u_alpha": (_u, _alpha),
           "theta": (_theta("a"), _theta("b"), _mode), "p78_alpha": (_p78, _alpha)}


# --- delay margin ----------------------------------------------------------------------------

DELAY_PATHS = ("control", "measurement")


def delay_margin(out: Path, scenario: str = "I-A", delays: Sequence[float] | None = None,
                 duration_s: float = DEFAULT_DURATION_S, workers: int | None = None,
                 progress: bool = True, path: str = "control") -> dict:
    """The add-on's delay margin: the largest added control delay up to which pi+st still
    damps the inter-area mode better than pi (by more than ORDER_MARGIN) at every delay tried.
    The paper's "communication delays" future work; writes delay-margin.{json,md,png}."""
    delays = [round(d, 6) for d in (np.arange(0.0, 0.3001, 0.02) if delays is None
                                    else delays)]
    if not delays or min(delays) < 0.0:
        raise ValueError(f"delays must be non-negative seconds, got {delays}")
    if path not in DELAY_PATHS:
        raise ValueError(f"path must be one of {DELAY_PATHS}, got {path!r}")
    load_scenario(scenario)
    key = "delay_s" if path == "control" else "meas_delay_s"
    runs = [StudyRun(scenario, "pi", "pi", duration_s)] + [
        StudyRun(scenario, "pi+st", f"pi+st@{d:g}", duration_s, warm=True, **{key: d})
        for d in delays]
    rows = run_all(runs, workers, progress)
    pi = rows[0]["damping_ratio"]
    by_delay = [{"delay_s": d, **{k: r[k] for k in ("freq_hz", "damping_ratio", "p78_rms_mw",
                                                    "completed", "note")}}
                for d, r in zip(delays, rows[1:], strict=True)]
    pi_rms = rows[0]["p78_rms_mw"]
    for row in by_delay:
        row["damps_better"] = (row["damping_ratio"] is not None and pi is not None
                               and row["damping_ratio"] - pi > ORDER_MARGIN)
        row["rms_not_worse"] = row["p78_rms_mw"] <= pi_rms
    margin = _last_holding(by_delay, "damps_better")
    margin_rms = _last_holding(by_delay, "rms_not_worse")
    result = {"scenario": scenario, "path": path, "pi_damping_ratio": pi,
              "pi_p78_rms_mw": pi_rms,
              "rows": by_delay, "margin_s": margin, "margin_rms_s": margin_rms,
              "largest_tried_s": delays[-1], "duration_s": duration_s}
    out.mkdir(parents=True, exist_ok=True)
    (out / "delay-margin.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [f"# Delay margin of the add-on, {scenario}", "",
             f"pi alone: damping {_percent(pi)}; the add-on's {path}s delayed on their way "
             f"(bridge.delay); {duration_s:g} s batch runs.", "",
             f"pi's P78 oscillation RMS: {pi_rms:.2f} MW.", "",
             "| added delay (ms) | pi+st damping (%) | damps better | P78 RMS (MW) | "
             "RMS not worse |", "|---|---|---|---|---|"]
    for row in by_delay:
        lines.append(f"| {1e3 * row['delay_s']:g} | {_percent(row['damping_ratio'])} | "
                     f"{_yes(row['damps_better'])} | {row['p78_rms_mw']:.2f} | "
                     f"{_yes(row['rms_not_worse'])} |")
    lines += ["", f"**Delay margin (damping ratio, the issue's measure): "
                  f"{_margin_text(margin, delays[-1])}**; by the P78 oscillation RMS: "
                  f"{_margin_text(margin_rms, delays[-1])} (each: the largest delay up to which "
                  "every delay tried holds)", ""]
    (out / "delay-margin.md").write_text("\n".join(lines))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot([1e3 * r["delay_s"] for r in by_delay],
            [np.nan if r["damping_ratio"] is None else 100 * r["damping_ratio"]
             for r in by_delay], "o-", label="pi+st")
    if pi is not None:
        ax.axhline(100 * pi, color="tab:gray", ls="--", label="pi")
    ax.set_xlabel("added control delay (ms)")
    ax.set_ylabel("inter-area damping (%)")
    ax.set_title(f"{scenario}: damping against the add-on's loop delay")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "delay-margin.png", dpi=100)
    plt.close(fig)
    return result


def _last_holding(rows: list[dict], key: str) -> float | None:
    margin = None
    for row in rows:
        if not row[key]:
            break
        margin = row["delay_s"]
    return margin


def _margin_text(margin: float | None, largest: float) -> str:
    if margin is None:
        return "none"
    return f"at least {1e3 * margin:g} ms (the largest tried)" if margin >= largest \
        else f"{1e3 * margin:g} ms"


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.2f}"


# --- PI tuning -------------------------------------------------------------------------------

def itae(result: SimulationResult, start_s: float) -> float:
    """Integral of (t - start) |P78 - P78 before the disturbance| dt, in pu s^2."""
    t = result.column("t")
    p78 = result.column("p78_mw") / 100.0
    after = t >= start_s
    before = p78[~after][-1] if (~after).any() else p78[0]
    return float(np.sum((t[after] - start_s) * np.abs(p78[after] - before)) * result.dt)


def tune_pi(condition: str = "II", names: Sequence[str] = TUNABLE_GAINS,
            duration_s: float = 15.0, dt: float = 1e-3, max_evals: int = 80,
            progress: Callable[[int, float, dict], None] | None = None) -> dict:
    """Nelder-Mead over log10 of the series PI gains on the condition's Table I runs."""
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
    evaluations = []

    def objective(x: np.ndarray) -> float:
        gains = dict(zip(names, (10.0 ** np.clip(x, lo, hi)).tolist(), strict=True))
        total = 0.0
        for sc in scenarios:
            plant = make_plant(sc, "pi", dt, upfc=UpfcModel(**gains))
            result = simulate(sc, "pi", dt=dt, duration=duration_s, plant=plant)
            start = min(e.start_s for e in sc.events)
            # a run that loses synchronism scores as if it had not damped at all
            total += itae(result, start) if result.summary["completed"] else 1e3
        total += 1e3 * float(np.sum(np.abs(x - np.clip(x, lo, hi))))
        evaluations.append(total)
        if progress:
            progress(len(evaluations), total, gains)
        return total

    started = time.perf_counter()
    initial = objective(x0)
    best = minimize(objective, x0, method="Nelder-Mead",
                    options={"maxfev": max_evals, "xatol": 0.01, "fatol": 1e-4,
                             "initial_simplex": _initial_simplex(x0)})
    tuned = dict(zip(names, (10.0 ** np.clip(best.x, lo, hi)).tolist(), strict=True))
    return {"condition": condition, "runs": [s.name for s in scenarios],
            "objective": "sum over the runs of integral (t - t_fault) |P78 - P78(t_fault)| dt "
                         "(pu s^2), over a run of duration_s",
            "duration_s": duration_s, "initial_gains": {n: getattr(default, n) for n in names},
            "initial_objective": initial, "tuned_gains": tuned,
            "tuned_objective": float(best.fun), "evaluations": len(evaluations),
            "converged": bool(best.success), "message": str(best.message),
            "wall_s": time.perf_counter() - started}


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

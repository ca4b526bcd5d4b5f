"""The paper's Table II: every Table I run (condition and disturbance) under ``none``,
``pi`` (Table IV's gains), ``pi+st`` (the self-tuning add-on in service, started warm from
the model it commissioned itself at condition II), and beside them ``pi-soft`` (the earlier
gains), ``pi+st-frozen`` (warm too), ``pi+st-fixed``, ``pi+st-spec`` and ``pi+pod`` (and, when
tuned gains are given, ``pi`` with them), each a batch simulation in a worker process; the
inter-area mode is estimated from P78 as the paper applies Prony analysis to the
short-circuit response of P78 (``tools.studies.runs``). Each row also carries the paper's
Fig. 13 figures (|dV7|, the DC link), the add-on's control effort and, for a law with a
small-signal form, the inter-area eigenvalue of the linearised plant closed with the law as
it stood at the end of the run."""

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bridge.wire import SAMPLE_TIME_S
from controller.profiles import WARM_MODEL_FILES
from emulator.scenarios import TABLE_I, load_scenario
from tools.analysis.figures import pyplot
from tools.studies.engine import EMBEDDED, EngineSpec
from tools.studies.runs import (
    DEFAULT_DURATION_S,
    INTER_AREA_BAND_HZ,
    ORDER_MARGIN,
    WINDOW_DELAY_S,
    StudyRun,
    run_all,
    write_csv,
    yes_no,
)

SETTINGS = ("none", "pi", "pi+st")
"""The settings the Table II targets order; the table adds the earlier PI gains (pi-soft),
the frozen, fixed and specified add-ons and the lead-lag POD (pi+pod, tuned at condition II:
``upfc-hil study tune-pod``)."""
EXTRA_SETTINGS = ("pi-soft", "pi+st-frozen", "pi+st-fixed", "pi+st-spec", "pi+pod")
LAWS = ("pi+st", "pi+st-frozen", "pi+pod")
"""The columns whose law has a small-signal form: their end-of-run eigenvalue check."""
TUNED_LABEL = "pi-tuned"
"""The extra Table II column: ``pi`` with the gains found by ``tune-pi``."""
PAPER_TABLE_II: dict[str, dict[str, Any]] = {
    "I": {"none": (0.46, 2.4), "pi": (0.54, 7.61), "pi+st": (0.55, 24.0), "improvement": 22.0},
    "II": {"none": (0.44, 5.1), "pi": (0.57, 9.85), "pi+st": (0.58, 14.0), "improvement": 9.0},
    "III": {"none": (0.43, 5.3), "pi": (0.52, 5.74), "pi+st": (0.54, 18.0), "improvement": 14.0},
    "IV": {"none": (0.46, 3.8), "pi": (0.55, 6.21), "pi+st": (0.57, 21.0), "improvement": 17.0},
}
"""The paper's Table II: (frequency Hz, damping ratio %) per setting, and its "overall damping
improvement" (%), which matches pi+st minus none in percentage points."""

_Pairs = tuple[tuple[str, Any], ...]
"""(name, value) overrides, as StudyRun holds them."""


def table2_runs(out: Path | None, scenarios: Sequence[str] = TABLE_I,
                duration_s: float = DEFAULT_DURATION_S, dt: float = 1e-3,
                tuned_gains: dict | None = None, st_params: dict | None = None
                ) -> list[StudyRun]:
    """Every scenario under every setting (pi+st warm, in service), the fixed and the specified
    add-ons, and ``pi-tuned`` when gains are given; ``st_params`` override the self-tuning
    add-on's parameters in the ``pi+st`` column."""
    st = tuple(sorted((st_params or {}).items()))
    columns: list[tuple[str, str, _Pairs, _Pairs]] = [
        (s, s, (), st if s == "pi+st" else ()) for s in (*SETTINGS, *EXTRA_SETTINGS)]
    if tuned_gains:
        columns.append(("pi", TUNED_LABEL, tuple(sorted(tuned_gains.items())), ()))
    return [StudyRun(name, setting, label, duration_s, dt, gains, params,
                     None if out is None else str(out / "runs" / name / label),
                     warm=setting in WARM_MODEL_FILES)
            for name in scenarios for setting, label, gains, params in columns]


@dataclass(frozen=True)
class Table2Result:
    """What ``table2`` wrote, for its caller: the rows (table2.json), the verdict and meta
    (table2-meta.json) and the figures' paths."""

    rows: list[dict]
    verdict: dict
    meta: dict
    figures: list[Path]


def table2(out: Path, scenarios: Sequence[str] = TABLE_I,
           duration_s: float = DEFAULT_DURATION_S, dt: float = 1e-3,
           tuned_gains: dict | None = None, st_params: dict | None = None,
           engine: EngineSpec = EMBEDDED) -> Table2Result:
    """Run the Table II study into ``out`` on ``engine``: table2.{md,csv,json}, figures/,
    runs/."""
    for name in scenarios:
        load_scenario(name)  # a bad name fails before any worker starts
    started = time.perf_counter()
    runs = table2_runs(out, scenarios, duration_s, dt, tuned_gains, st_params)
    rows = run_all(runs, engine)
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
    return Table2Result(rows, verdict, meta, figures)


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
    ordered: dict[str, bool] = {}
    for name in scenarios:
        z_none, z_pi, z_st = (_damping(rows, name, s) for s in SETTINGS)
        ordered[name] = (z_none is not None and z_pi is not None and z_st is not None
                         and z_st - z_pi > ORDER_MARGIN and z_pi - z_none > ORDER_MARGIN)
    conditions: dict[str, dict[str, Any]] = {}
    for cond in dict.fromkeys(name.partition("-")[0] for name in scenarios):
        names = [n for n in scenarios if n.partition("-")[0] == cond]
        means: dict[str, float | None] = {}
        for s in SETTINGS:
            values = [_damping(rows, n, s) for n in names]
            known = [v for v in values if v is not None]
            means[s] = float(np.mean(known)) if len(known) == len(values) else None
        m_none, m_pi, m_st = (means[s] for s in SETTINGS)
        if m_none is None or m_pi is None or m_st is None:
            conditions[cond] = {"mean_damping": means, "st_gain_pp": None, "pi_gain_pp": None,
                                "st_gain_at_least_pi_gain": False}
            continue
        st_gain = 100 * (m_st - m_pi)
        pi_gain = 100 * (m_pi - m_none)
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
        cells.append("-" if z_st is None or z_none is None
                     else f"{100 * (z_st - z_none):+.2f}")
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
    lines += _frequency_lines(rows, scenarios)
    lines += _effort_lines(by_key, scenarios, labels)
    lines += _self_tuning_lines(rows)
    lines += _eigenvalue_lines(by_key, scenarios, labels)
    notes = [r for r in rows if r["note"]]
    if notes:
        lines += ["", "Runs without a mode estimate:", ""]
        lines += [f"- {r['condition']}-{r['disturbance']} {r['setting']}: {r['note']}"
                  for r in notes]
    lines += ["", "## Targets", "",
              f"- pi+st > pi > none in every run: **{yes_no(verdict['ordered_in_every_run'])}** "
              f"({', '.join(f'{n} {yes_no(ok)}' for n, ok in verdict['ordered'].items())})",
              "- pi+st gains at least as much over pi as pi over none (condition means), in at "
              f"least 3 of 4 conditions: **{verdict['conditions_st_gain_at_least_pi_gain']} of "
              f"{len(verdict['conditions'])}**"]
    for cond, c in verdict["conditions"].items():
        if c["st_gain_pp"] is not None:
            lines.append(f"  - {cond}: pi+st - pi = {c['st_gain_pp']:+.2f} pp, "
                         f"pi - none = {c['pi_gain_pp']:+.2f} pp")
    lines += [f"- all targets met: **{yes_no(verdict['target_met'])}**", ""]
    return "\n".join(lines) + "\n"


def _frequency_lines(rows: list[dict], scenarios: list[str]) -> list[str]:
    """none -> pi: the inter-area frequency's change per condition (mean of its runs), ours
    beside the paper's."""
    lines = ["", "The inter-area frequency from none to pi, condition means (Hz):", "",
             "| Condition | none | pi | change | paper none | paper pi | paper change |",
             "|---|---|---|---|---|---|---|"]
    for cond in dict.fromkeys(n.partition("-")[0] for n in scenarios):
        freq = {}
        for setting in ("none", "pi"):
            values = [r["freq_hz"] for r in rows if r["condition"] == cond
                      and r["setting"] == setting and r["freq_hz"] is not None]
            freq[setting] = float(np.mean(values)) if values else None
        paper = PAPER_TABLE_II.get(cond)
        if freq["none"] is None or freq["pi"] is None or paper is None:
            continue
        lines.append(f"| {cond} | {freq['none']:.3f} | {freq['pi']:.3f} | "
                     f"{freq['pi'] - freq['none']:+.3f} | {paper['none'][0]} | "
                     f"{paper['pi'][0]} | {paper['pi'][0] - paper['none'][0]:+.2f} |")
    return lines


def _effort_lines(by_key: dict, scenarios: list[str], labels: list[str]) -> list[str]:
    """The paper's Fig. 13 figures and the add-on's control effort, from the end of the
    disturbance on."""
    shown = [label for label in labels if label not in ("none",)]
    lines = ["", "Fig. 13 and control effort, from the end of the disturbance on: largest "
             "|dV7| (pu, the paper: within 0.05), largest |v_dc - 1| (pu of 42.4 kV), and for "
             "the add-ons largest |u|, RMS of u, share of samples at the limit:", "",
             "| Run | setting | max dV7 | max dv_dc | max u | u RMS | saturated |",
             "|---|---|---|---|---|---|---|"]
    for name in scenarios:
        for label in shown:
            r = by_key.get((name, label))
            if r is None or r.get("fig13") is None:
                continue
            f, e = r["fig13"], r["control_effort"]
            addon = label not in ("pi", "pi-soft", "pi-tuned")
            lines.append(f"| {name} | {label} | {f['v7_max_dev_after_pu']:.4f} | "
                         f"{f['v_dc_max_dev_after_pu']:.4f} | "
                         + (f"{e['u_max_abs']:.3f} | {e['u_rms_after']:.3f} | "
                            f"{100 * e['saturated_share']:.1f} % |" if addon else "- | - | - |"))
    return lines


def _self_tuning_lines(rows: list[dict]) -> list[str]:
    """The self-tuning add-ons in each run: alpha's range, the CRLS constraint's binds, the
    re-designs, the largest parameter step, the law's mode and the identifier's at the end."""
    adapted = [r for r in rows if r["setting"] in WARM_MODEL_FILES and r.get("alpha_range")]
    if not adapted:
        return []
    lines = ["", "The self-tuning add-ons in each run: alpha's range, how often the CRLS "
             "constraint cut an update, how often the law was re-designed from the running "
             "estimate, the largest parameter step of one update, the mode the law works on "
             "and the mode of the identifier's estimate at the end of the run:", "",
             "| Run | add-on | alpha min | alpha max | constrained | re-designs | largest step "
             "| law's mode (Hz / %) | identified at the end (Hz / %) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in adapted:
        law, ident, counters = r["law_mode"], r["identified_mode"], r["counters"] or {}
        lines.append(f"| {r['condition']}-{r['disturbance']} | {r['setting']} | "
                     f"{r['alpha_range'][0]:.4f} | {r['alpha_range'][1]:.4f} | "
                     f"{counters.get('constrained', 0)} | {counters.get('redesigns', 0)} | "
                     f"{r['largest_step']:.3g} | {law['freq_hz']:.3f} / "
                     f"{100 * law['damping_ratio']:.1f} | {ident['freq_hz']:.3f} / "
                     f"{100 * ident['damping_ratio']:.1f} |")
    return lines


def _eigenvalue_lines(by_key: dict, scenarios: list[str], labels: list[str]) -> list[str]:
    """Each law at its end-of-run design closed with the linearised plant, beside the
    ringdown's damping of the same run."""
    laws = [label for label in labels if label in LAWS]
    lines = ["", "The inter-area mode of the linearised plant closed with each law as it stood "
             "at the end of the run (eigenvalues) beside the matrix pencil's of the run "
             "(damping %; the run is nonlinear where the fault drove the add-on into its "
             "limit, and a self-tuning law changes during the window):", "",
             "| Run | " + " | ".join(f"{law} eig / Prony (diff)" for law in laws) + " |",
             "|---|" + "---|" * len(laws)]
    for name in scenarios:
        cells = []
        for label in laws:
            r = by_key.get((name, label))
            eig = None if r is None else r.get("closed_loop")
            if r is None or eig is None or r["damping_ratio"] is None:
                cells.append("-")
                continue
            z_e, z_p = 100 * eig["damping_ratio"], 100 * r["damping_ratio"]
            cells.append(f"{z_e:.2f} / {z_p:.2f} ({z_e - z_p:+.2f})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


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
    p = np.exp((-zeta * w + 1j * 2 * np.pi * f) * SAMPLE_TIME_S)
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

"""``upfc-hil study crls``: the paper's RLS against its constrained RLS on the UPFC plant
(its Figs. 4-5 and its conclusion that the constraint "ensured favorable control performance
even during large disturbances").

Every Table I run under ``pi`` and under the self-tuning add-on (started warm, as in Table
II) four ways: the constraint of eqs. (9)-(10) on and off, each with the add-on's disturbance
guard (which holds the identifier while the prediction error is far beyond its running RMS)
and without it, so that the fault's samples reach the identifier as they reach the paper's.
Per run: the largest parameter step one update took, how many updates the constraint cut,
the P78 oscillation RMS against ``pi``'s, the inter-area damping and the share of samples at
the add-on's limit; and the paper's Fig. 5, the identified a-parameters through I-A.
"""

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from emulator.scenarios import TABLE_I, load_scenario
from tools.analysis.figures import pyplot
from tools.studies.engine import EMBEDDED, EngineSpec
from tools.studies.runs import DEFAULT_DURATION_S, StudyRun, run_all
from tools.studies.table2 import load_run

NO_GUARD: dict[str, object] = {"freeze_ratio": 1e6, "settle_ratio": 1e6}
"""The guard's thresholds out of reach: no hold, and no settle time (the law follows the
estimate through the ringdown): the identifier and the law run through the disturbance "in
unison", as the paper's."""
VARIANTS: dict[str, dict[str, object]] = {
    "crls": {"constrain": True},
    "rls": {"constrain": False},
    "crls, no guard": {"constrain": True, **NO_GUARD},
    "rls, no guard": {"constrain": False, **NO_GUARD},
}
"""The add-on's overrides per column: the constraint on or off, the guard on or off."""
FIGURE_RUN = "I-A"


@dataclass(frozen=True)
class CrlsResult:
    """The study's table and summary (crls.json) and its figure (None without I-A)."""

    table: list[dict]
    summary: dict
    figure: Path | None


def crls_study(out: Path, scenarios: Sequence[str] = TABLE_I,
               duration_s: float = DEFAULT_DURATION_S,
               engine: EngineSpec = EMBEDDED) -> CrlsResult:
    """Run the study into ``out``: crls.{json,md} and the figure; returns the table."""
    for name in scenarios:
        load_scenario(name)
    runs = [StudyRun(name, "pi", "pi", duration_s) for name in scenarios]
    runs += [StudyRun(name, "pi+st", label, duration_s, st_params=tuple(sorted(v.items())),
                      warm=True,
                      out=str(out / "runs" / name / label) if name == FIGURE_RUN else None)
             for name in scenarios for label, v in VARIANTS.items()]
    rows = run_all(runs, engine)
    pi = {r["condition"] + "-" + r["disturbance"]: r for r in rows if r["setting"] == "pi"}
    table = []
    for r in rows:
        name = r["condition"] + "-" + r["disturbance"]
        if r["setting"] == "pi":
            continue
        counters = r["counters"] or {}
        table.append({"run": name, "variant": r["setting"],
                      "largest_step": r["largest_step"],
                      "constrained": counters.get("constrained", 0),
                      "updates": counters.get("updates", 0),
                      "rms_ratio": r["p78_rms_mw"] / pi[name]["p78_rms_mw"],
                      "damping_ratio": r["damping_ratio"],
                      "saturated": r["control_effort"]["saturated_share"]})
    out.mkdir(parents=True, exist_ok=True)
    summary = {label: {"median_rms_ratio": float(np.median([t["rms_ratio"] for t in table
                                                             if t["variant"] == label])),
                       "largest_step_max": max(t["largest_step"] for t in table
                                               if t["variant"] == label),
                       "constrained_total": sum(t["constrained"] for t in table
                                                if t["variant"] == label)}
               for label in VARIANTS}
    (out / "crls.json").write_text(json.dumps({"table": table, "summary": summary,
                                               "duration_s": duration_s}, indent=2) + "\n")
    (out / "crls.md").write_text(markdown(table, summary))
    figure = _figure(out) if FIGURE_RUN in scenarios else None
    return CrlsResult(table, summary, figure)


def markdown(table: list[dict], summary: dict) -> str:
    lines = ["# RLS against CRLS on the UPFC plant", "",
             "The self-tuning add-on (warm, as in Table II) through every Table I run, the "
             "constraint of eqs. (9)-(10) on or off, with its disturbance guard and without "
             "it (the fault's samples then reach the identifier). Largest step: the norm of "
             "the largest parameter change of one update; constrained: updates the "
             "constraint cut; RMS ratio: P78 oscillation RMS over pi's; saturated: share of "
             "samples with |u| at the limit.", "",
             "| run | variant | largest step | constrained / updates | RMS ratio | damping (%) "
             "| saturated |", "|---|---|---|---|---|---|---|"]
    for t in table:
        damping = "-" if t["damping_ratio"] is None else f"{100 * t['damping_ratio']:.2f}"
        lines.append(f"| {t['run']} | {t['variant']} | {t['largest_step']:.3g} | "
                     f"{t['constrained']} / {t['updates']} | {t['rms_ratio']:.3f} | "
                     f"{damping} | {100 * t['saturated']:.1f} % |")
    lines += ["", "| variant | median RMS ratio | largest step (max over runs) | updates "
              "constrained (all runs) |", "|---|---|---|---|"]
    lines += [f"| {label} | {s['median_rms_ratio']:.3f} | {s['largest_step_max']:.3g} | "
              f"{s['constrained_total']} |" for label, s in summary.items()]
    return "\n".join(lines) + "\n"


def _figure(out: Path) -> Path:
    """The paper's Fig. 5: the identified a-parameters through I-A, RLS against CRLS, both
    without the guard (with it, the fault's samples do not reach either)."""
    plt = pyplot()
    labels = ("rls, no guard", "crls, no guard")
    fig, axes = plt.subplots(len(labels), 1, figsize=(9, 6.5), sharex=True)
    for ax, label in zip(axes, labels, strict=True):
        run = load_run(out / "runs" / FIGURE_RUN / label)
        for name in (k for k in run if k[0] == "a" and k[1:].isdigit()):
            ax.plot(run["t"], run[name], lw=1, label=name)
        ax.set_ylabel(f"a, {label}")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{FIGURE_RUN}: identified a-parameters, RLS against CRLS (Fig. 5)")
    fig.tight_layout()
    path = out / f"fig5-{FIGURE_RUN}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path

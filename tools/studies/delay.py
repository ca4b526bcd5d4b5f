"""The add-on's delay margin: inter-area damping against an added control or measurement
delay (``upfc-hil study delay``)."""

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from emulator.scenarios import load_scenario
from tools.analysis.figures import pyplot
from tools.studies.engine import EMBEDDED, EngineSpec
from tools.studies.runs import DEFAULT_DURATION_S, ORDER_MARGIN, StudyRun, run_all, yes_no

DELAY_PATHS = ("control", "measurement")


@dataclass(frozen=True)
class DelayMargin:
    """The study's result, field for field delay-margin.json."""

    scenario: str
    path: str
    pi_damping_ratio: float | None
    pi_p78_rms_mw: float
    rows: list[dict]
    """Per delay tried: the pi+st run's figures, ``damps_better``, ``rms_not_worse``."""
    margin_s: float | None
    """The delay margin by the damping ratio (None: not even at the first delay)."""
    margin_rms_s: float | None
    largest_tried_s: float
    duration_s: float


def delay_margin(out: Path, scenario: str = "I-A",
                 delays: Sequence[float] | np.ndarray | None = None,
                 duration_s: float = DEFAULT_DURATION_S, path: str = "control",
                 engine: EngineSpec = EMBEDDED) -> DelayMargin:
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
    control = path == "control"
    runs = [StudyRun(scenario, "pi", "pi", duration_s)] + [
        StudyRun(scenario, "pi+st", f"pi+st@{d:g}", duration_s, warm=True,
                 delay_s=d if control else 0.0, meas_delay_s=0.0 if control else d)
        for d in delays]
    rows = run_all(runs, engine)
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
                     f"{yes_no(row['damps_better'])} | {row['p78_rms_mw']:.2f} | "
                     f"{yes_no(row['rms_not_worse'])} |")
    lines += ["", f"**Delay margin (damping ratio, the measure that counts): "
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
    return DelayMargin(**result)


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

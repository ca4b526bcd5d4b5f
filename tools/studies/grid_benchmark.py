"""Damping control on a case, as a table: the UPFC on a branch under none, pi, pi+pod and
pi+st over disturbances and operating points (batch closed loops on Dask,
``tools.studies.grid_damping``), the inter-area modes' damping by the eigenvalues (per
operating point, with and without the POD) and by the matrix pencil (per run); and the
wide-area loop's delay margin (``upfc-hil study grid-benchmark``, ``study delay --case``).

The POD is tuned once, at the nominal operating point (``tune_pod_on_case``), and kept at the
others, as a utility tunes a damping controller once for its range. ``pi+st`` is the
self-tuning add-on from no model: it probes for ``ST_COMMISSIONING_S`` before the
disturbance, so its runs are that much longer, the disturbance as late.
"""

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from controller.pod import PodParams, load_params, pod_state_space, save_params
from tools.analysis.closed_loop import (
    INTER_AREA_MAX_HZ,
    closed_loop,
    damping_ratio,
    delayed_plant,
    inter_area,
    linearise_case,
    spectral_radius,
)
from tools.studies.engine import EMBEDDED, EngineSpec, run_on_engine
from tools.studies.grid_damping import CaseLoop, run_case_loop
from tools.studies.tune_pod import tune_pod_on_case

BENCHMARK_SETTINGS = ("none", "pi", "pi+pod", "pi+st")
ST_COMMISSIONING_S = 44.0
"""How much earlier the self-tuning add-on starts than the disturbance (it probes for 40 s)."""
RINGDOWN_S = 19.0
"""Each run lasts this long after its disturbance starts."""
IEEE68_DISTURBANCES = {
    "fault-52": [{"kind": "fault", "type": "3ph", "bus": 52, "start_s": 1.0, "cycles": 5}],
    "fault-1-line-1-2": [
        {"kind": "fault", "type": "3ph", "bus": 1, "start_s": 1.0, "cycles": 9},
        {"kind": "open", "branches": ["1-2-1"], "start_s": 1.15, "duration_s": 1e6}],
    "pulse-41": [{"kind": "load", "bus": 41, "p_mw": 50.0, "start_s": 1.0,
                  "duration_s": 0.1}],
}
"""The 68-bus table's disturbances: a bolted fault at bus 52 (the UPFC line's far end, by
area 5's G16) for 5 cycles; PST's own ``data16m.m`` disturbance, a fault at bus 1 on line 1-2
cleared by opening the line after 0.15 s (9 cycles); a 50 MW, 0.1 s load pulse at bus 41
(area 3's tie), small enough to stay linear."""
OPERATING_POINTS = (0.9, 1.0, 1.1)
"""Load and generation scales (``emulator.case.scaled_case``)."""


@dataclass(frozen=True)
class Benchmark:
    """What benchmark.json keeps."""

    case: str
    upfc: str
    signal: str | None
    pod: dict
    tuned: dict
    eigen: list[dict]
    """Per operating point: each inter-area mode under pi and with the POD."""
    runs: list[dict]
    """Per operating point, disturbance and setting: the ringdown's mode."""


def _scenario(name: str, events: list[dict], offset_s: float, duration_s: float) -> dict:
    return {"name": name, "duration_s": duration_s,
            "events": [{**e, "start_s": e["start_s"] + offset_s} for e in events]}


def benchmark_specs(case: str, upfc: str, signal: str | None, pod_file: str,
                    disturbances: dict[str, list[dict]], scales: Sequence[float],
                    settings: Sequence[str] = BENCHMARK_SETTINGS) -> list[CaseLoop]:
    """Every run of the table: operating point x disturbance x setting."""
    specs = []
    for scale in scales:
        for name, events in disturbances.items():
            for setting in settings:
                offset = ST_COMMISSIONING_S if setting == "pi+st" else 0.0
                duration = offset + 1.0 + RINGDOWN_S
                specs.append(CaseLoop(case, upfc, _scenario(name, events, offset, duration),
                                      setting, signal,
                                      pod_file if setting == "pi+pod" else None,
                                      load_scale=scale, duration_s=duration))
    return specs


def run_row(spec: CaseLoop) -> dict:
    """One run's row (a Dask task: picklable in, picklable out)."""
    result = run_case_loop(spec)
    y = result.signal
    return {"load_scale": spec.load_scale, "disturbance": spec.scenario["name"],
            "setting": spec.setting, **result.ringdown,
            "peak_abs_y": float(np.max(np.abs(y))), "completed": bool(np.all(np.isfinite(y))),
            "m_se_range": [float(result.m_se.min()), float(result.m_se.max())],
            "wall_s": result.wall_s}


def eigen_rows(case: str, upfc: str, signal: str | None, pod: PodParams, scale: float,
               tuned_hz: float, delay_s: float = 0.0) -> list[dict]:
    """The inter-area modes (below ``INTER_AREA_MAX_HZ``) at one operating point: under pi,
    and with the POD closed at Ts (with ``delay_s`` added to its control), each followed to
    its nearest closed-loop eigenvalue; ``tuned_for`` marks the one nearest ``tuned_hz``, the
    mode the POD was tuned for at the nominal point."""
    lin = linearise_case(case, upfc, signal, load_scale=scale)
    below = [m for m in lin["modes"] if m.freq_hz < INTER_AREA_MAX_HZ]
    nearest = min(below, key=lambda m: abs(m.freq_hz - tuned_hz))
    z = closed_loop(lin, delayed_plant(lin, pod.ts, delay_s), pod_state_space(pod))
    rows = []
    for mode in below:
        s = inter_area(z, {**lin, "mode": mode}, pod.ts)
        rows.append({"load_scale": scale, "delay_s": delay_s, "freq_hz": mode.freq_hz,
                     "pi_damping_ratio": mode.damping_ratio,
                     "pod_freq_hz": s.imag / (2 * math.pi), "pod_damping_ratio": damping_ratio(s),
                     "participants": list(mode.participants),
                     "tuned_for": mode is nearest})
    return rows


def grid_benchmark(out: Path, case: str, upfc: str, signal: str | None,
                   pod_file: Path | None = None,
                   disturbances: dict[str, list[dict]] | None = None,
                   scales: Sequence[float] = OPERATING_POINTS,
                   settings: Sequence[str] = BENCHMARK_SETTINGS,
                   engine: EngineSpec = EMBEDDED) -> Benchmark:
    """The table: the POD tuned at the nominal point (or ``pod_file``'s), the eigenvalues
    per operating point, every run on Dask; writes benchmark.json, benchmark.md and each
    disturbance as a scenario file (scenarios/NAME.json: what ``upfc-hil run --case`` takes
    to run it in real time)."""
    out.mkdir(parents=True, exist_ok=True)
    disturbances = IEEE68_DISTURBANCES if disturbances is None else disturbances
    (out / "scenarios").mkdir(exist_ok=True)
    for name, events in disturbances.items():
        (out / "scenarios" / f"{name}.json").write_text(json.dumps(
            _scenario(name, events, 0.0, 1.0 + RINGDOWN_S), indent=2) + "\n")
    if pod_file is None:
        result = tune_pod_on_case(case, upfc, signal)
        pod_file = save_params(result.params, out / "pod.json",
                               made_by="upfc-hil study grid-benchmark",
                               **{k: v for k, v in asdict(result).items() if k != "params"})
        tuned = {k: getattr(result, k) for k in ("open_loop", "closed_loop", "target_met",
                                                 "residue", "compensation_deg")}
    else:
        tuned = {"from": str(pod_file)}
    pod = load_params(pod_file)
    tuned_hz = linearise_case(case, upfc, signal)["mode"].freq_hz
    eigen = [row for scale in scales
             for row in eigen_rows(case, upfc, signal, pod, scale, tuned_hz)]
    specs = benchmark_specs(case, upfc, signal, str(pod_file), disturbances, scales, settings)
    runs = run_on_engine(run_row, specs, f"{case} benchmark", engine)
    bench = Benchmark(case, upfc, signal, asdict(pod), tuned, eigen, runs)
    (out / "benchmark.json").write_text(json.dumps(asdict(bench), indent=2) + "\n")
    (out / "benchmark.md").write_text(benchmark_markdown(bench))
    return bench


def _pct(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def benchmark_markdown(b: Benchmark) -> str:
    """The table as markdown: the eigenvalues, then the ringdowns."""
    lines = [f"# {b.case}: UPFC on {b.upfc}, input {b.signal or 'its line power'}", "",
             "## Inter-area modes by the eigenvalues (damping %)", "",
             "| load scale | mode (Hz) | participants | pi | pi+pod (Hz) | pi+pod |",
             "|---|---|---|---|---|---|"]
    for r in b.eigen:
        mark = " (tuned for)" if r["tuned_for"] else ""
        lines.append(f"| {r['load_scale']:g} | {r['freq_hz']:.3f}{mark} | "
                     f"{', '.join(r['participants'][:3])} | {_pct(r['pi_damping_ratio'])} | "
                     f"{r['pod_freq_hz']:.3f} | {_pct(r['pod_damping_ratio'])} |")
    settings = list(dict.fromkeys(r["setting"] for r in b.runs))
    lines += ["", "## The dominant inter-area mode of each run's ringdown (matrix pencil: "
              "Hz, damping %)", "",
              "| load scale | disturbance | " + " | ".join(settings) + " |",
              "|---|---|" + "---|" * len(settings)]
    keys = list(dict.fromkeys((r["load_scale"], r["disturbance"]) for r in b.runs))
    for scale, name in keys:
        cells = []
        for setting in settings:
            r = next(r for r in b.runs if (r["load_scale"], r["disturbance"], r["setting"])
                     == (scale, name, setting))
            cells.append(f"{r['freq_hz']:.3f} / {_pct(r['damping_ratio'])}" if "freq_hz" in r
                         else "no mode")
        lines.append(f"| {scale:g} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class CaseDelayMargin:
    """What delay-margin.json keeps for a case: per delay, the tuned mode with the POD by
    the eigenvalues (and by a batch run's ringdown at the delays checked)."""

    case: str
    upfc: str
    signal: str | None
    pi_damping_ratio: float
    rows: list[dict]
    margin_s: float | None
    """The largest delay up to which the POD still damps the mode it was tuned for better
    than pi, every eigenvalue inside the plant's own radius."""
    checked: list[dict]


def case_delay_margin(out: Path, case: str, upfc: str, signal: str | None, pod_file: Path,
                      delays: Sequence[float], checks: Sequence[float] = (0.05, 0.15),
                      engine: EngineSpec = EMBEDDED) -> CaseDelayMargin:
    """The wide-area loop's delay margin by the eigenvalues over ``delays``, and on the 68-bus
    case batch runs of its table's small-signal pulse at the ``checks`` delays (their
    ringdowns against the eigenvalues; another case has no such disturbance here and is
    judged by the eigenvalues alone); writes delay-margin.json and delay-margin.md."""
    out.mkdir(parents=True, exist_ok=True)
    pod = load_params(pod_file)
    lin = linearise_case(case, upfc, signal)
    own = spectral_radius(np.exp(np.linalg.eigvals(lin["A"]) * pod.ts))
    pi = lin["mode"].damping_ratio
    rows = []
    for d in delays:
        z = closed_loop(lin, delayed_plant(lin, pod.ts, d), pod_state_space(pod))
        s = inter_area(z, lin, pod.ts)
        radius = spectral_radius(z)
        rows.append({"delay_s": float(d), "freq_hz": s.imag / (2 * math.pi),
                     "damping_ratio": damping_ratio(s), "max_abs_z": radius,
                     "stable": radius <= max(1.0, own) + 1e-6})
    margin = None
    for r in rows:
        if not (r["stable"] and r["damping_ratio"] > pi):
            break
        margin = r["delay_s"]
    pulse = _scenario("pulse-41", IEEE68_DISTURBANCES["pulse-41"], 0.0, 30.0) \
        if case == "ieee68" else None
    checked = []
    if pulse is not None:
        specs = [replace(CaseLoop(case, upfc, pulse, "pi+pod", signal, str(pod_file),
                                  duration_s=30.0), delay_s=d) for d in checks]
        checked = run_on_engine(run_row, specs, f"{case} delay checks", engine)
        for row, d in zip(checked, checks, strict=True):
            row["delay_s"] = d
            lin_d = closed_loop(lin, delayed_plant(lin, pod.ts, d), pod_state_space(pod))
            s = inter_area(lin_d, lin, pod.ts)
            row["eigen_freq_hz"] = s.imag / (2 * math.pi)
            row["eigen_damping_ratio"] = damping_ratio(s)
    result = CaseDelayMargin(case, upfc, signal, pi, rows, margin, checked)
    (out / "delay-margin.json").write_text(json.dumps(asdict(result), indent=2) + "\n")
    lines = [f"# Delay margin: {case}, UPFC on {upfc}, input {signal}", "",
             f"The mode tuned for under pi: {100 * pi:.2f} % damping. Margin: "
             + ("none" if margin is None else f"{margin * 1e3:.0f} ms") + f" (tried up to "
             f"{max(delays) * 1e3:.0f} ms).", "",
             "| delay (ms) | mode (Hz) | damping % | max abs z | stable |", "|---|---|---|---|---|"]
    lines += [f"| {r['delay_s'] * 1e3:.0f} | {r['freq_hz']:.3f} | {_pct(r['damping_ratio'])} | "
              f"{r['max_abs_z']:.6f} | {'yes' if r['stable'] else 'no'} |" for r in rows]
    if checked:
        lines += ["", "Batch runs of the 50 MW pulse at bus 41 (matrix pencil) against the "
                  "eigenvalues:", "", "| delay (ms) | ringdown | eigenvalues |", "|---|---|---|"]
        lines += [f"| {r['delay_s'] * 1e3:.0f} | "
                  + (f"{r['freq_hz']:.3f} Hz, {_pct(r['damping_ratio'])} %" if "freq_hz" in r
                     else "no mode")
                  + f" | {r['eigen_freq_hz']:.3f} Hz, {_pct(r['eigen_damping_ratio'])} % |"
                  for r in checked]
    (out / "delay-margin.md").write_text("\n".join(lines) + "\n")
    return result

"""``upfc-hil study pi-gains``: what Table IV's PI gains do to this model, one change at a
time, by modal analysis.

For each Table I condition the linearised plant's inter-area mode (frequency, damping, the
largest real part of any eigenvalue, the UPFC states' share of the mode's participation)
under: ``none``; each of Table IV's series and AC bus loops switched on alone from ``none``
(which keeps the DC link's; the AC bus loop is the one the paper's none -> pi frequency rise
needs); ``pi-soft`` (the earlier
gains); each Table IV loop put into ``pi-soft`` alone; the whole of Table IV (``pi``); and
the other readings of the damaged or ambiguous table (the standard PI form Kp (1 + 1/(s Ti)),
the series pairs swapped, the DC loop's output in degrees).
"""

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from bridge.wire import WITHOUT_ADDON
from emulator import dynamics as dyn
from emulator.modes import electromechanical_modes, jacobian
from emulator.scenarios import CONDITIONS
from emulator.two_area import TwoAreaPlant
from emulator.upfc import SOFT_GAINS, TABLE_IV_GAINS, UpfcModel
from tools.studies.engine import EMBEDDED, Engine, EngineSpec
from tools.studies.table2 import PAPER_TABLE_II

LOOPS = {"series q (P -> v_q)": ("kp_p", "ki_p"), "series d (Q -> v_d)": ("kp_q", "ki_q"),
         "shunt AC bus (|V7| -> m_sh)": ("kp_v", "ki_v"),
         "shunt DC link (v_dc -> delta_sh)": ("kp_dc", "ki_dc")}
"""Table IV's four loops and their gains in ``UpfcModel``."""
DC_LOOP = "shunt DC link (v_dc -> delta_sh)"
"""The loop ``none`` keeps (the capacitor must be fed)."""
READINGS = {
    "standard form Kp (1 + 1/(s Ti))": {
        "ki_p": 0.05 / 0.32, "ki_q": 0.08 / 0.44, "ki_v": 10.0 / 0.01, "ki_dc": 0.2 / 0.1},
    "series d and q pairs swapped": {"kp_p": 0.08, "ki_p": 1 / 0.44, "kp_q": 0.05,
                                     "ki_q": 1 / 0.32},
    "DC loop output in degrees": {"kp_dc": 0.2 * math.pi / 180, "ki_dc": 10.0 * math.pi / 180},
}
"""Other readings of Table IV, each on top of the one ``pi`` follows (PSCAD's parallel PI
Kp + 1/(s Ti), per unit, radians, the d loop on Q and the q loop on P)."""
UPFC_STATES = range(len(dyn.STATE_NAMES) * 4, len(dyn.STATE_NAMES) * 4 + dyn.N_UPFC)


def variants() -> list[tuple[str, str, dict]]:
    """(label, plant setting, gain overrides over Table IV) of every row."""
    rows: list[tuple[str, str, dict]] = [("none", "none", {})]
    rows += [(f"none + {loop}", "pi", _off_but(loop)) for loop in LOOPS if loop != DC_LOOP]
    rows += [("pi-soft", "pi", dict(SOFT_GAINS))]
    rows += [(f"pi-soft + Table IV's {loop}", "pi",
              {**SOFT_GAINS, **{k: TABLE_IV_GAINS[k] for k in keys}})
             for loop, keys in LOOPS.items()]
    rows += [("pi (Table IV)", "pi", {})]
    rows += [(f"pi, {name}", "pi", dict(gains)) for name, gains in READINGS.items()]
    return rows


def _off_but(loop: str) -> dict:
    """none (the series converter and m_sh held: their gains 0; the DC link regulated at
    Table IV's) with ``loop`` at Table IV's."""
    gains = {k: 0.0 for name, keys in LOOPS.items() if name != DC_LOOP for k in keys}
    gains.update({k: TABLE_IV_GAINS[k] for k in LOOPS[loop]})
    return gains


def inter_area(condition: str, setting: str, gains: dict) -> dict:
    """The inter-area mode of the linearised plant (and the largest real part of all)."""
    if setting not in WITHOUT_ADDON:
        raise ValueError(f"setting must be one of {WITHOUT_ADDON}, got {setting!r}")
    plant = TwoAreaPlant(CONDITIONS[condition], setting, upfc=replace(UpfcModel(), **gains))
    A = jacobian(plant.f, plant.x0)
    eigenvalues, right = np.linalg.eig(A)
    mode = min(electromechanical_modes(A, [g.name for g in plant.network.generators]),
               key=lambda m: m.freq_hz)
    i = int(np.argmin(np.abs(eigenvalues - mode.eigenvalue)))
    participation = np.abs(right[:, i] * np.linalg.inv(right)[i, :])
    participation /= participation.sum()
    return {"freq_hz": mode.freq_hz, "damping_ratio": mode.damping_ratio,
            "max_real": float(eigenvalues.real.max()),
            "upfc_participation": float(participation[list(UPFC_STATES)].sum()),
            "participants": list(mode.participants)}


def _worker(args: tuple[str, str, str, dict]) -> dict:
    condition, label, setting, gains = args
    return {"condition": condition, "variant": label, **inter_area(condition, setting, gains)}


@dataclass(frozen=True)
class PiGains:
    """The analysis, field for field pi-gains.json."""

    rows: list[dict]
    table_iv: dict
    soft: dict
    wall_s: float


def pi_gains(out: Path, engine: EngineSpec = EMBEDDED) -> PiGains:
    """Run the analysis into ``out``: pi-gains.{json,md}."""
    started = time.perf_counter()
    jobs = [(c, label, setting, gains) for c in CONDITIONS for label, setting, gains
            in variants()]
    with Engine(engine) as running:
        rows = running.map(_worker, jobs, f"{len(jobs)} linearisations")
    out.mkdir(parents=True, exist_ok=True)
    result = PiGains(rows, TABLE_IV_GAINS, SOFT_GAINS, time.perf_counter() - started)
    (out / "pi-gains.json").write_text(json.dumps(asdict(result), indent=2) + "\n")
    (out / "pi-gains.md").write_text(markdown(rows))
    return result


def markdown(rows: list[dict]) -> str:
    labels = list(dict.fromkeys(r["variant"] for r in rows))
    by = {(r["condition"], r["variant"]): r for r in rows}
    lines = ["# Table IV's PI gains on this model, one change at a time", "",
             "The linearised plant's inter-area mode: frequency (Hz) / damping (%); a `*` "
             "marks a plant with an eigenvalue in the right half-plane (its largest real "
             "part, 1/s, in brackets); UPFC: the UPFC states' share of the mode's "
             "participation.", "",
             "| variant | " + " | ".join(f"{c}" for c in CONDITIONS) + " | UPFC share (I) |",
             "|---|" + "---|" * (len(CONDITIONS) + 1)]
    for label in labels:
        cells = []
        for c in CONDITIONS:
            r = by[(c, label)]
            mark = f" * ({r['max_real']:+.2f})" if r["max_real"] > 1e-3 else ""
            cells.append(f"{r['freq_hz']:.3f} / {100 * r['damping_ratio']:.2f}{mark}")
        lines.append(f"| {label} | " + " | ".join(cells)
                     + f" | {by[('I', label)]['upfc_participation']:.3f} |")
    lines += ["", "none -> pi, the inter-area frequency (Hz): ours against the paper's:", "",
              "| condition | none | pi | change | paper none | paper pi | paper change |",
              "|---|---|---|---|---|---|---|"]
    for c in CONDITIONS:
        none, pi = by[(c, "none")], by[(c, "pi (Table IV)")]
        paper = PAPER_TABLE_II[c]
        lines.append(f"| {c} | {none['freq_hz']:.3f} | {pi['freq_hz']:.3f} | "
                     f"{pi['freq_hz'] - none['freq_hz']:+.3f} | {paper['none'][0]} | "
                     f"{paper['pi'][0]} | {paper['pi'][0] - paper['none'][0]:+.2f} |")
    return "\n".join(lines) + "\n"

"""What a real-time or lockstep run's add-on (or law) did, from its run folder: its states
with their plant times, the mode its law worked on, and per disturbance of the scenario the
inter-area mode and the P78 oscillation that followed. The supervisor prints it under the
verdict and keeps it in ``run-summary.json``, so a reader learns whether the product's main
job worked without opening the recording."""

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from bridge.run_folder import Trajectory, read_trajectory
from emulator.scenarios import Event, ScenarioError, load_scenario
from tools.analysis.ringdown import (
    INTER_AREA_BAND_HZ,
    WINDOW_DELAY_S,
    RingdownError,
    analyse,
    dominant_mode,
)

MIN_WINDOW_S = 5.0
"""Shorter than this after a disturbance (two inter-area periods and a half), no mode is
fitted."""


@dataclass(frozen=True)
class Aftermath:
    """What followed one disturbance: P78's inter-area mode by the matrix pencil over
    ``window_s`` and the RMS of P78 about its final value there."""

    what: str
    at_s: float
    window_s: tuple[float, float]
    freq_hz: float | None
    damping_ratio: float | None
    p78_rms_mw: float | None
    note: str = ""


@dataclass(frozen=True)
class RunStory:
    setting: str
    """The add-on variant or law the controller ran."""
    states: tuple[tuple[float, str], ...]
    """(plant time s, state) at each change, as the controller recorded them."""
    commissioned: tuple[float, float, float] | None
    """(plant time, frequency Hz, damping ratio) of the mode found when the model first went
    into service, or None when it never did (or the law has no commissioning)."""
    mode: tuple[float, float] | None
    """The law's mode at the end (Hz, damping ratio)."""
    aftermath: tuple[Aftermath, ...]

    def as_dict(self) -> dict:
        return asdict(self)

    def lines(self) -> list[str]:
        """The story in a few lines for the summary."""
        out = [f"add-on {self.setting}: "
               + (", ".join(f"{state} {t:.1f} s" for t, state in self.states)
                  or "no state recorded")]
        if self.commissioned is not None:
            t, f, z = self.commissioned
            out.append(f"  commissioned at {t:.1f} s: its model's mode {f:.3f} Hz, "
                       f"{100 * z:.1f} % damping")
        if self.mode is not None:
            out.append(f"  the law's mode at the end: {self.mode[0]:.3f} Hz, "
                       f"{100 * self.mode[1]:.1f} % damping")
        for a in self.aftermath:
            head = f"  after the {a.what} at {a.at_s:g} s"
            if a.damping_ratio is None or a.freq_hz is None:
                out.append(f"{head}: {a.note}")
                continue
            out.append(f"{head}: P78's mode {a.freq_hz:.3f} Hz, {100 * a.damping_ratio:.1f} % "
                       f"damping")
            out.append(f"    P78 RMS {a.p78_rms_mw:.1f} MW (matrix pencil over "
                       f"{a.window_s[0]:.1f}-{a.window_s[1]:.1f} s)")
        return out


def describe(event: Event) -> str:
    if event.kind == "fault":
        return f"{event.fault_type} fault at bus {event.bus}"
    return f"opening of {', '.join(event.branches)}"


def aftermath(trajectory: Trajectory, events: Sequence[Event]) -> tuple[Aftermath, ...]:
    """Per event: the window from ``WINDOW_DELAY_S`` after it is over (a line out for good:
    after it opened) to the next event or the end of the run."""
    t = trajectory.column("t")
    p78 = 100.0 * trajectory.column("p78")
    if t.size == 0:
        return ()
    end_of_run = float(t[-1])
    ordered = sorted(events, key=lambda e: e.start_s)
    found = []
    for k, event in enumerate(ordered):
        if event.start_s > end_of_run:
            break
        over = event.end_s if event.end_s <= end_of_run else event.start_s
        start = over + WINDOW_DELAY_S
        end = min(ordered[k + 1].start_s, end_of_run) if k + 1 < len(ordered) else end_of_run
        what, window_s = describe(event), (start, end)
        if end - start < MIN_WINDOW_S:
            found.append(Aftermath(what, event.start_s, window_s, None, None, None,
                                   f"{max(end - start, 0.0):.1f} s of it in the run, fewer "
                                   f"than {MIN_WINDOW_S:g}: no mode fitted"))
            continue
        window = (t >= start) & (t <= end)
        rms = float(np.sqrt(np.mean((p78[window] - p78[window][-1]) ** 2)))
        try:
            mode = dominant_mode(analyse(t, p78, start=start, end=end), *INTER_AREA_BAND_HZ)
        except RingdownError as exc:
            found.append(Aftermath(what, event.start_s, window_s, None, None, rms,
                                   f"no inter-area mode: {exc}"))
            continue
        found.append(Aftermath(what, event.start_s, window_s, mode.freq_hz,
                               mode.damping_ratio, rms))
    return tuple(found)


def run_story(stats: dict[str, dict], trajectory: Trajectory | None) -> RunStory | None:
    """The story of a run from its stats by role and its trajectory; None for a run without
    an add-on or law, or without the two-area plant's P78."""
    addon = (stats.get("controller") or {}).get("controller")
    if not isinstance(addon, dict):
        return None
    law = addon.get("law")
    setting = addon.get("addon") or (f"pi+{law['law']}" if isinstance(law, dict) else "?")
    history = [(float(s["t"]), str(s["status"])) for s in addon.get("states") or ()]
    commissioned = next(((float(s["t"]), float(s["freq_hz"]), float(s["damping_ratio"]))
                         for s in addon.get("states") or () if s["status"] == "in service"),
                        None)
    mode = addon.get("mode")
    events: Sequence[Event] = ()
    scenario = (stats.get("emulator") or {}).get("scenario")
    if isinstance(scenario, str):
        try:
            events = load_scenario(scenario).events
        except (ScenarioError, OSError, ValueError):
            events = ()
    after: tuple[Aftermath, ...] = ()
    if trajectory is not None and "p78" in trajectory.columns:
        after = aftermath(trajectory, events)
    return RunStory(setting, tuple(history), commissioned,
                    None if not isinstance(mode, dict) else
                    (float(mode["freq_hz"]), float(mode["damping_ratio"])), after)


def folder_story(folder: Path, stats: dict[str, dict]) -> RunStory | None:
    """``run_story`` of a run folder; its trajectory left out when it cannot be read (the
    verdict says why the run ended early)."""
    try:
        trajectory: Trajectory | None = read_trajectory(folder)
    except (OSError, ValueError, EOFError):
        trajectory = None
    return run_story(stats, trajectory)

"""A run that explains itself: the one summary of both processes' stats, the verdict on them,
and the live status line of a run in progress.

Who prints the summary: a process started by ``upfc-hil run`` finds ``UPFC_HIL_SUPERVISED=1``
in its environment (``tools.drivers.pair`` sets it) and prints nothing at its end, since the
supervisor prints the one summary of both (and writes the verdict into ``run-summary.json``);
a standalone ``upfc-hil emulator`` or ``controller`` prints its own, one column wide.

The verdict (``verdict``) is ``healthy``, or each problem with its likely fix: overruns or
misses above this machine's platform floor (``bridge.floor``), watchdog trips, rejected
frames, re-anchors (skipped steps: a stall longer than the emulator can catch up; with
``max_catchup`` 0, a plant that waits for its answers, each overrun re-anchors and they are
judged as overruns), a diverged plant or an emulator that stopped early, a child that exited
non-zero, a controller that answered fewer than ``MIN_ANSWERED`` of the samples. Timing is
judged only against a recorded floor, and only for a real-time run.

The margin on the floor: the floor counts a bare 1 ms loop's wake-ups more than 0.5 ms late
per minute; a run may have up to ``FLOOR_FACTOR`` times as many overruns (or controller
misses) per minute, plus ``STALL_ALLOWANCE`` in the whole run. A stall that the bare loop
sees as one late wake-up costs the emulator an overrun for each step it takes to catch up
(its 1 ms step leaves about 0.75 ms of slack and gains about that much back per step: 2-3
overruns for a typical 2 ms stall), and the run's loop shares the machine with the other
process and Zenoh's threads. The allowance is one long stall anywhere (the emulator catches
up over at most max_catchup + 1 = 6 late steps), so that a short run is not failed by one.
"""

import math
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, TypeGuard

from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

from bridge.floor import FLOOR_MEASURED_BY_KEY, late_per_minute
from bridge.wire import VALUE_LIMIT, steps_per_sample

SUPERVISED_ENV = "UPFC_HIL_SUPERVISED"
FLOOR_FACTOR = 3.0
"""Overruns (misses) per minute allowed per late wake-up per minute of the floor."""
STALL_ALLOWANCE = 6
"""Overruns (misses) allowed on top, in the whole run: one long stall."""
MIN_ANSWERED = 0.95
"""The share of the plant's samples the controller must answer."""
RUNAWAY = {"P78 (MW)": 1e4, "y": 1e3}
"""A last output beyond this is a diverged plant: P78 over 10 GW, more than three times the
two-area system's whole generation (about 2.8 GW); y past the SISO study's own divergence
limit. Any other output: the wire's own limit."""
TIMING = ("wake_jitter", "compute", "loop_latency", "control_age", "measurement_age")
"""The timing series the summary shows, where a process has them."""
PERCENTILES = ("p50", "p99", "p99.9", "max")
REALTIME_FIX = "run with --rt-priority 80 --pin --mlock"
EXIT_FIXES = {3: "a peer did not appear in time: same prefix and endpoints? raise --wait-peer",
              4: "the run folder could not be written (a full disk?)",
              -signal.SIGKILL: "it did not stop within the grace period and was killed"}
"""By exit code (``bridge.runtime.guarded``'s, and a SIGKILL by the supervisor)."""
_LINK_REASONS = {"duplicate", "out_of_order"}
"""Rejections a lossy or doubled link causes by itself (no foreign publisher)."""


def supervised() -> bool:
    """Whether a supervisor (``upfc-hil run``) prints this process's summary."""
    return os.environ.get(SUPERVISED_ENV) == "1"


def duration_text(us: float | None) -> str:
    """A duration given in microseconds, in the unit its magnitude asks for: ``812 us``,
    ``3.17 ms``, ``1.20 s`` (three significant figures; ``-`` for none)."""
    if us is None or not math.isfinite(us):
        return "-"
    if us < 9.95:
        return f"{us:.1f} us"
    if us < 999.5:
        return f"{us:.0f} us"
    value, unit = (us / 1e3, "ms") if us < 999_500 else (us / 1e6, "s")
    digits = 2 if value < 9.995 else 1 if value < 99.95 else 0
    return f"{value:.{digits}f} {unit}"


def _positive(value) -> TypeGuard[float]:
    """A positive number (a period, a step): one to divide by."""
    return isinstance(value, int | float) and value > 0


def _dig(stats: dict, *keys: str):
    """``stats[k1][k2]...``, or None where a level is missing (a progress file, an older
    stats file, one process's stats without the other's keys)."""
    value: object = stats
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


@dataclass
class Verdict:
    """Whether a run was healthy; else each problem as (what, likely fix)."""

    healthy: bool
    problems: list[tuple[str, str]]
    timing_judged: bool
    timing_note: str = ""
    """Why timing was not judged; where it was, what it was judged against when that is
    worth saying (a short floor a first run measured)."""
    figures: dict = field(default_factory=dict)
    """What was judged, by process (rates per minute, counts, the floor's rate)."""

    def _count(self) -> str:
        n = len(self.problems)
        return "healthy" if self.healthy else f"{n} problem{'s' if n > 1 else ''}"

    def headline(self) -> str:
        """The verdict's first line, above its problems."""
        head = self._count()
        if self.timing_judged:
            return f"{head}; timing judged {self.timing_note}" if self.timing_note else head
        return f"{head}; timing not judged: {self.timing_note}"

    def line(self) -> str:
        """The verdict in one line, problems and fixes included."""
        text = self._count()
        if self.problems:
            text += ": " + "; ".join(f"{what} -> {fix}" for what, fix in self.problems)
        if self.timing_judged:
            return f"{text} (timing judged {self.timing_note})" if self.timing_note else text
        return f"{text} (timing not judged: {self.timing_note})"

    def as_dict(self) -> dict:
        return {"healthy": self.healthy, "line": self.line(),
                "problems": [{"what": what, "fix": fix} for what, fix in self.problems],
                "timing_judged": self.timing_judged, "timing_note": self.timing_note,
                "figures": self.figures}


Problems = list[tuple[str, str]]


def verdict(stats: dict[str, dict], floor: dict | None,
            exit_codes: dict[str, int] | None = None) -> Verdict:
    """Judge a run's stats (by role) against this machine's ``floor`` (None: timing is not
    judged), and the children's ``exit_codes`` when a supervisor knows them."""
    figures: dict = {role: {} for role in stats}
    problems: Problems = [] if stats else [(
        "no stats file was written", "the processes did not start: see their messages above")]
    if exit_codes:
        problems += _exits(exit_codes)
    checks: tuple[Callable[[dict[str, dict], dict], Problems], ...] = (
        _rejected, _watchdog, _reanchors, _plant, _answered)
    for check in checks:
        problems += check(stats, figures)
    paced = [role for role, s in stats.items() if s.get("mode") == "realtime"]
    rate = None if floor is None else late_per_minute(floor)
    note = ""
    if not paced:
        note = "no stats" if not stats else "not a real-time run (lockstep)"
    elif rate is None or floor is None:
        note = ("no platform floor recorded on this machine, make bench records it (a "
                "real-time upfc-hil run measures a short one first)"
                if floor is None else "the recorded platform floor has no late wake-ups count")
    else:
        figures["floor_late_wakeups_per_minute"] = rate
        problems += _timing({role: stats[role] for role in paced}, rate, figures)
        if floor.get(FLOOR_MEASURED_BY_KEY):
            note = (f"against a {floor.get('seconds', 0):g} s platform floor "
                    f"{floor[FLOOR_MEASURED_BY_KEY]} (make bench records a longer one)")
        return Verdict(not problems, problems, True, note, figures)
    return Verdict(not problems, problems, False, note, figures)


def _exits(exit_codes: dict[str, int]) -> Problems:
    return [(f"the {role} exited with code {code}",
             EXIT_FIXES.get(code, f"see its error above (or {role}.log)"))
            for role, code in exit_codes.items() if code not in (0, -signal.SIGINT)]


def _rejected(stats: dict[str, dict], figures: dict) -> Problems:
    problems = []
    for role, s in stats.items():
        total = _dig(s, "frames", "rejected_total")
        if not total:
            continue
        figures[role]["frames_rejected"] = total
        reasons = {k: v for k, v in (_dig(s, "frames", "rejected") or {}).items() if v}
        fix = ("the link repeats or reorders frames: check the network"
               if reasons and set(reasons) <= _LINK_REASONS else
               "another process is publishing on this prefix: use the default authenticated "
               "run")
        problems.append((f"the {role} rejected {total} frames ({_reasons(reasons)})", fix))
    return problems


def _times(n: int) -> str:
    return "once" if n == 1 else f"{n} times"


def _reasons(reasons: dict[str, int]) -> str:
    return ", ".join(f"{reason} {n}" for reason, n in reasons.items()) or "reasons not kept"


def _watchdog(stats: dict[str, dict], figures: dict) -> Problems:
    trips = _dig(stats, "emulator", "watchdog", "trips")
    if trips is None:
        return []
    figures["emulator"]["watchdog_trips"] = trips
    if not trips:
        return []
    periods = _dig(stats, "emulator", "watchdog", "periods")
    return [(f"the watchdog tripped {_times(trips)} (no valid control for {periods} controller "
             f"periods: PI alone meanwhile)",
             "check the link (loss, added delay) and the controller's misses; a controller "
             "slow to start: --wait-peer")]


def _reanchors(stats: dict[str, dict], figures: dict) -> Problems:
    reanchors = _dig(stats, "emulator", "overrun_policy", "reanchors")
    if reanchors is None:
        return []
    skipped = _dig(stats, "emulator", "overrun_policy", "steps_skipped")
    figures["emulator"].update(reanchors=reanchors, steps_skipped=skipped)
    if not reanchors or _dig(stats, "emulator", "overrun_policy", "max_catchup_steps") == 0:
        return []  # a plant that never catches up re-anchors at each overrun: judged as those
    return [(f"the emulator re-anchored {_times(reanchors)}, skipping {skipped} steps (plant "
             f"time lags wall time)",
             f"it stalled for longer than it can catch up: {REALTIME_FIX}, a quieter host")]


def _plant(stats: dict[str, dict], figures: dict) -> Problems:
    s = stats.get("emulator")
    if s is None:
        return []
    problems = []
    last = s.get("last_output")
    if isinstance(last, dict) and isinstance(last.get("value"), int | float):
        name, value = str(last.get("name")), float(last["value"])
        figures["emulator"]["last_output"] = last
        if not abs(value) <= RUNAWAY.get(name, VALUE_LIMIT):  # NaN too
            problems.append((f"the plant diverged: last {name} = {value:.4g}",
                             "the controller or the scenario destabilised it: rerun with "
                             "--controller pi (PI alone) to tell which"))
    steps, planned = s.get("steps"), s.get("steps_planned")
    figures["emulator"].update(steps=steps, steps_planned=planned)
    if (isinstance(steps, int) and isinstance(planned, int) and steps < planned
            and s.get("stopped_by") == "end"):
        problems.append((f"the emulator stopped at step {steps} of {planned}",
                         "it ended early: see its message above (a controller that vanished, "
                         "a full disk, a diverged plant)"))
    return problems


def _answers(stats: dict[str, dict]) -> dict[str, tuple[int, int]]:
    """(answered, samples) by role: the emulator's controls applied and the controller's
    published, of the emulator's sample steps (without the emulator: the controller's
    cycles). More controls than samples (a late sample answered with the newest frame, then
    the sample itself; cycles on wall time when the plant skipped steps) is all answered."""
    emulator, controller = stats.get("emulator"), stats.get("controller")
    samples = None
    if emulator is not None:
        steps, dt = emulator.get("steps"), emulator.get("dt_s")
        if isinstance(steps, int) and _positive(dt):
            every = steps_per_sample(dt)
            samples = -(-steps // every)  # a sample at every k % every == 0
    elif controller is not None:
        samples = controller.get("cycles")
    if not isinstance(samples, int) or samples <= 0:
        return {}
    answers = {}
    for role, key in (("emulator", "controls_applied"), ("controller", "controls_published")):
        answered = _dig(stats, role, key)
        if isinstance(answered, int):
            answers[role] = (min(answered, samples), samples)
    return answers


def _answered(stats: dict[str, dict], figures: dict) -> Problems:
    answers = _answers(stats)
    # what the controller sent, or, without its stats, what reached the plant
    role = "controller" if "controller" in answers else "emulator"
    if role not in answers:
        return []
    answered, samples = answers[role]
    share = answered / samples
    figures[role]["answered_share"] = share
    if share >= MIN_ANSWERED:
        return []
    return [(f"the controller answered {100 * share:.1f} % of {samples} samples",
             f"it stalled or missed samples (see its late samples and misses): {REALTIME_FIX}")]


def _timing(stats: dict[str, dict], floor_rate: float, figures: dict) -> Problems:
    problems = []
    for role, what in (("emulator", "overruns"), ("controller", "deadline misses")):
        s = stats.get(role)
        if s is None:
            continue
        misses, cycles = _dig(s, "deadline", "misses"), _dig(s, "deadline", "cycles")
        if role == "emulator":
            period = s.get("dt_s")
            cycles = (cycles or 0) + (_dig(s, "overrun_policy", "steps_skipped") or 0)
        else:
            period = s.get("ts_s")
        if not (isinstance(misses, int) and _positive(period) and cycles):
            continue
        minutes = cycles * period / 60.0
        rate = misses / minutes
        allowed = FLOOR_FACTOR * floor_rate + STALL_ALLOWANCE / minutes
        figures[role].update({f"{what.replace(' ', '_')}_per_minute": rate,
                              "allowed_per_minute": allowed})
        if rate > allowed:
            problems.append((f"{role} {what}: {rate:.0f}/min, above this machine's floor of "
                             f"{floor_rate:.0f}/min ({allowed:.0f}/min allowed)",
                             _timing_fix(s)))
    return problems


def _timing_fix(stats: dict) -> str:
    refused = stats.get("realtime_warnings") or []
    if refused:
        return (f"the real-time set-up was refused ({refused[0]}): run with the privileges "
                f"for it (root, or CAP_SYS_NICE and a memlock limit), then {REALTIME_FIX}")
    return (f"{REALTIME_FIX}; if it was, the host is busier than when its floor was "
            f"measured (other load, hypervisor steal; a short floor a first run measured "
            f"may have missed the host's rarer stalls: make bench measures a longer one)")


# --- the summary ---------------------------------------------------------------------------
def _count(value) -> str:
    return str(value) if isinstance(value, int) else "-"


def _steps(s: dict) -> str:
    if "steps" not in s:
        return _count(s.get("cycles"))
    planned = s.get("steps_planned")
    return f"{s['steps']} of {planned}" if isinstance(planned, int) else _count(s["steps"])


def _deadline(s: dict, key: str):
    """A deadline figure, None where there was no deadline (lockstep: no cycles timed)."""
    return _dig(s, "deadline", key) if _dig(s, "deadline", "cycles") else None


def _misses(s: dict) -> str:
    misses = _deadline(s, "misses")
    if not isinstance(misses, int):
        return "-"
    return f"{misses} ({100 * misses / s['deadline']['cycles']:.3g} %)"


def _reanchors_cell(s: dict) -> str:
    reanchors = _dig(s, "overrun_policy", "reanchors")
    if reanchors is None:
        return "-"
    return f"{reanchors} ({_count(_dig(s, 'overrun_policy', 'steps_skipped'))})"


def _rejected_cell(s: dict) -> str:
    total = _dig(s, "frames", "rejected_total")
    if not total:
        return _count(total)
    reasons = _dig(s, "frames", "rejected") or {}
    return f"{total} ({_reasons({k: v for k, v in reasons.items() if v})})"


def _last_output(s: dict) -> str:
    last = s.get("last_output")
    if not (isinstance(last, dict) and isinstance(last.get("value"), int | float)):
        return "-"
    return f"{last.get('name')} {last['value']:.4g}"


ROWS: tuple[tuple[str, Callable[[dict], str]], ...] = (
    ("steps / cycles", _steps),
    ("overruns / misses", _misses),
    ("longest miss run", lambda s: _count(_deadline(s, "longest_miss_run"))),
    ("re-anchors (steps skipped)", _reanchors_cell),
    ("watchdog trips", lambda s: _count(_dig(s, "watchdog", "trips"))),
    ("frames rejected", _rejected_cell),
    ("frames lost (gaps)", lambda s: _count(_dig(s, "frames", "gaps"))),
    ("stale periods", lambda s: _count(_dig(s, "frames", "stale"))),
    ("late samples", lambda s: _count(_dig(s, "frames", "late_samples"))),
    ("rephases", lambda s: _count(s.get("rephases"))),
    ("last output", _last_output),
    ("ended by", lambda s: str(s.get("stopped_by", "-"))),
)
"""The counters table: (label, cell of one process's stats)."""


def _answered_cell(answer: tuple[int, int] | None) -> str:
    if answer is None:
        return "-"
    answered, samples = answer
    return f"{answered} of {samples} ({100 * answered / samples:.3g} %)"


def _title(stats: dict[str, dict]) -> str:
    first = stats.get("emulator") or next(iter(stats.values()))
    what = [str(first[k]) for k in ("run_id", "scenario", "mode") if k in first]
    return "run " + ", ".join(what)


def counters_table(stats: dict[str, dict]) -> Table | None:
    """Both processes' counters side by side (a row nobody has is left out; None: no
    counters at all)."""
    table = Table(title=_title(stats), box=box.SIMPLE_HEAD, title_justify="left",
                  show_edge=False)
    table.add_column("")
    for role in stats:
        table.add_column(role, justify="right")
    answers = _answers(stats)
    rows = [(label, [cell(s) for s in stats.values()]) for label, cell in ROWS]
    rows.insert(3, ("samples answered", [_answered_cell(answers.get(role)) for role in stats]))
    for label, cells in rows:
        if any(c != "-" for c in cells):
            table.add_row(label, *cells)
    return table if table.row_count else None


def timing_table(stats: dict[str, dict]) -> Table | None:
    """Each process's timing percentiles, one row per series it has (None: no timing, as in
    a progress file)."""
    table = Table(box=box.SIMPLE_HEAD, show_edge=False)
    table.add_column("timing")
    for p in PERCENTILES:
        table.add_column(p, justify="right")
    for role, s in stats.items():
        for name in TIMING:
            series = _dig(s, "timing", name)
            if isinstance(series, dict) and series.get("count"):
                table.add_row(f"{role} {name.replace('_', ' ')}",
                              *(duration_text(series.get(f"{p}_us")) for p in PERCENTILES))
    return table if table.row_count else None


def print_summary(stats: dict[str, dict], judged: Verdict, file: IO[str] | None = None,
                  story: list[str] | None = None) -> None:
    """The summary (counters, timing, what the add-on did: ``story``'s lines), then the
    verdict with each problem's fix."""
    console = Console(file=file, highlight=False)
    tables = [counters_table(stats), timing_table(stats)] if stats else []
    for table in tables:
        if table is not None:
            console.print(table)
            console.print()
    if story:
        for line in story:
            console.print(Text(line))
        console.print()
    console.print(Text(f"verdict: {judged.headline()}",
                       style="bold green" if judged.healthy else "bold red"))
    if judged.problems:
        # a grid: a problem's wrapped lines stay indented under it
        problems = Table.grid(padding=(0, 1), pad_edge=True)
        problems.add_column()
        problems.add_column()
        for what, fix in judged.problems:
            problems.add_row("-", what)
            problems.add_row("", Text(f"fix: {fix}", style="dim"))
        console.print(problems)


def status_line(stats: dict[str, dict], duration: float) -> str:
    """One line on a run in progress, from the stats files the processes rewrite about once
    a second: plant time, overruns, misses, watchdog trips, the last output."""
    emulator, controller = stats.get("emulator", {}), stats.get("controller", {})
    parts = []
    plant_time = emulator.get("plant_time_s")
    if isinstance(plant_time, int | float):
        parts.append(f"plant {plant_time:.1f} / {duration:g} s")
    for label, value in (("overruns", _dig(emulator, "deadline", "misses")),
                         ("misses", _dig(controller, "deadline", "misses")),
                         ("watchdog trips", _dig(emulator, "watchdog", "trips"))):
        if isinstance(value, int):
            parts.append(f"{label} {value}")
    last = _last_output(emulator)
    if last != "-":
        parts.append(last)
    return "  ".join(parts)

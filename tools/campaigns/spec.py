"""A campaign's declaration (TOML) and the cases it expands to.

    name = "my-campaign"
    baseline = "pi"                  # rms_ratio's reference: this setting, same case, batch
    duration_s = 20.0                # each run; the disturbance starts at start_s

    [cases]
    conditions = ["II"]              # Table I's conditions by name, and/or
    grid = {p78_mw = [150, 300], tie_km = [250, 400]}   # every P78 x tie-length pair
    disturbances = ["A", "G"]        # Table I's letters, at every point
    start_s = 1.0
    scenarios = ["my-fault.json"]    # and scenario files, each a case of its own (its
                                     # condition, events, ambient, duration; disturbance
                                     # "scenario"), relative to the campaign file

    [impairments.clean]              # a name and its impairments (none: the clean link)
    [impairments.delay-50ms]
    delay_ms = 50                    # the add-on's controls on their way to the plant
    [impairments.loss-1pct]
    loss = 0.01                      # controls lost on the way (meas_loss: measurements)
    # also: delay_jitter_ms, meas_delay_ms, meas_delay_jitter_ms, meas_loss, seed

    [modes.batch]                    # every case (the study engine: Dask)
    [modes.lockstep]                 # a selection: points, disturbances, impairments
    points = ["II"]
    disturbances = ["A"]
    [modes.realtime]                 # one at a time, paced, judged against the floor
    points = ["II"]                  # measured for floor_s (10) right before them
    disturbances = ["A"]
    impairments = ["clean"]
    duration_s = 20.0

    [criteria]                       # each: min or max (CRITERIA names them all)
    damping_ratio = {min = 0.05}
    rms_ratio = {max = 0.9}
    deadline_misses = {max = "floor"}

A case is (mode, operating point, disturbance, impairment); a criterion is judged on every
case of every mode it applies to (``CRITERIA``), the delay margin on every (mode, point,
disturbance) over its pure-delay impairments (where it has two or more).
"""

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bridge.documents import read_document
from emulator.scenarios import CONDITIONS, DEFAULT_DURATION_S, DISTURBANCES

MODES = ("batch", "lockstep", "realtime")


@dataclass(frozen=True)
class Criterion:
    """A criterion's meaning as the README names it: its unit, the modes it is judged in."""

    description: str
    unit: str
    modes: tuple[str, ...] = MODES
    per: str = "case"
    """``case``: judged on each case; ``group``: on each (mode, point, disturbance)."""


CRITERIA = {
    "damping_ratio": Criterion("damping ratio of the inter-area mode of P78", "%"),
    "rms_ratio": Criterion("P78 oscillation RMS over the baseline's, same case", ""),
    "settling_s": Criterion("time from the disturbance's end until P78 stays within 10 % of "
                            "its largest deviation", "s"),
    "saturated_share": Criterion("share of the window the add-on input is at its limit", ""),
    "control_effort": Criterion("RMS of the add-on input after the disturbance", "pu"),
    "delay_margin_s": Criterion("largest added control delay up to which the law damps better "
                                "than the baseline at every delay tried", "s", per="group"),
    "deadline_misses": Criterion("controller deadline misses and emulator overruns per minute",
                                 "/min", modes=("realtime",)),
    "law_failures": Criterion("samples the law raised, returned non-finite or was slow", ""),
}
"""The criteria a campaign may declare, by name."""
FLOOR = "floor"
"""``deadline_misses = {max = "floor"}``: what this machine's platform floor allows."""
IMPAIRMENT_FIELDS = ("delay_ms", "delay_jitter_ms", "meas_delay_ms", "meas_delay_jitter_ms",
                     "loss", "meas_loss", "seed")
MODE_FIELDS = ("points", "disturbances", "impairments", "duration_s", "floor_s")
FLOOR_S = 10.0
"""How long the platform floor is measured before the real-time cases (``floor_s``)."""
MAX_CASES = 100_000


class CampaignError(ValueError):
    """A campaign file with an unknown field or a value out of range."""


@dataclass(frozen=True)
class Impairment:
    """The link's impairments of one case, in seconds and fractions."""

    name: str
    delay_s: float = 0.0
    delay_jitter_s: float = 0.0
    meas_delay_s: float = 0.0
    meas_delay_jitter_s: float = 0.0
    loss: float = 0.0
    meas_loss: float = 0.0
    seed: int = 1

    @property
    def pure_delay(self) -> bool:
        """Only a fixed control delay (or none): what the delay margin is read over."""
        return (self.delay_jitter_s, self.meas_delay_s, self.meas_delay_jitter_s, self.loss,
                self.meas_loss) == (0.0,) * 5


@dataclass(frozen=True)
class Point:
    """An operating point: Table I's condition or a grid pair, named; or a scenario file's
    condition, with the file's document (its events instead of the disturbances)."""

    name: str
    p78_mw: float
    tie_km: float
    document: tuple[tuple[str, Any], ...] | None = None
    """The scenario file's fields, as a hashable value."""


SCENARIO = "scenario"
"""The disturbance of a scenario file's case: its own events."""


@dataclass(frozen=True)
class Case:
    """One run to judge, picklable for a worker."""

    mode: str
    point: Point
    disturbance: str
    impairment: Impairment
    duration_s: float
    start_s: float

    @property
    def name(self) -> str:
        return f"{self.mode}.{self.point.name}.{self.disturbance}.{self.impairment.name}"

    @property
    def group(self) -> str:
        """The (mode, point, disturbance) the delay margin is judged on."""
        return f"{self.mode}.{self.point.name}.{self.disturbance}"

    def scenario(self) -> dict:
        """The case as a scenario document (``emulator.scenarios``)."""
        if self.point.document is not None:
            return dict(self.point.document)
        return {"name": f"{self.point.name}-{self.disturbance}",
                "condition": {"p78_mw": self.point.p78_mw, "tie_km": self.point.tie_km},
                "events": [{**DISTURBANCES[self.disturbance], "start_s": self.start_s}],
                "duration_s": self.duration_s}

    def key(self, setting: str, law_params: dict, version: str) -> str:
        """What identifies this case's result under ``setting``: a resumed campaign skips
        the keys done. The baseline's batch run of a case has one key whatever the mode."""
        text = json.dumps({"scenario": self.scenario(), "mode": self.mode,
                           "impairment": self.impairment.__dict__, "setting": setting,
                           "law_params": law_params, "version": version}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Limit:
    name: str
    bound: str
    """``min`` or ``max``."""
    value: float | str
    """A number, or ``FLOOR``."""

    def text(self) -> str:
        sign = ">=" if self.bound == "min" else "<="
        value = self.value if isinstance(self.value, str) else f"{self.value:g}"
        return f"{self.name} {sign} {value}"


@dataclass(frozen=True)
class CampaignSpec:
    name: str
    baseline: str
    duration_s: float
    start_s: float
    points: tuple[Point, ...]
    disturbances: tuple[str, ...]
    impairments: tuple[Impairment, ...]
    modes: dict[str, dict[str, Any]]
    """Each mode declared: its selection (point, disturbance and impairment names) and its
    runs' duration."""
    criteria: tuple[Limit, ...]
    source: dict = field(default_factory=dict)

    def cases(self) -> list[Case]:
        """Every case of every mode, in the file's order."""
        out = []
        for mode, chosen in self.modes.items():
            for point in self.points:
                if point.name not in chosen["points"]:
                    continue
                disturbances = [d for d in self.disturbances if d in chosen["disturbances"]] \
                    if point.document is None else [SCENARIO]
                duration = chosen["duration_s"] if point.document is None else float(
                    dict(point.document).get("duration_s", DEFAULT_DURATION_S))
                for disturbance in disturbances:
                    for impairment in self.impairments:
                        if impairment.name in chosen["impairments"]:
                            out.append(Case(mode, point, disturbance, impairment, duration,
                                            self.start_s))
        return out


def _number(value: Any, where: str, low: float = 0.0, high: float = math.inf,
            open_high: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(value) or value < low or value > high \
            or (open_high and value >= high):
        bound = f"[{low:g}, {high:g}{')' if open_high else ']'}"
        raise CampaignError(f"{where}: {value!r} is not a number in {bound}")
    return float(value)


def _names(value: Any, where: str, known: list[str]) -> list[str]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise CampaignError(f"{where}: give a non-empty list of names, got {value!r}")
    unknown = [v for v in value if v not in known]
    if unknown:
        raise CampaignError(f"{where}: {unknown} not among {', '.join(known)}")
    if len(set(value)) != len(value):
        raise CampaignError(f"{where}: names repeat: {value}")
    return list(value)


def _scenario_points(files: Any, folder: Path) -> list[Point]:
    """A point per scenario file: its condition, named by the file's scenario name."""
    from emulator.scenarios import ScenarioError, parse_scenario

    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise CampaignError(f"[cases] scenarios: give a list of scenario files, got {files!r}")
    out = []
    for name in files:
        path = folder / name
        document = read_document(path, "scenario file", CampaignError, "json")
        try:
            scenario = parse_scenario(document)
        except ScenarioError as exc:
            raise CampaignError(f"[cases] scenarios: {path}: {exc}") from None
        if scenario.condition is None or not scenario.events:
            raise CampaignError(f"[cases] scenarios: {path}: a case needs the UPFC system "
                                f"(a condition) and a disturbance (events)")
        out.append(Point(scenario.name, scenario.condition.p78_mw, scenario.condition.tie_km,
                         tuple(sorted(document.items()))))
    return out


def _points(raw: dict, folder: Path) -> tuple[Point, ...]:
    if "conditions" in raw:
        names = _names(raw["conditions"], "[cases] conditions", list(CONDITIONS))
    else:  # condition II by default, unless a grid or scenario files are given
        names = [] if {"grid", "scenarios"} & set(raw) else ["II"]
    points = [Point(name, CONDITIONS[name].p78_mw, CONDITIONS[name].tie_km) for name in names]
    grid = raw.get("grid")
    if grid is not None:
        if not isinstance(grid, dict) or set(grid) != {"p78_mw", "tie_km"}:
            raise CampaignError(f"[cases] grid: give {{p78_mw = [...], tie_km = [...]}}, got "
                                f"{grid!r}")
        for axis in ("p78_mw", "tie_km"):
            if not isinstance(grid[axis], list) or not grid[axis]:
                raise CampaignError(f"[cases] grid.{axis}: give a non-empty list")
        for p78 in grid["p78_mw"]:
            for tie in grid["tie_km"]:
                p = _number(p78, "[cases] grid.p78_mw", 1.0, 2000.0)
                t = _number(tie, "[cases] grid.tie_km", 1.0, 5000.0)
                points.append(Point(f"{p:g}MW-{t:g}km", p, t))
    points += _scenario_points(raw.get("scenarios", []), folder)
    names = [p.name for p in points]
    if len(set(names)) != len(names):
        raise CampaignError(f"[cases]: operating points repeat: {names}")
    return tuple(points)


def _impairments(raw: Any) -> tuple[Impairment, ...]:
    if raw is None:
        return (Impairment("clean"),)
    if not isinstance(raw, dict) or not raw:
        raise CampaignError("[impairments]: give tables [impairments.NAME]")
    out = []
    for name, fields in raw.items():
        where = f"[impairments.{name}]"
        if not isinstance(fields, dict):
            raise CampaignError(f"{where}: must be a table")
        unknown = set(fields) - set(IMPAIRMENT_FIELDS)
        if unknown:
            raise CampaignError(f"{where}: unknown fields {sorted(unknown)}; fields: "
                                f"{', '.join(IMPAIRMENT_FIELDS)}")
        seconds = {f"{k[:-3]}_s": _number(fields.get(k, 0.0), f"{where} {k}", 0.0, 59_999.0)
                   / 1e3 for k in IMPAIRMENT_FIELDS if k.endswith("_ms")}
        losses = {k: _number(fields.get(k, 0.0), f"{where} {k}", 0.0, 1.0, open_high=True)
                  for k in ("loss", "meas_loss")}
        seed = fields.get("seed", 1)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise CampaignError(f"{where} seed: an integer >= 0, got {seed!r}")
        out.append(Impairment(name, **seconds, **losses, seed=seed))
    return tuple(out)


def _modes(raw: Any, points: tuple[Point, ...], disturbances: tuple[str, ...],
           impairments: tuple[Impairment, ...], duration_s: float) -> dict[str, dict]:
    if not isinstance(raw, dict) or not raw:
        raise CampaignError(f"[modes]: declare at least one of {', '.join(MODES)} "
                            f"([modes.batch])")
    unknown = set(raw) - set(MODES)
    if unknown:
        raise CampaignError(f"[modes]: unknown modes {sorted(unknown)}; modes: "
                            f"{', '.join(MODES)}")
    out = {}
    for mode in MODES:
        if mode not in raw:
            continue
        fields = raw[mode]
        where = f"[modes.{mode}]"
        if not isinstance(fields, dict) or set(fields) - set(MODE_FIELDS):
            raise CampaignError(f"{where}: fields are {', '.join(MODE_FIELDS)}, got "
                                f"{fields!r}")
        out[mode] = {
            "points": _names(fields.get("points", [p.name for p in points]),
                             f"{where} points", [p.name for p in points]),
            "disturbances": _names(fields.get("disturbances", list(disturbances)),
                                   f"{where} disturbances", list(disturbances)),
            "impairments": _names(fields.get("impairments", [i.name for i in impairments]),
                                  f"{where} impairments", [i.name for i in impairments]),
            "duration_s": _number(fields.get("duration_s", duration_s),
                                  f"{where} duration_s", 5.0, 3600.0),
            "floor_s": _number(fields.get("floor_s", FLOOR_S), f"{where} floor_s", 1.0,
                               600.0)}
    return out


def _criteria(raw: Any, modes: dict[str, dict], impairments: tuple[Impairment, ...]
              ) -> tuple[Limit, ...]:
    if not isinstance(raw, dict) or not raw:
        raise CampaignError(f"[criteria]: declare at least one ({', '.join(CRITERIA)})")
    out = []
    for name, bound in raw.items():
        where = f"[criteria] {name}"
        if name not in CRITERIA:
            raise CampaignError(f"{where}: unknown; criteria: {', '.join(CRITERIA)}")
        if not isinstance(bound, dict) or len(bound) != 1 or set(bound) - {"min", "max"}:
            raise CampaignError(f"{where}: give {{min = X}} or {{max = X}}, got {bound!r}")
        (kind, value), = bound.items()
        if value == FLOOR:
            if name != "deadline_misses" or kind != "max":
                raise CampaignError(f"{where}: \"floor\" is deadline_misses' max only")
        else:
            value = _number(value, where, -math.inf)
        if not set(CRITERIA[name].modes) & set(modes):
            raise CampaignError(f"{where}: judged in {', '.join(CRITERIA[name].modes)} "
                                f"only, and the campaign has no such mode")
        if name == "delay_margin_s" and sum(i.pure_delay for i in impairments) < 2:
            raise CampaignError(f"{where}: needs at least two impairments of a control delay "
                                f"alone (delay_ms, the clean link's 0 counting)")
        out.append(Limit(name, kind, value))
    return tuple(out)


def parse_campaign(source: dict, folder: Path = Path(".")) -> CampaignSpec:
    """A campaign from its TOML form, every field checked; scenario files are read from
    ``folder`` (the campaign file's)."""
    unknown = set(source) - {"name", "baseline", "duration_s", "cases", "impairments",
                             "modes", "criteria"}
    if unknown:
        raise CampaignError(f"unknown campaign fields: {sorted(unknown)}")
    cases = source.get("cases", {})
    if not isinstance(cases, dict) or set(cases) - {"conditions", "grid", "disturbances",
                                                    "start_s", "scenarios"}:
        raise CampaignError(f"[cases]: fields are conditions, grid, disturbances, start_s, "
                            f"scenarios; got {cases!r}")
    points = _points(cases, folder)
    disturbances = tuple(_names(cases.get("disturbances", ["A"]), "[cases] disturbances",
                                list(DISTURBANCES)))
    start_s = _number(cases.get("start_s", 1.0), "[cases] start_s", 0.0, 60.0)
    duration_s = _number(source.get("duration_s", 20.0), "duration_s", 5.0, 3600.0)
    if start_s + 3.0 > duration_s:
        raise CampaignError(f"duration_s {duration_s:g}: leaves no window after the "
                            f"disturbance at {start_s:g} s")
    impairments = _impairments(source.get("impairments"))
    modes = _modes(source.get("modes"), points, disturbances, impairments, duration_s)
    baseline = source.get("baseline", "pi")
    from bridge.settings import parse_setting

    try:
        parse_setting(str(baseline))
    except ValueError as exc:
        raise CampaignError(f"baseline: {exc}") from None
    spec = CampaignSpec(str(source.get("name", "campaign")), str(baseline), duration_s,
                        start_s, points, disturbances, impairments, modes,
                        _criteria(source.get("criteria"), modes, impairments), source)
    if len(spec.cases()) > MAX_CASES:
        raise CampaignError(f"{len(spec.cases())} cases, more than {MAX_CASES}")
    return spec


def load_campaign(path: Path) -> CampaignSpec:
    return parse_campaign(read_document(path, "campaign", CampaignError, "toml"), path.parent)

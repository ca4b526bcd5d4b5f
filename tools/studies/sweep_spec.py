"""A sweep's specification (TOML) and its points.

    name = "transfer-by-tie"
    sampling = "grid"            # or "lhs": a Latin-hypercube sample of `points` cases
    # points = 300               # lhs only
    # lhs_seed = 1
    baseline = "pi"              # every point's rms_ratio is to this setting's, same case

    [axes]                       # an axis left out takes its default (DEFAULT_PARAMS)
    p78_mw = [150, 210, 300, 400]            # a list: these values
    tie_km = {min = 250, max = 600, num = 4} # a range: num values (grid) or continuous (lhs)
    disturbance = ["A", "E", "G"]            # Table I's letters
    start_s = [1.0]                          # when the disturbance comes
    load_model = ["impedance"]               # or "current-p"
    seed = [1, 2]                            # ambient excitation on, this seed (left out: off)
    setting = ["pi", "pi+st-warm", "pi+pod"] # tools.drivers.stepping.STUDY_SETTINGS, pi+LAW

    [run]
    dt = 0.001
    window_s = 15.0              # the analysis window, from window_delay_s after the
    window_delay_s = 0.5         # disturbance is over; the run ends with it

    [figures]
    x = "p78_mw"                 # heat maps over two axes (median over the others)
    y = "tie_km"
    value = "damping_ratio"      # or p78_rms_mw, rms_ratio, saturated_share, freq_hz
    difference = ["pi+st-warm", "pi"]

A case is every axis but the setting; every case runs under every setting (so ratios pair).
A point is one (case, setting): one batch run and its analysis, identified by a hash of its
parameters, the run settings and the package version.
"""

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bridge.documents import read_document
from bridge.settings import parse_setting
from controller.laws import LawError, make_law
from emulator.scenarios import DISTURBANCES
from emulator.two_area import LOAD_MODELS
from tools.drivers.stepping import STUDY_SETTINGS

DEFAULT_PARAMS: dict[str, Any] = {"p78_mw": 300.0, "tie_km": 250.0, "disturbance": "A",
                                  "start_s": 1.0, "load_model": "impedance", "seed": None,
                                  "setting": "pi"}
"""Every axis's value when the spec leaves it out: condition II, fault A at 1 s, no ambient."""
AXES = tuple(DEFAULT_PARAMS)
NUMERIC_AXES = ("p78_mw", "tie_km", "start_s")
"""Axes that take a range; the others take a list of values."""
RUN_DEFAULTS = {"dt": 1e-3, "window_s": 15.0, "window_delay_s": 0.5}
VALUES = ("damping_ratio", "freq_hz", "p78_rms_mw", "rms_ratio", "saturated_share")
"""The figures a heat map may show."""
MAX_POINTS = 1_000_000


class SweepSpecError(ValueError):
    """A sweep spec with an unknown field or a value out of range."""


@dataclass(frozen=True)
class SweepPoint:
    """One (case, setting) to evaluate; picklable for a worker."""

    params: tuple[tuple[str, Any], ...]
    run: tuple[tuple[str, float], ...]
    key: str
    """Hash of params, run and the package version: a resumed sweep skips the keys done."""

    def param(self, name: str) -> Any:
        return dict(self.params)[name]


@dataclass(frozen=True)
class SweepSpec:
    name: str
    sampling: str
    axes: dict[str, Any]
    """Each axis given: a list of values, or (min, max, num) for a numeric range."""
    run: dict[str, float]
    baseline: str
    figures: dict[str, Any]
    points: int | None = None
    lhs_seed: int = 1
    source: dict = field(default_factory=dict)
    """The spec as read, for the results' metadata."""

    @property
    def settings(self) -> list[str]:
        return list(self.axes.get("setting", [DEFAULT_PARAMS["setting"]]))


def _check_value(axis: str, value: Any) -> Any:
    where = f"axis {axis}"
    if axis in NUMERIC_AXES:
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise SweepSpecError(f"{where}: values must be numbers, got {value!r}")
        if (axis == "start_s" and value < 0) or (axis != "start_s" and value <= 0):
            raise SweepSpecError(f"{where}: {value} is out of range (must be "
                                 f"{'>= 0' if axis == 'start_s' else '> 0'})")
        return float(value)
    known: tuple = {"disturbance": tuple(DISTURBANCES), "load_model": LOAD_MODELS,
                    "setting": STUDY_SETTINGS}.get(axis, ())
    if axis == "seed":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise SweepSpecError(f"{where}: ambient seeds are integers >= 0, got {value!r}")
        return value
    law = _law_of(value) if axis == "setting" else None
    if law is not None:
        try:  # pi+LAW: a law that cannot be made fails here, not on every worker
            make_law(law)
        except LawError as exc:
            raise SweepSpecError(f"{where}: {exc}") from None
        return value
    if value not in known:
        raise SweepSpecError(f"{where}: {value!r} is not one of {', '.join(known)}"
                             f"{' or pi+LAW' if axis == 'setting' else ''}")
    return value


def _axis(axis: str, spec: Any) -> Any:
    if isinstance(spec, list):
        if not spec:
            raise SweepSpecError(f"axis {axis}: needs at least one value")
        values = [_check_value(axis, v) for v in spec]
        if len(set(values)) != len(values):
            raise SweepSpecError(f"axis {axis}: values repeat: {spec}")
        return values
    if isinstance(spec, dict):
        if axis not in NUMERIC_AXES:
            raise SweepSpecError(f"axis {axis}: a range is for {', '.join(NUMERIC_AXES)}; "
                                 f"give a list of values")
        unknown = set(spec) - {"min", "max", "num"}
        if unknown or not {"min", "max"} <= set(spec):
            raise SweepSpecError(f"axis {axis}: a range is {{min = .., max = .., num = ..}}, "
                                 f"got {spec}")
        lo, hi = _check_value(axis, spec["min"]), _check_value(axis, spec["max"])
        num = spec.get("num")
        if not lo < hi:
            raise SweepSpecError(f"axis {axis}: min {lo} must be below max {hi}")
        if num is not None and (isinstance(num, bool) or not isinstance(num, int) or num < 2):
            raise SweepSpecError(f"axis {axis}: num must be an integer >= 2, got {num!r}")
        return (lo, hi, num)
    raise SweepSpecError(f"axis {axis}: give a list of values or a range table, got {spec!r}")


def parse_spec(source: dict) -> SweepSpec:
    """A spec from its TOML form, every field checked."""
    unknown = set(source) - {"name", "sampling", "points", "lhs_seed", "baseline", "axes",
                             "run", "figures"}
    if unknown:
        raise SweepSpecError(f"unknown sweep fields: {sorted(unknown)}")
    sampling = source.get("sampling", "grid")
    if sampling not in ("grid", "lhs"):
        raise SweepSpecError(f"sampling must be 'grid' or 'lhs', got {sampling!r}")
    raw_axes = source.get("axes", {})
    if not isinstance(raw_axes, dict):
        raise SweepSpecError("[axes] must be a table")
    unknown = set(raw_axes) - set(AXES)
    if unknown:
        raise SweepSpecError(f"unknown axes {sorted(unknown)}; axes: {', '.join(AXES)}")
    axes = {name: _axis(name, spec) for name, spec in raw_axes.items()}
    if isinstance(axes.get("setting"), tuple):
        raise SweepSpecError("axis setting: give a list of settings")
    points = source.get("points")
    if sampling == "lhs":
        if isinstance(points, bool) or not isinstance(points, int) or points < 1:
            raise SweepSpecError(f"lhs sampling needs points = N (cases, N >= 1), got "
                                 f"{points!r}")
    elif points is not None:
        raise SweepSpecError("points is for lhs sampling; a grid has every combination")
    if sampling == "grid":
        for name, spec in axes.items():
            if isinstance(spec, tuple) and spec[2] is None:
                raise SweepSpecError(f"axis {name}: a grid range needs num = N")
    run = dict(RUN_DEFAULTS)
    raw_run = source.get("run", {})
    unknown = set(raw_run) - set(RUN_DEFAULTS)
    if unknown:
        raise SweepSpecError(f"unknown [run] fields {sorted(unknown)}; fields: "
                             f"{', '.join(RUN_DEFAULTS)}")
    for name, value in raw_run.items():
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not (value > 0 or (name == "window_delay_s" and value == 0)):
            raise SweepSpecError(f"[run] {name} must be a positive number, got {value!r}")
        run[name] = float(value)
    if run["window_s"] < 2.0:
        raise SweepSpecError(f"[run] window_s must be at least 2 s to estimate a mode of "
                             f"0.2-0.8 Hz, got {run['window_s']}")
    settings = axes.get("setting", [DEFAULT_PARAMS["setting"]])
    baseline = source.get("baseline", "pi" if "pi" in settings else settings[0])
    if baseline not in settings:
        raise SweepSpecError(f"baseline {baseline!r} is not one of the settings {settings}")
    figures = _figures(source.get("figures", {}), axes, settings, baseline)
    seed = source.get("lhs_seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepSpecError(f"lhs_seed must be an integer >= 0, got {seed!r}")
    return SweepSpec(str(source.get("name", "sweep")), sampling, axes, run, baseline,
                     figures, points, seed, source)


def _figures(raw: dict, axes: dict, settings: list[str], baseline: str) -> dict:
    unknown = set(raw) - {"x", "y", "value", "difference"}
    if unknown:
        raise SweepSpecError(f"unknown [figures] fields {sorted(unknown)}")
    varied = [a for a in AXES if a != "setting" and a in axes
              and (isinstance(axes[a], tuple) or len(axes[a]) > 1)]
    x = raw.get("x", varied[0] if varied else None)
    y = raw.get("y", varied[1] if len(varied) > 1 else None)
    for name, axis in (("x", x), ("y", y)):
        if axis is not None and (axis not in AXES or axis == "setting"):
            raise SweepSpecError(f"[figures] {name} = {axis!r} is not a case axis "
                                 f"({', '.join(a for a in AXES if a != 'setting')})")
    if x is not None and x == y:
        raise SweepSpecError(f"[figures] x and y are the same axis ({x})")
    value = raw.get("value", "damping_ratio")
    if value not in VALUES:
        raise SweepSpecError(f"[figures] value must be one of {', '.join(VALUES)}, got "
                             f"{value!r}")
    others = [s for s in settings if s != baseline]
    difference = raw.get("difference", [others[0], baseline] if others else None)
    if difference is not None and (not isinstance(difference, list) or len(difference) != 2
                                   or not set(difference) <= set(settings)):
        raise SweepSpecError(f"[figures] difference must name two of the settings "
                             f"{settings}, got {difference!r}")
    return {"x": x, "y": y, "value": value, "difference": difference}


def load_spec(path: Path) -> SweepSpec:
    return parse_spec(read_document(path, "sweep spec", SweepSpecError, "toml"))


def _grid_values(spec: Any) -> list:
    if isinstance(spec, tuple):
        lo, hi, num = spec
        return [float(v) for v in np.linspace(lo, hi, num)]
    return list(spec)


def cases(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every case (all axes but the setting) of the grid, or the Latin-hypercube sample: a
    numeric range is sampled continuously, a list of values by equal strata of [0, 1)."""
    names = [a for a in AXES if a != "setting" and a in spec.axes]
    fixed = {a: DEFAULT_PARAMS[a] for a in AXES if a != "setting" and a not in spec.axes}
    if spec.sampling == "grid":
        count = math.prod(len(_grid_values(spec.axes[a])) for a in names)
        if count * len(spec.settings) > MAX_POINTS:
            raise SweepSpecError(f"the grid has {count * len(spec.settings)} points, more "
                                 f"than {MAX_POINTS}")
        return [{**fixed, **dict(zip(names, combo, strict=True))}
                for combo in itertools.product(*(_grid_values(spec.axes[a]) for a in names))]
    from scipy.stats import qmc

    assert spec.points is not None
    if spec.points * len(spec.settings) > MAX_POINTS:
        raise SweepSpecError(f"{spec.points} cases x {len(spec.settings)} settings is more "
                             f"than {MAX_POINTS} points")
    if not names:
        return [dict(fixed)]
    unit = qmc.LatinHypercube(d=len(names), seed=spec.lhs_seed).random(spec.points)
    out = []
    for row in unit:
        case = dict(fixed)
        for u, name in zip(row, names, strict=True):
            axis = spec.axes[name]
            if isinstance(axis, tuple):
                case[name] = round(float(axis[0] + u * (axis[1] - axis[0])), 6)
            else:
                case[name] = axis[min(int(u * len(axis)), len(axis) - 1)]
        out.append(case)
    return out


def point_key(params: dict[str, Any], run: dict[str, float], version: str) -> str:
    """What identifies a point's result: its parameters, the run settings, the version."""
    text = json.dumps({"params": params, "run": run, "version": version}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def points(spec: SweepSpec, version: str) -> list[SweepPoint]:
    """Every (case, setting) of the spec, cases in order and each case's settings together;
    a case drawn twice (an lhs of few values) is one case."""
    out: list[SweepPoint] = []
    seen = set()
    run = tuple(sorted(spec.run.items()))
    for case in cases(spec):
        for setting in spec.settings:
            params = {**case, "setting": setting}
            key = point_key(params, spec.run, version)
            if key in seen:
                continue
            seen.add(key)
            out.append(SweepPoint(tuple((a, params[a]) for a in AXES), run, key))
    return out


def case_key(params: dict[str, Any]) -> str:
    """The case a point belongs to: its parameters without the setting."""
    return json.dumps({a: params[a] for a in AXES if a != "setting"}, sort_keys=True)


def _law_of(setting: object) -> str | None:
    """The plug-in law of a ``pi+LAW`` setting, else None (``bridge.settings``)."""
    if not isinstance(setting, str):
        return None
    try:
        return parse_setting(setting).law
    except ValueError:
        return None

"""Damping laws as plug-ins: the protocol a law implements, the built-in laws by name, a user's
law as ``module:factory`` or ``path.py:factory`` or an FMI 2.0 / 3.0 co-simulation FMU as
``fmu:PATH.fmu`` (``controller.fmu_law``), and the guard every driver runs a law
behind (batch, lockstep, real time, the same object), so that one law behaves the same in
all three.

A law is called once per sample of the wire contract (20 ms, ``bridge.wire.SAMPLE_TIME_S``):

    class Gain:
        limits = (-0.55, 0.55)                        # optional: u is clipped to them
        def __init__(self, k=-2.0): self.k = k
        def step(self, y, y_ref, u_applied, measurement):
            return self.k * (y - y_ref)               # u, the add-on input (pu of m_se)
        def reset(self): pass                         # the plant restarted
        def diagnostics(self): return {"k": self.k}   # optional: figures for the stats
        def events(self): return []                   # optional: texts for the recording

    def make(k=-2.0): return Gain(float(k))           # --law gain.py:make --law-param k=-1

``y`` is the tie-line power's deviation from its schedule (pu), ``y_ref`` its reference (0),
``u_applied`` the add-on input that reached the plant, and ``measurement`` the plant's
measurement vector (``emulator.dynamics.ALG_NAMES``, v_dc, the machines' speeds) at the
sample. A law that works at a multiple of the sample time keeps its own count.

The guard (``GuardedLaw``): a law that raises, returns a value that is not a finite number or,
in real time, takes longer than its time budget (the controller's deadline) is counted by
reason; its last good control is held, and after ``HOLD_SAMPLES`` failed samples in a row (the
emulator's watchdog: 3 periods) the control is 0 until the law answers again. The run goes
on, and each reason is reported once on stderr. Batch and lockstep runs have no time budget:
a host that stalls for a moment must not change their result (lockstep == batch).
"""

import functools
import importlib
import importlib.util
import math
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from bridge.documents import read_document
from bridge.wire import CONTROL_STATUS, SAMPLE_TIME_S

HOLD_SAMPLES = 3
"""Failed samples the last good control is held for before it is zeroed (the emulator's
watchdog zeroes the add-on input after 3 periods without a valid control)."""
DEFAULT_LIMITS = (-0.55, 0.55)
"""The UPFC add-on input's range (the self-tuning add-on's u_max)."""
FAILURES = ("raised", "non_finite", "slow")
ACTIVE = CONTROL_STATUS.index("active")
HELD = CONTROL_STATUS.index("rejected")
"""The status a held or zeroed sample reports on the wire (the sample was rejected)."""


class LawError(ValueError):
    """A law that cannot be found, made or parametrised."""


@runtime_checkable
class Law(Protocol):
    """What a damping law implements (``limits``, ``diagnostics``, ``events`` and
    ``state_space`` optional: the last is the law's small-signal form (A, B, C, D) at Ts from
    y to u, which Table II closes with the linearised plant)."""

    def step(self, y: float, y_ref: float, u_applied: float,
             measurement: np.ndarray) -> float: ...

    def reset(self) -> None: ...


@runtime_checkable
class Addon(Law, Protocol):
    """A law as the drivers run it (the self-tuning add-ons, a ``GuardedLaw``): with the
    figures they record at each sample (NaN where it has none) and its counters for the
    run's summary."""

    @property
    def status(self) -> str: ...

    @property
    def status_code(self) -> int: ...

    @property
    def alpha(self) -> float: ...

    @property
    def mode(self) -> tuple[float, float]: ...

    @property
    def validity(self) -> tuple[float, float]: ...

    @property
    def theta(self) -> np.ndarray: ...

    @property
    def theta_names(self) -> list[str]: ...

    @property
    def counters(self) -> dict[str, Any]: ...


def _self_tuning(**params: Any) -> Law:
    from controller.addon import SelfTuningAddon

    return SelfTuningAddon(**params)


def _pod(**params: Any) -> Law:
    from controller.pod import make

    return make(**params)


BUILTIN: dict[str, Callable[..., Law]] = {"st": _self_tuning, "pod": _pod}
"""The laws known by name: the self-tuning add-on (``pi+st``), the lead-lag POD."""
FMU_PREFIX = "fmu:"
"""``fmu:PATH.fmu``: a co-simulation FMU as the law (``controller.fmu_law``)."""


def _fmu(path: str) -> Callable[..., Law]:
    from controller.fmu_law import make

    return functools.partial(make, path)


def _factory(spec: str) -> Callable[..., Any]:
    if spec in BUILTIN:
        return BUILTIN[spec]
    if spec.startswith(FMU_PREFIX):
        return _fmu(spec[len(FMU_PREFIX):])
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name:
        raise LawError(f"law {spec!r}: give a name ({', '.join(BUILTIN)}), "
                       f"module:factory, path.py:factory or fmu:PATH.fmu")
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise LawError(f"law {spec!r}: no file {path}")
        loader = importlib.util.spec_from_file_location(f"upfc_hil_law_{path.stem}", path)
        if loader is None or loader.loader is None:
            raise LawError(f"law {spec!r}: cannot load {path}")
        module = importlib.util.module_from_spec(loader)
        try:
            loader.loader.exec_module(module)
        except Exception as exc:
            raise LawError(f"law {spec!r}: {path} failed to load: "
                           f"{type(exc).__name__}: {exc}") from None
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as exc:
            raise LawError(f"law {spec!r}: cannot import {where}: {exc}") from None
    factory = getattr(module, name, None)
    if not callable(factory):
        raise LawError(f"law {spec!r}: {where} has no callable {name!r}")
    return factory


def make_law(spec: str, params: dict[str, Any] | None = None) -> Law:
    """The law ``spec`` names, made with ``params`` (its factory's keyword arguments)."""
    factory = _factory(spec)
    try:
        law = factory(**(params or {}))
    except TypeError as exc:
        raise LawError(f"law {spec!r}: its factory refused the parameters "
                       f"{sorted(params or {})}: {exc}") from None
    if not isinstance(law, Law):
        raise LawError(f"law {spec!r}: its factory returned {type(law).__name__}, which has "
                       f"no step(y, y_ref, u_applied, measurement) and reset()")
    return law


def parse_law_param(text: str) -> tuple[str, Any]:
    """``key=value``: the value as a TOML literal (numbers, booleans, strings in quotes,
    arrays), else the text itself."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise LawError(f"--law-param {text!r}: give key=value")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return key.strip(), parsed


def load_law_file(path: Path) -> tuple[str, dict[str, Any]]:
    """A law file (TOML): ``law = "NAME or module:factory"`` and a ``[params]`` table."""
    spec = read_document(path, "law file", LawError, "toml")
    unknown = set(spec) - {"law", "params"}
    if unknown or not isinstance(spec.get("law"), str) \
            or not isinstance(spec.get("params", {}), dict):
        raise LawError(f"law file {path}: expected law = \"...\" and a [params] table, got "
                       f"{sorted(spec)}")
    return spec["law"], dict(spec.get("params", {}))


def law_choice(law: str | None, law_param: list[str] | None = None,
               law_file: Path | None = None) -> tuple[str, dict[str, Any]] | None:
    """The law and parameters of ``--law``, ``--law-param`` (repeated) and ``--law-file``
    (the file's, with each ``--law-param`` on top; ``--law`` names another law than the
    file's only by mistake), or None without a law."""
    spec, params = load_law_file(law_file) if law_file is not None else (law, {})
    if law_file is not None and law is not None and law != spec:
        raise LawError(f"--law {law} and --law-file {law_file} (law = {spec!r}) disagree")
    params.update(parse_law_param(text) for text in law_param or [])
    if spec is None:
        if params:
            raise LawError("--law-param needs --law or --law-file")
        return None
    return spec, params


@dataclass(frozen=True)
class LawConfig:
    ts: float = SAMPLE_TIME_S


class GuardedLaw:
    """A law behind the failure policy, with the attributes the drivers record for any add-on
    (NaN where the law has no such figure)."""

    validity = (math.nan, math.nan)

    def __init__(self, law: Law, name: str, budget_s: float | None = None,
                 report: Callable[[str], None] | None = None) -> None:
        self.law = law
        self.name = name
        self.theta = np.empty(0)
        self.theta_names: list[str] = []
        self.budget_s = budget_s
        self.config = LawConfig()
        lo, hi = getattr(law, "limits", DEFAULT_LIMITS)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise LawError(f"law {name!r}: limits must be finite with lo < hi, got {(lo, hi)}")
        self.limits = (float(lo), float(hi))
        self.failures = dict.fromkeys(FAILURES, 0)
        self.held = 0
        self.zeroed = 0
        self.samples = 0
        self.status_code = ACTIVE
        self._last = 0.0
        self._in_a_row = 0
        self._reported: set[str] = set()
        self._report = report or (lambda text: print(text, file=sys.stderr, flush=True))
        self._diagnostics = self._read_diagnostics()

    def step(self, y: float, y_ref: float = 0.0, u_applied: float | None = None,
             measurement: np.ndarray | None = None) -> float:
        """One sample of the law, or its last good control / 0 when it fails."""
        u = self._guarded_step(y, y_ref, u_applied, measurement)
        self._diagnostics = self._read_diagnostics()
        return u

    def _guarded_step(self, y: float, y_ref: float, u_applied: float | None,
                      measurement: np.ndarray | None) -> float:
        self.samples += 1
        started = time.perf_counter()
        reason, detail = None, ""
        try:
            u = self.law.step(float(y), float(y_ref),
                              self._last if u_applied is None else float(u_applied),
                              np.empty(0) if measurement is None else measurement)
            u = float(u)
        except Exception as exc:
            reason, detail = "raised", f"{type(exc).__name__}: {exc}"
        else:
            took = time.perf_counter() - started
            if not math.isfinite(u):
                reason, detail = "non_finite", f"returned {u}"
            elif self.budget_s is not None and took > self.budget_s:
                reason, detail = "slow", (f"took {1e3 * took:.2f} ms, budget "
                                          f"{1e3 * self.budget_s:.2f} ms")
        if reason is None:
            self._in_a_row = 0
            self.status_code = ACTIVE
            self._last = min(max(u, self.limits[0]), self.limits[1])
            return self._last
        self.failures[reason] += 1
        self._in_a_row += 1
        self.status_code = HELD
        if reason not in self._reported:
            self._reported.add(reason)
            self._report(f"law {self.name}: {reason} at sample {self.samples} ({detail}); its "
                         f"last control is held, then 0 after {HOLD_SAMPLES} failed samples; "
                         f"counted in the stats (law_failures), further ones not printed")
        if self._in_a_row > HOLD_SAMPLES:
            self.zeroed += 1
            self._last = 0.0
        else:
            self.held += 1
        return self._last

    def reset(self) -> None:
        self.law.reset()
        self._diagnostics = self._read_diagnostics()
        self._last = 0.0
        self._in_a_row = 0
        self.status_code = ACTIVE

    @property
    def status(self) -> str:
        return CONTROL_STATUS[self.status_code]

    def _read_diagnostics(self) -> dict[str, float]:
        call = getattr(self.law, "diagnostics", None)
        if call is None:
            return {}
        try:
            return {str(k): float(v) for k, v in dict(call()).items()}
        except Exception as exc:
            return {"diagnostics_failed": math.nan, f"error: {exc}": math.nan}

    def diagnostics(self) -> dict[str, float]:
        """The law's named figures after the last sample (empty when it has none): read once
        a sample, however many of the drivers' attributes use them."""
        return self._diagnostics

    @property
    def alpha(self) -> float:
        return self._diagnostics.get("alpha", math.nan)

    @property
    def mode(self) -> tuple[float, float]:
        d = self._diagnostics
        return d.get("freq_hz", math.nan), d.get("damping_ratio", math.nan)

    def events(self) -> list[str]:
        call = getattr(self.law, "events", None)
        try:
            return [str(e) for e in call()] if call is not None else []
        except Exception as exc:
            return [f"law events failed: {exc}"]

    @property
    def counters(self) -> dict[str, Any]:
        return {"law": self.name, "samples": self.samples, "law_failures": dict(self.failures),
                "held": self.held, "zeroed": self.zeroed, "diagnostics": self._diagnostics}


def guarded(spec: str, params: dict[str, Any] | None = None,
            budget_s: float | None = None) -> GuardedLaw:
    """The law ``spec`` behind the guard: what every driver runs for ``--law`` (``budget_s``:
    the real-time controller's deadline; None in batch and lockstep)."""
    return GuardedLaw(make_law(spec, params), spec, budget_s)

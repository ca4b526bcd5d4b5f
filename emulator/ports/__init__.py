"""The emulator's ports: the two seams of its paced loop, where its measurements go and where
its controls come from.

Every published measurement goes to the Zenoh stream of record (``zenoh_link.Outbox``: it
numbers them, and a control of any transport answers one of those numbers) and then to each
optional ``MeasurementSink`` (the C37.118 PMU, raw UDP). The controls come from one
``ControlSource``: the one a sink brings back on its own link (UDP), else the Zenoh control
frames. A transport is a module here (its options group, whose ``make`` builds its sink or
None when its flags are off) and its group's field in ``EmulatorOptions.transports``.
"""

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
import zenoh

from bridge.wire import Frame, Keys
from emulator.plant import Plant


class Stamps(Protocol):
    """The stream of record's book of PMU stamps (``zenoh_link.Outbox.stamped``)."""

    def stamped(self, stamp_us: int, seq: int) -> None: ...


@dataclass(frozen=True)
class PortContext:
    """What a transport may know of the run when it is made (before any session)."""

    plant: Plant
    layout: int
    every: int
    """Plant steps a controller sample."""
    mode: str
    scenario: str
    run_id: str
    duration: float
    stamps: Stamps
    wall_s: Callable[[int], float]
    """Wall-clock seconds since the loop began of a monotonic instant (0 before)."""


class ControlSource(ABC):
    """Where the paced loop's controls come from (real time: the newest not yet taken). The
    methods that are not abstract are hooks, empty unless a source needs them."""

    awaits_controller: bool = True
    """The loop starts only once an upfc-hil controller's liveliness token is there."""

    def listen(self, session: zenoh.Session, keys: Keys, lockstep: bool) -> None:  # noqa: B027
        """Start hearing controls, in the session after the emulator's token (a source on a
        link of its own hears from ``open``)."""

    def unlisten(self) -> None:  # noqa: B027
        """The loop ended: stop hearing."""

    @abstractmethod
    def take(self) -> Frame | None:
        """The newest valid control not taken yet, answering a measurement of record."""

    def fates(self) -> dict:
        """What became of the accepted controls besides being applied (none counted by
        default)."""
        return {"superseded": 0, "untaken": 0}


class AnsweringSource(ControlSource):
    """A source whose every control answers one measurement, in order: a sample step may wait
    for its answer, and lockstep blocks on it."""

    @abstractmethod
    def wait_answer(self, seq: int, until_ns: int) -> bool:
        """Block until a control answering measurement ``seq`` (or a later one) came (True),
        or the monotonic clock reached ``until_ns`` (False)."""

    @abstractmethod
    def next(self, timeout_s: float) -> Frame | None:
        """Lockstep: the next control in arrival order, or None after ``timeout_s``."""


class MeasurementSink(ABC):
    """A transport the plant's measurements also go out on (its methods that are not abstract
    are hooks, empty unless a sink needs them)."""

    @abstractmethod
    def open(self) -> None:
        """Bind or listen, and say where (before the session's body; ValueError when it
        cannot)."""

    @abstractmethod
    def close(self) -> None: ...

    @abstractmethod
    def counters(self) -> dict: ...

    @abstractmethod
    def publish(self, k: int, seq: int, sample: bool, values: tuple,
                measured: np.ndarray) -> None:
        """Step ``k``'s measurement, published on the stream of record as ``seq``
        (``sample``: a controller sample instant); ``values`` are the controller's inputs and
        then ``measured``."""

    def started(self) -> None:  # noqa: B027
        """The paced loop begins now."""

    def step_end(self) -> None:  # noqa: B027
        """A real-time step's own work is done: what may wait for the loop's sleep goes now."""

    def controls(self) -> ControlSource | None:
        """The control source this transport brings back on its own link, if any."""
        return None


class Transport(Protocol):
    """A transport's options group (a field of ``EmulatorOptions``)."""

    name: ClassVar[str]
    """Its key in the stats file (its sink's counters; null when off)."""

    def make(self, context: PortContext) -> MeasurementSink | None:
        """Its sink, not yet open, or None when its flags are off (ValueError for settings it
        cannot serve)."""
        ...

"""The controller's ports: the two seams of its loop, where its samples come from and where
its controls go.

By default the samples are the Zenoh measurement frames, on the process's own grid phased on
the plant's sample instants (``controller.process``), and the controls go back as Zenoh
control frames (``zenoh_link.ZenohControls``). A transport that feeds the controller instead
(the C37.118 PDC input, raw UDP) is a ``SampleSource``: each of its samples is answered as it
arrives, and it names the ``ControlSink`` its answers go to (its own link, or Zenoh). A
transport is a module (its options group, whose ``make`` builds its source or None when its
flags are off) and its group's field in ``ControllerOptions.transports``.
"""

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar, Protocol

from bridge.wire import Frame


class SourceClosedError(ConnectionError):
    """The source's peer closed its stream (the run is over)."""


class ControlSink(ABC):
    """Where the controller's answers go."""

    @abstractmethod
    def deliver(self, seq: int, frame: Frame, u: float, alpha: float, status: int) -> None:
        """Control number ``seq``, answering the measurement ``frame``."""


class SampleSource(ABC):
    """A transport that feeds the controller: every sample answered as it arrives (lockstep
    and real time alike: the source paces the loop)."""

    label: ClassVar[str]
    """Its name in messages."""
    last_u: float = 0.0
    """The law's last output: the applied input of a sample that does not carry it."""

    @abstractmethod
    def open(self, wait_s: float, stopped: Callable[[], bool]) -> None:
        """Connect or bind (retrying up to ``wait_s`` unless ``stopped()``); ConnectionError
        when the peer never answers, ValueError for a stream the controller cannot use."""

    @abstractmethod
    def samples(self, timeout: float) -> list[Frame]:
        """The measurement frames that arrived within ``timeout`` (SourceClosedError once the
        peer closed the stream)."""

    @abstractmethod
    def close(self) -> None: ...

    @abstractmethod
    def counters(self) -> dict: ...

    @abstractmethod
    def feed(self) -> str:
        """What feeds the loop, for the start-up line (once open)."""

    def sink(self) -> ControlSink | None:
        """The sink the answers go to on the source's own link (None: Zenoh)."""
        return None


class Transport(Protocol):
    """A transport's options group (a field of ``ControllerOptions``)."""

    name: ClassVar[str]
    """Its key in the stats file (its source's counters; null when off)."""
    flag: ClassVar[str]
    """The flag that turns it on (only one source at a time)."""

    def requested(self) -> bool:
        """Its flags turn it on (ValueError for flags given only in part)."""
        ...

    def make(self) -> SampleSource | None:
        """Its source, not yet open, or None when its flags are off."""
        ...

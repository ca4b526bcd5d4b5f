"""What both processes need around their loops: stop signals, newest-frame slots, peers.

Zenoh callbacks run on Zenoh's threads: they only decode, validate and store a reference (or
queue it); they never block and never call Zenoh. The paced loop reads the newest reference.
"""

import queue
import signal
import threading
import time
from collections.abc import Callable

import zenoh

from bridge.session import SessionOptions, open_session
from bridge.stats import OutputError
from bridge.telemetry import Telemetry
from bridge.wire import FLAG_SAMPLE, Frame, FrameDecoder


class StopFlag:
    """Set by SIGINT or SIGTERM (or ``set``); the loops poll it every step."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signal_name = ""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum, _frame) -> None:
        self.signal_name = signal.Signals(signum).name
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float) -> bool:
        return self._event.wait(timeout)


class NewestFrame:
    """Subscribes a key; keeps the newest valid frame (and, optionally, queues every one)."""

    def __init__(self, session: zenoh.Session, key: str, decoder: FrameDecoder,
                 keep_all: bool = False,
                 check: Callable[[Frame], str | None] | None = None) -> None:
        self.decoder = decoder
        self.newest: Frame | None = None
        self.newest_sample: Frame | None = None
        """The newest frame flagged FLAG_SAMPLE (a controller-sample instant of the plant):
        while an emulator catches up, such a frame is the newest for microseconds only."""
        self.arrived_ns = 0
        """Local monotonic time of the newest frame's arrival."""
        self.arrived = threading.Event()
        self._fresh = threading.Event()
        """Set by each frame; cleared by a waiter (``wait_until``)."""
        self.queue: queue.Queue[Frame] | None = queue.Queue() if keep_all else None
        self._check = check
        # on Zenoh's own receive thread (not the default extra Python thread): one thread
        # hop less between the socket and the waiting loop
        self._subscriber = session.declare_subscriber(
            key, zenoh.handlers.Callback(self._on_sample, indirect=False))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        frame = self.decoder.decode(sample.payload.to_bytes(), self._check)
        if frame is None:
            return
        self.arrived_ns = time.monotonic_ns()
        self.newest = frame
        if frame.flags & FLAG_SAMPLE:
            self.newest_sample = frame
        if self.queue is not None:
            self.queue.put(frame)
        self.arrived.set()
        self._fresh.set()

    def wait_until(self, done: Callable[[], bool], until_ns: int) -> bool:
        """Block, the GIL released, until ``done()`` (a test of the newest frames) holds
        (True) or the monotonic clock reaches ``until_ns`` (False): the waiter wakes when a
        frame lands, instead of polling for it."""
        while True:
            if done():
                return True
            remaining_ns = until_ns - time.monotonic_ns()
            if remaining_ns <= 0:
                return False
            self._fresh.clear()
            if done():  # landed between the check and the clear: no lost wake-up
                return True
            self._fresh.wait(remaining_ns / 1e9)

    def clear(self) -> None:
        """Forget every frame so far (the peer restarted: none of them may be used)."""
        self.newest = None
        self.newest_sample = None
        self.arrived.clear()
        if self.queue is not None:
            while not self.queue.empty():
                self.queue.get_nowait()

    def undeclare(self) -> None:
        self._subscriber.undeclare()


class PeerWatch:
    """Follows a peer's liveliness token: ``present`` once seen, ``gone`` once it vanished;
    ``appearances`` counts its tokens (a restarted peer declares a new one), and ``on_appear``
    runs on each (on Zenoh's thread, before the new peer's data is delivered)."""

    def __init__(self, session: zenoh.Session, key: str,
                 on_appear: Callable[[], None] | None = None) -> None:
        self.present = threading.Event()
        self.gone = threading.Event()
        self.appearances = 0
        self._on_appear = on_appear
        self._subscriber = session.liveliness().declare_subscriber(key, self._on_sample,
                                                                   history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.appearances += 1
            if self._on_appear is not None:
                self._on_appear()
            self.gone.clear()
            self.present.set()
        else:
            self.gone.set()

    def undeclare(self) -> None:
        self._subscriber.undeclare()


class PeerMissingError(TimeoutError):
    """A peer did not appear (or answer) within its timeout."""


def wait_for(event: threading.Event, timeout_s: float, what: str, stop: StopFlag) -> None:
    """Wait for ``event``, printing what is awaited; PeerMissingError after ``timeout_s``."""
    step = 0.05
    waited = 0.0
    while not event.wait(step):
        waited += step
        if stop.is_set():
            raise KeyboardInterrupt
        if waited >= timeout_s:
            raise PeerMissingError(f"no {what} after {timeout_s:g} s: is the other process "
                                   f"running on the same prefix and endpoints?")


CLOSE_TIMEOUT_S = 5.0


class ProgressWriter:
    """The once-a-second recording and stats writes, cut into slices that a paced loop runs
    where it has slack: one recording entity, or the stats file, per ``write_one``.

    Written at once, on the loop's thread, they cost an overrun and a re-anchor of 6-15 steps;
    on a helper thread they held the GIL for 1-2 ms (``send_columns``), stalling the loop and
    the Zenoh callbacks behind it. A slice is 0.2-0.5 ms. An OutputError propagates."""

    def __init__(self, telemetry: Telemetry, write_stats: Callable[[], None]) -> None:
        self._telemetry = telemetry
        self._write_stats = write_stats
        self._pending: list[str | None] = []
        """Entities to send, then None: the stats file."""

    def request(self) -> None:
        """Queue a round of writes (unless one is still under way)."""
        if not self._pending:
            self._pending = [*self._telemetry.buffered(), None]

    @property
    def pending(self) -> bool:
        return bool(self._pending)

    def write_one(self) -> None:
        item = self._pending.pop(0)
        if item is None:
            self._write_stats()
        else:
            self._telemetry.flush(item)

    def write_all(self) -> None:
        while self._pending:
            self.write_one()


def guarded(role: str, options: SessionOptions, body: Callable[[zenoh.Session], None],
            finish: Callable[[], None]) -> int:
    """Open the session, run a process's ``body`` in it, then ``finish`` and close.

    ``finish`` (stats, recording) runs whatever happened, and before the session is closed:
    closing waits on Zenoh's threads, so it is given ``CLOSE_TIMEOUT_S`` in a helper thread.
    A peer that never appears is a message and exit code 3; SIGINT/SIGTERM (the StopFlag,
    or a KeyboardInterrupt raised while waiting) is a normal end; anything else propagates
    after ``finish``."""
    session = None
    try:
        session = open_session(options)
        body(session)
        return 0
    except PeerMissingError as exc:
        print(f"{role}: {exc}", flush=True)
        return 3
    except OutputError as exc:
        print(f"{role}: {exc}: stopped; what was written before is kept", flush=True)
        return 4
    except KeyboardInterrupt:
        return 0
    finally:
        try:
            finish()
        except OutputError as exc:
            print(f"{role}: {exc}: the final stats or recording are incomplete", flush=True)
        finally:
            if session is not None:
                closer = threading.Thread(target=session.close, daemon=True)
                closer.start()
                closer.join(CLOSE_TIMEOUT_S)
                if closer.is_alive():
                    print(f"{role}: the Zenoh session did not close within "
                          f"{CLOSE_TIMEOUT_S:g} s; exiting anyway", flush=True)

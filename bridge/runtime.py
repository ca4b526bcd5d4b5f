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


class BackgroundWriter:
    """Runs ``work`` on a helper thread when asked: a paced loop hands over its once-a-second
    recording and stats writes instead of stalling on them (in the loop, each cost an overrun
    and a re-anchor of 6-15 steps). Start it before SCHED_FIFO and pinning, so that it keeps
    the normal policy and every CPU. An OutputError of the work is raised at the next request.
    """

    def __init__(self, work: Callable[[], None], delay_s: float = 0.0) -> None:
        """``delay_s``: start each write this long after the request (a paced loop asks right
        after its sample instant and so keeps the write clear of the next one: measured, a
        write at the sample instant delayed that control's delivery by 0.6-1 ms)."""
        self._work = work
        self._delay_s = delay_s
        self._asked = threading.Event()
        self._closing = False
        self.error: OutputError | None = None
        self._thread = threading.Thread(target=self._run, name="background-writer",
                                        daemon=True)
        self._thread.start()

    def request(self) -> None:
        if self.error is not None:
            raise self.error
        self._asked.set()

    def _run(self) -> None:
        while True:
            self._asked.wait()
            self._asked.clear()
            if self._closing:
                return
            if self._delay_s > 0 and self._asked.wait(self._delay_s):
                return  # closed while waiting (close writes the final state itself)
            try:
                self._work()
            except OutputError as exc:
                self.error = exc
                return

    def close(self) -> None:
        """Finish the write under way (bounded) and stop."""
        self._closing = True
        self._asked.set()
        self._thread.join(CLOSE_TIMEOUT_S)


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

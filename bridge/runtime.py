"""What both processes need around their loops: the paced-process lifecycle (options, real-time
set-up, session guard, stats and recording), stop signals, newest-frame slots, peers, and the
plant's watchdog and stale-period count.

Zenoh callbacks run on Zenoh's threads: they only decode, validate and store a reference (or
queue it); they never block and never call Zenoh. The paced loop reads the newest reference.
"""

import os
import queue
import signal
import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

import zenoh

from bridge.bounded import NoAnswerError, call_bounded, exit_if_abandoned
from bridge.clock import prepare_loop, realtime_setup
from bridge.entities import legends
from bridge.floor import last_floor
from bridge.run_folder import recording_path, stats_path
from bridge.session import SessionOptions, open_session
from bridge.stats import MissCounter, OutputError, Timings, write_json
from bridge.summary import print_summary, supervised, verdict
from bridge.telemetry import Telemetry
from bridge.wire import FLAG_SAMPLE, Frame, FrameDecoder, Keys

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_GRACE_S = 30.0
"""Longest a process takes to end after its first SIGINT or SIGTERM: then it exits at once
(``StopFlag``). Beyond every bounded wait of the end path (the recording's open and close,
the session's close, ``CLOSE_TIMEOUT_S`` each) and the writes of stats and results."""


class StopFlag:
    """Set by SIGINT or SIGTERM (or ``set``); the loops poll it every step.

    The flag is set by a Python handler, which runs only in the main thread between bytecodes:
    a main thread held in native code (a Rerun or Zenoh call that never returns) would never
    see it. So the C-level handler also wakes a helper thread (``signal.set_wakeup_fd``),
    which ends the process ``STOP_GRACE_S`` after the first signal if it is still running."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signal_name = ""
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._handle)
        _arm_forced_stop()

    def _handle(self, signum, _frame) -> None:
        self.signal_name = signal.Signals(signum).name
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float) -> bool:
        return self._event.wait(timeout)


_forced_stop_armed = threading.Event()


def _arm_forced_stop() -> None:
    """Once per process: the helper thread of ``StopFlag``'s last resort."""
    if _forced_stop_armed.is_set():
        return
    _forced_stop_armed.set()
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)  # as set_wakeup_fd requires
    signal.set_wakeup_fd(write_fd)
    threading.Thread(target=_stop_by_force, args=(read_fd,), name="forced-stop",
                     daemon=True).start()


def _stop_by_force(read_fd: int) -> None:
    # the C-level handler writes the number of every signal with a Python handler
    while (signum := os.read(read_fd, 1)[0]) not in STOP_SIGNALS:
        pass
    time.sleep(STOP_GRACE_S)
    name = signal.Signals(signum).name
    print(f"still running {STOP_GRACE_S:g} s after {name} (held in native code?); "
          f"exiting now", file=sys.stderr, flush=True)
    os._exit(128 + signum)


class NewestFrame:
    """Subscribes a key; keeps the newest valid frame (and, optionally, queues every one)."""

    def __init__(self, session: zenoh.Session, key: str, decoder: FrameDecoder,
                 keep_all: bool = False,
                 check: Callable[[Frame], str | None] | None = None,
                 resolve: Callable[[Frame], Frame] | None = None) -> None:
        """``check`` rejects a frame with a reason of the caller's; ``resolve`` rewrites an
        accepted one before it is stored (the emulator: a control answering a PMU frame)."""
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
        self.superseded = 0
        """Frames replaced by a newer one before the loop took them (``take``; not counted
        with ``keep_all``, where every frame is queued)."""
        self._taken = True
        """The newest frame was taken (or there is none)."""
        self._check = check
        self._resolve = resolve
        self._lock = threading.Lock()
        # on Zenoh's own receive thread (not the default extra Python thread): one thread
        # hop less between the socket and the waiting loop
        self._subscriber = session.declare_subscriber(
            key, zenoh.handlers.Callback(self._on_sample, indirect=False))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # one critical section from decoding to storing: with two links the callbacks run on
        # two Zenoh threads, and an older frame stored after a newer one would be the newest
        with self._lock:
            frame = self.decoder.decode(sample.payload.to_bytes(), self._check)
            if frame is None:
                return
            if self._resolve is not None:
                frame = self._resolve(frame)
            self.arrived_ns = time.monotonic_ns()
            if self.queue is None and not self._taken:
                self.superseded += 1
            self.newest = frame
            self._taken = False
            if frame.flags & FLAG_SAMPLE:
                self.newest_sample = frame
            if self.queue is not None:
                self.queue.put(frame)
            self.arrived.set()  # inside: a clear() in between cannot leave it set, newest None
            self._fresh.set()

    def take(self) -> Frame | None:
        """The newest frame if the loop has not taken it yet (a fresh one), else None."""
        with self._lock:
            if self._taken:
                return None
            self._taken = True
            return self.newest

    @property
    def untaken(self) -> bool:
        """A frame is waiting to be taken (at the end: it arrived after the last step)."""
        return self.queue is None and not self._taken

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
        with self._lock:
            self.newest = None
            self.newest_sample = None
            self._taken = True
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


def wait_for(event: threading.Event, timeout_s: float, what: str, stop: StopFlag,
             unless: threading.Event | None = None) -> bool:
    """Wait for ``event``: True once it is set, False once ``unless`` is (the wait made
    moot); PeerMissingError after ``timeout_s``, KeyboardInterrupt on the stop flag."""
    step = 0.05
    waited = 0.0
    while not event.wait(step):
        if unless is not None and unless.is_set():
            return False
        waited += step
        if stop.is_set():
            raise KeyboardInterrupt
        if waited >= timeout_s:
            raise PeerMissingError(f"no {what} after {timeout_s:g} s: is the other process "
                                   f"running on the same prefix and endpoints?")
    return True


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
    closing waits on Zenoh's threads, so it is given ``CLOSE_TIMEOUT_S`` (``call_bounded``).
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
                try:
                    call_bounded(session.close, CLOSE_TIMEOUT_S)
                except NoAnswerError:
                    print(f"{role}: the Zenoh session did not close within "
                          f"{CLOSE_TIMEOUT_S:g} s; exiting anyway", flush=True)


class Watchdog:
    """Trips when no valid control came for ``periods`` controller periods of ``ts``, once the
    first one armed it; the next valid control clears it. ``trips`` counts the trips."""

    def __init__(self, periods: int, ts: float) -> None:
        self.periods = periods
        self.timeout_s = periods * ts
        self._timeout_ns = self.timeout_s * 1e9
        self._fed_ns: int | None = None
        self.tripped = False
        self.trips = 0

    def feed(self, now_ns: int) -> bool:
        """A valid control at ``now_ns`` (the first arms the watchdog); True if it clears a
        trip."""
        self._fed_ns = now_ns
        cleared, self.tripped = self.tripped, False
        return cleared

    def expired(self, now_ns: int) -> bool:
        """True at the instant it trips: armed, not tripped, and the last control too old."""
        if self._fed_ns is None or self.tripped or now_ns - self._fed_ns <= self._timeout_ns:
            return False
        self.tripped = True
        self.trips += 1
        return True


class StalePeriods:
    """Counts the controller periods (``every`` plant steps each) that brought no fresh
    control."""

    def __init__(self, every: int) -> None:
        self._every = every
        self.count = 0
        self._ends_at = every
        self._fresh = False

    def fresh(self) -> None:
        """A fresh control arrived in this period."""
        self._fresh = True

    def ended(self, k: int) -> bool:
        """At step ``k``: True when a period just ended (counted if it brought nothing)."""
        if k < self._ends_at:
            return False
        self.count += not self._fresh
        self._fresh = False
        self._ends_at += self._every
        return True


@dataclass(kw_only=True)
class ProcessOptions:
    """What both paced processes take. A field with a command-line flag is named as the flag's
    argparse dest: the command line builds the options field by field."""

    out: Path
    prefix: str
    run_id: str
    session: SessionOptions
    mode: str = "realtime"
    wait_peer: float = 20.0
    """Seconds to wait for the peer (and, in lockstep, for each answer)."""
    rt_priority: int | None = None
    cpu: int | None = None
    mlock: bool = False
    viewer: str | None = None
    """Also stream the recording to a live Rerun viewer at this gRPC URL."""


OptionsT = TypeVar("OptionsT", bound=ProcessOptions)
"""A process's own options (``PacedProcess[EmulatorOptions]``)."""


class PacedProcess(ABC, Generic[OptionsT]):
    """The lifecycle both processes share around their own session body (``_session``) and
    stats (``summary``): ``run`` opens the recording, locks memory and runs the body in the
    session guard, then ``finish``; ``_go_realtime`` takes SCHED_FIFO and pinning right before
    the loop. What the kernel refused is collected in ``warnings`` (the stats file's
    ``realtime_warnings``); the options (of type ``OptionsT``) are never changed."""

    role = ""
    """Names the process's files, messages and recording (``bridge.entities``)."""
    telemetry: Telemetry
    writer: ProgressWriter
    """Both made by ``open_outputs``."""

    def __init__(self, options: OptionsT, timing: Timings) -> None:
        self.options = options
        self.keys = Keys(options.prefix)
        self.stop = StopFlag()
        self.timing = timing
        self.deadline = MissCounter()
        self.warnings: list[str] = []
        self.started_ns = 0
        """When the paced loop began (0: not yet)."""

    @property
    def stats_path(self) -> Path:
        return stats_path(self.options.out, self.role)

    def run(self) -> int:
        """The whole run; the exit code (``guarded``; 4 if the recording cannot be opened).
        A native call left running on the way ends the process here (``exit_if_abandoned``),
        its outputs written: its exit would wait on that call."""
        try:
            self.open_outputs()
        except OutputError as exc:
            print(f"{self.role}: {exc}: stopped before the run began", flush=True)
            code = 4
        else:
            # mlockall first (it takes seconds), SCHED_FIFO and pinning just before the loop:
            # Zenoh's threads, started in between, keep the normal policy and every CPU
            self.warnings += realtime_setup(None, None, self.options.mlock)
            code = guarded(self.role, self.options.session, self._session, self.finish)
        exit_if_abandoned(code)
        return code

    def open_outputs(self) -> None:
        """The run folder, the recording (its lines named from the entity table) and the
        once-a-second writer."""
        o = self.options
        o.out.mkdir(parents=True, exist_ok=True)
        self.telemetry = Telemetry(recording_path(o.out, self.role), o.run_id, viewer=o.viewer,
                                   names=self._legends())
        self.writer = ProgressWriter(self.telemetry, self._write_progress)

    def _legends(self) -> dict[str, list[str]]:
        return legends(self.role)

    @abstractmethod
    def _session(self, session: zenoh.Session) -> None:
        """The run inside the open session: peers, the paced loop, the goodbye."""

    def _go_realtime(self) -> None:
        """Right before the paced loop: SCHED_FIFO and pinning as asked, the warnings of
        everything refused, the loop's GC and GIL preparation."""
        o = self.options
        self.warnings += realtime_setup(o.rt_priority, o.cpu, False)
        for w in self.warnings:
            print(f"{self.role}: warning: {w}", flush=True)
        prepare_loop()

    def wall_s(self, now_ns: int) -> float:
        """Wall-clock seconds since the loop began (0 before)."""
        return (now_ns - self.started_ns) / 1e9 if self.started_ns else 0.0

    @abstractmethod
    def summary(self, timing: bool = True) -> dict:
        """The stats file's content; ``timing=False`` (the in-run updates) skips percentiles."""

    def _write_progress(self) -> None:
        # counters only: percentiles of the whole run cost milliseconds, fine once at the end
        write_json(self.stats_path, self.summary(timing=False))

    def _write_results(self) -> None:
        """An optional hook: the process's own result files, after the stats (none by
        default)."""

    def finish(self) -> None:
        """Stats, results and recording: always, whatever stopped the run; then the summary,
        unless a supervisor prints the one of both processes (``bridge.summary``)."""
        summary = self.summary()
        try:
            write_json(self.stats_path, summary)
            self._write_results()
        finally:
            self.telemetry.close()
        if not supervised():
            stats = {self.role: summary}
            print_summary(stats, verdict(stats, last_floor()))

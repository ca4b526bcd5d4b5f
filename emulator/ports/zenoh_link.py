"""The emulator's Zenoh transport: the measurement stream of record, the events, and the
control frames.

Every published measurement goes out here (through its added delay), numbered; a control of
any transport answers one of those numbers, and a control answering a PMU data frame is
resolved to the number of that instant's sample. The events (start, stop, watchdog, ...) and
the liveliness tokens stay on Zenoh whatever the transports: the stop event is how a
controller fed over UDP or C37.118 knows the run ended.
"""

import queue
import time
from dataclasses import replace

import zenoh

from bridge.delay import DelayLine
from bridge.runtime import NewestFrame
from bridge.session import realtime_publisher
from bridge.wire import (
    ANSWERS_BY_STAMP,
    EVENT_STOP,
    FLAG_SAMPLE,
    Frame,
    FrameDecoder,
    Keys,
    encode_event,
    encode_meas,
)
from emulator.ports import AnsweringSource

STOP_SPACING_S = 0.02
"""The pause before each repeat of the stop event: long enough for a full send buffer to
drain."""
PUBLISHED_KEEP = 4096
"""How many recent measurements (and PMU stamps) a control may still answer."""


class Outbox:
    """The emulator's frames out, each stream numbered: measurements (through their added
    delay) and events. It remembers when each recent measurement went out: a control that
    answers none of them is foreign, and an answer's arrival gives the loop latency."""

    def __init__(self, layout: int, meas_delay: DelayLine) -> None:
        self.layout = layout
        self.meas_delay = meas_delay
        self.sent_ns: dict[int, int] = {}
        self.stamps: dict[int, int] = {}
        """The sample measurements also sent as PMU data frames: timestamp (us) -> sequence
        (a control answering a data frame: ``bridge.wire.ANSWERS_BY_STAMP``)."""
        self.meas_seq = 0
        self.event_seq = 0
        self._first_values: tuple | None = None
        self._meas: zenoh.Publisher | None = None
        self._events: zenoh.Publisher | None = None

    def connect(self, session: zenoh.Session, keys: Keys, lossless: bool) -> None:
        self._meas = realtime_publisher(session, keys.meas, lossless=lossless)
        self._events = realtime_publisher(session, keys.event, lossless=lossless)

    def check(self, frame: Frame) -> str | None:
        """The control frames' check (``FrameDecoder.decode``)."""
        return None if self._answered(frame.answers) in self.sent_ns else "unknown_answer"

    def _answered(self, answers: int) -> int:
        if answers & ANSWERS_BY_STAMP:
            return self.stamps.get(answers & ~ANSWERS_BY_STAMP, -1)
        return answers

    def resolve(self, frame: Frame) -> Frame:
        """A control answering a PMU data frame as one answering the sample measurement of
        the same instant (the accounting, the lockstep and the loop latency then treat both
        alike)."""
        if frame.answers & ANSWERS_BY_STAMP:
            return replace(frame, answers=self._answered(frame.answers))
        return frame

    def stamped(self, stamp_us: int, seq: int) -> None:
        self.stamps[stamp_us] = seq
        if len(self.stamps) > PUBLISHED_KEEP:
            self.stamps.pop(next(iter(self.stamps)))

    def measurement(self, k: int, plant_time: float, values: tuple, sample: bool) -> int:
        """Publish step ``k``'s values (or the delayed ones due); returns the sequence."""
        assert self._meas is not None, "connect() comes before the first measurement"
        if self._first_values is None:
            self._first_values = values
        self.meas_delay.push(k, values)
        values = self.meas_delay.held(k, self._first_values)
        seq = self.meas_seq
        now = time.monotonic_ns()
        # known before it is sent: the answer can arrive (on Zenoh's thread) before put()
        # returns here, and was then rejected as answering nothing (lockstep stalled on it)
        self.sent_ns[seq] = now
        self.sent_ns.pop(seq - PUBLISHED_KEEP, None)
        self._meas.put(encode_meas(seq, plant_time, now, values, self.layout,
                                   FLAG_SAMPLE if sample else 0))
        self.meas_seq += 1
        return seq

    def event(self, plant_time: float, code: int, value: float = 0.0) -> int:
        """Publish an event; returns its send time."""
        assert self._events is not None, "connect() comes before the first event"
        now = time.monotonic_ns()
        self._events.put(encode_event(self.event_seq, plant_time, now, code, value))
        self.event_seq += 1
        return now

    def stops(self, plant_time: float, repeats: int) -> None:
        """The stop event (again): on a lossy link the one frame that ends the controller's
        run is sent a few times (the controller takes the first; the rest are duplicates),
        ``STOP_SPACING_S`` apart: back to back, one full socket buffer could swallow all of
        them (a controller over UDP at 1 % loss once saw none and waited for a restart)."""
        for _ in range(repeats):
            time.sleep(STOP_SPACING_S)
            self.event(plant_time, EVENT_STOP)


class ZenohControls(AnsweringSource):
    """The control frames on ``<prefix>/ctrl``: the newest valid one for the real-time loop,
    every one in order for lockstep; each must answer a measurement of the ``Outbox`` (or a
    PMU data frame of one of its samples)."""

    def __init__(self, decoder: FrameDecoder, outbox: Outbox) -> None:
        self.decoder = decoder
        self.outbox = outbox
        self.frames: NewestFrame | None = None
        """The control frames' slot (made in the session)."""

    def listen(self, session: zenoh.Session, keys: Keys, lockstep: bool) -> None:
        self.frames = NewestFrame(session, keys.ctrl, self.decoder, keep_all=lockstep,
                                  check=self.outbox.check, resolve=self.outbox.resolve)

    def unlisten(self) -> None:
        self._slot().undeclare()

    def _slot(self) -> NewestFrame:
        assert self.frames is not None, "listen() comes before the loop"
        return self.frames

    def take(self) -> Frame | None:
        return self._slot().take()

    def wait_answer(self, seq: int, until_ns: int) -> bool:
        frames = self._slot()
        return frames.wait_until(lambda: frames.newest is not None
                                 and frames.newest.answers >= seq, until_ns)

    def next(self, timeout_s: float) -> Frame | None:
        frames = self._slot()
        assert frames.queue is not None, "lockstep subscribes with keep_all"
        try:
            return frames.queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def fates(self) -> dict:
        """Every accepted control is applied, superseded by a newer one before a step took
        it, or, at most one, still untaken when the loop ended."""
        c = self.frames
        return {"superseded": c.superseded if c else 0, "untaken": int(bool(c and c.untaken))}

"""The controller's Zenoh transport: the measurement frames it samples, on a grid phased on
the plant's sample instants, and its control frames.

The grid wakes ``SAMPLE_LEAD_S`` before the emulator publishes a sample measurement (frames
flagged ``FLAG_SAMPLE``; same host: the same monotonic clock) and then blocks until that
frame lands; it follows an emulator that publishes its samples at another phase
(``follow_phase``).
"""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from bridge.clock import PacingClock, phase_shift_ns
from bridge.runtime import NewestFrame
from bridge.session import realtime_publisher
from bridge.wire import Frame, FrameDecoder, Keys, encode_ctrl
from controller.ports import ControlSink

SAMPLE_LEAD_S = 0.0002
"""How long before the emulator publishes a sample measurement the controller wakes (then
blocks until the frame lands: it sleeps through the arrival instead of spinning into it)."""
SAMPLE_WAIT_SHARE = 0.5
"""The share of the deadline a cycle waits for its sample frame (the rest computes); then it
takes the newest frame, or, when nothing newer came, waits on for the sample up to Ts/2."""
REPHASE_TOLERANCE_S = 0.0003
"""A sample frame sent further than this off the grid (modulo Ts) re-phases the grid."""
_LEAD_NS = round(SAMPLE_LEAD_S * 1e9)
_TOLERANCE_NS = round(REPHASE_TOLERANCE_S * 1e9)


@dataclass(slots=True)
class Grid:
    """The real-time loop's grid, phased on the plant's sample instants, and what the loop
    carries from cycle to cycle."""

    clock: PacingClock
    ts_ns: int
    wait_ns: int
    """How long after the wake-up a cycle waits for its sample frame."""
    deadline_ns: float
    used_seq: int = -1
    """The measurement answered last: a cycle without a newer one is stale."""
    offset_ns: int = 0
    """The last sample frame's offset from the grid (0: on it), waiting for a second."""


class ZenohSamples(NewestFrame):
    """The measurement frames on ``<prefix>/meas``: every one in order (lockstep), or each
    period's sample frame on the grid (real time)."""

    def __init__(self, session: zenoh.Session, keys: Keys, decoder: FrameDecoder,
                 lockstep: bool) -> None:
        super().__init__(session, keys.meas, decoder, keep_all=lockstep)

    def phase_grid(self, ts: float, deadline: float, over: Callable[[], bool]) -> Grid | None:
        """The grid: wake SAMPLE_LEAD_S before the emulator publishes a sample measurement,
        then wait for that very frame. None when the run was ``over`` before a first sample
        came."""
        first = self.newest_sample
        while first is None and not over():
            time.sleep(0.0005)  # phase on a sample instant of the plant
            first = self.newest_sample
        if first is None:
            return None
        ts_ns = round(ts * 1e9)
        clock = PacingClock(ts)
        periods = (time.monotonic_ns() - first.send_ns) // ts_ns + 1
        clock.start(first.send_ns - _LEAD_NS + (periods - 1) * ts_ns)
        return Grid(clock, ts_ns, round(deadline * SAMPLE_WAIT_SHARE * 1e9), deadline * 1e9)

    def sample_of(self, grid: Grid, woke: int) -> tuple[Frame | None, bool]:
        """This period's sample frame, waited for; or, late (True), the newest frame there
        is."""
        # this period's sample frame: sent after the middle of the previous period
        since_ns = woke + _LEAD_NS - grid.ts_ns // 2

        def sampled() -> bool:
            frame = self.newest_sample
            return frame is not None and frame.send_ns >= since_ns

        if self.wait_until(sampled, woke + grid.wait_ns):
            return self.newest_sample, False
        frame = self.newest  # no sample in time: the newest there is
        if (frame is None or frame.seq <= grid.used_seq) and self.wait_until(
                sampled, woke + grid.ts_ns // 2):
            # nothing newer (a plant that publishes only its samples): answer the late
            # sample late, a counted deadline miss, rather than skip it (a skipped sample
            # shifts the identifier's history: the SISO plant diverged after about 30 s of
            # host stalls that way)
            frame = self.newest_sample
        return frame, True

    def follow_phase(self, grid: Grid, woke: int) -> bool:
        """Keep the grid on the plant's sample instants (True: it moved): an emulator that
        re-anchored after an overrun (or a restarted one) publishes them at another phase of
        the period; the grid moves later by that offset (modulo Ts), counted in
        ``rephases``, once two sample frames in a row show the same offset. One late frame
        (the emulator woke late on a busy host) moved the grid by its lateness and the next,
        on time, by the rest of the period: that sample was then answered a whole period
        late (a CPU hog on each core: 26-94 re-phases in 10 s of the SISO plant, which
        diverged)."""
        sample = self.newest_sample
        if sample is None:
            return False
        shift = phase_shift_ns(sample.send_ns, woke + _LEAD_NS, grid.ts_ns, _TOLERANCE_NS)
        confirmed = bool(shift and grid.offset_ns
                         and abs(shift - grid.offset_ns) <= _TOLERANCE_NS)
        if confirmed:
            grid.clock.shift(shift)
        grid.offset_ns = 0 if confirmed else shift
        return confirmed


class ZenohControls(ControlSink):
    """Each answer as a control frame on ``<prefix>/ctrl`` (lossless in lockstep)."""

    def __init__(self, session: zenoh.Session, keys: Keys, lossless: bool) -> None:
        self.publisher = realtime_publisher(session, keys.ctrl, lossless=lossless)

    def deliver(self, seq: int, frame: Frame, u: float, alpha: float, status: int) -> None:
        """A law without a pole shift has no alpha: 0 on the wire."""
        self.publisher.put(encode_ctrl(seq, frame.plant_time, time.monotonic_ns(), frame.seq,
                                       u, alpha if math.isfinite(alpha) else 0.0, status))

"""The controller's Zenoh control sink: each answer as a control frame on ``<prefix>/ctrl``
(lossless in lockstep, the newest wins in real time)."""

import math
import time

import zenoh

from bridge.session import realtime_publisher
from bridge.wire import Frame, Keys, encode_ctrl
from controller.ports import ControlSink


class ZenohControls(ControlSink):
    def __init__(self, session: zenoh.Session, keys: Keys, lossless: bool) -> None:
        self.publisher = realtime_publisher(session, keys.ctrl, lossless=lossless)

    def deliver(self, seq: int, frame: Frame, u: float, alpha: float, status: int) -> None:
        """A law without a pole shift has no alpha: 0 on the wire."""
        self.publisher.put(encode_ctrl(seq, frame.plant_time, time.monotonic_ns(), frame.seq,
                                       u, alpha if math.isfinite(alpha) else 0.0, status))

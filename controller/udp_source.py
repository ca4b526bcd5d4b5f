"""The controller's raw UDP I/O (``--udp-layout``): each measurement datagram is a sample,
its control goes back as a datagram (``bridge.udp_link``), in the GTNET-SKT style.

The measurement datagram must carry ``y`` (the add-on's input); ``y_ref`` (0 without it),
``u_applied`` (without it, the law's own last output), ``sample`` (the counter the control
echoes, so the plant knows what it answers; without it, the datagrams' count) and ``time``
(plant seconds, for the recording; without it, the sample times Ts) when the layout has them;
any other value is skipped.
"""

import queue
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from bridge.udp_layout import load_layout
from bridge.udp_link import PLANT_SIGNALS, Received, UdpLink, UdpOptions
from bridge.wire import KIND_MEAS, LAYOUT_TWO_AREA, SAMPLE_TIME_S, Frame
from controller.ports import ControlSink, SampleSource


@dataclass(kw_only=True)
class ControllerUdpOptions(UdpOptions):
    name: ClassVar[str] = "udp"
    flag: ClassVar[str] = "--udp-layout"

    def make(self) -> "UdpSource | None":
        if not self.requested():
            return None
        assert self.udp_layout and self.udp_listen and self.udp_send, "requested()"
        return UdpSource(self.udp_layout, self.udp_listen, self.udp_send)


class UdpSource(SampleSource, ControlSink):
    """Samples from measurement datagrams; controls back to the plant."""

    label: ClassVar[str] = "UDP"

    def __init__(self, layout_file: Path, listen: str, send_to: str) -> None:
        layout = load_layout(layout_file, None, PLANT_SIGNALS,
                             required_to_controller=("y",), required_to_plant=("u",))
        self.link = UdpLink(layout.to_controller, layout.to_plant, listen, send_to,
                            keep_all=True)
        self._count = 0

    def open(self, wait_s: float, stopped: Callable[[], bool]) -> None:
        """Bind (the plant's first datagram is then the first sample)."""
        self.link.start()

    def feed(self) -> str:
        return f"UDP datagrams on {self.link.listen}, controls to {self.link.send_to}"

    def sink(self) -> ControlSink:
        return self

    def samples(self, timeout: float) -> list[Frame]:
        """The measurement frames of the datagrams that arrived within ``timeout``."""
        try:
            got = [self.link.queue.get(timeout=timeout)]
        except queue.Empty:
            return []
        while True:
            try:
                got.append(self.link.queue.get_nowait())
            except queue.Empty:
                return [self._frame(r) for r in got]

    def _frame(self, received: Received) -> Frame:
        v = received.values
        seq = int(v["sample"]) if "sample" in v else self._count
        self._count += 1
        return Frame(KIND_MEAS, seq, float(v.get("time", seq * SAMPLE_TIME_S)),
                     received.arrived_ns,
                     values=(v["y"], v.get("y_ref", 0.0), v.get("u_applied", self.last_u)),
                     layout=LAYOUT_TWO_AREA)

    def deliver(self, seq: int, frame: Frame, u: float, alpha: float, status: int) -> None:
        """The control answering ``frame``, as a datagram (the layout carries ``u`` and the
        sample it answers)."""
        self.link.send({"sample": frame.seq, "u": u})

    def close(self) -> None:
        self.link.close()

    def counters(self) -> dict:
        return self.link.counters()

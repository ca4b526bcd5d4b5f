"""The emulator's raw UDP transport (``--udp-layout``, ``bridge.udp_link``): each controller
sample's measurements out as a datagram, the add-on input back as one, in real time only.

It is the control source too: the newest control datagram not taken yet is a control frame
answering the measurement of its sample. A UDP peer has no liveliness token: the plant runs,
holding 0 till it speaks, unless ``udp_await_controller``.
"""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bridge.endpoints import exposure, parse_endpoint
from bridge.udp_layout import load_layout
from bridge.udp_link import CONTROLLER_SIGNALS, PLANT_SIGNALS, UdpLink, UdpOptions
from bridge.wire import KIND_CTRL, LAYOUT_TWO_AREA, VALUE_LIMIT, Frame
from emulator.ports import ControlSource, MeasurementSink, PortContext
from emulator.ports.zenoh_link import PUBLISHED_KEEP


@dataclass(kw_only=True)
class EmulatorUdpOptions(UdpOptions):
    name: ClassVar[str] = "udp"
    udp_await_controller: bool = False
    """With UDP I/O, still wait for an upfc-hil controller's token before the loop starts
    (``run`` sets it: its controller listens only after its warm-up)."""

    def make(self, context: PortContext) -> "UdpPort | None":
        """The raw UDP link, not yet bound (ValueError for a bad layout, a missing address,
        or lockstep: UDP has no answer to wait for)."""
        if not self.requested():
            return None
        if context.mode != "realtime":
            raise ValueError("UDP I/O runs in real time: a lost datagram is a held input, "
                             "not a lockstep to wait on")
        if context.layout != LAYOUT_TWO_AREA:
            raise ValueError("UDP I/O serves the two-area plant (whose step is shorter than a "
                             "sample: it applies each input as it comes, never waits)")
        assert self.udp_layout and self.udp_listen and self.udp_send, "requested()"
        names = context.plant.measurement_names
        layout = load_layout(self.udp_layout, (*CONTROLLER_SIGNALS, *names), PLANT_SIGNALS,
                             required_to_controller=())
        link = UdpLink(layout.to_plant, layout.to_controller, self.udp_listen, self.udp_send)
        return UdpPort(link, context, self)


class UdpPort(MeasurementSink, ControlSource):
    """Both ways on one socket: measurement datagrams out, control datagrams in."""

    def __init__(self, link: UdpLink, context: PortContext,
                 options: EmulatorUdpOptions) -> None:
        self.link = link
        self.context = context
        self.layout_file = options.udp_layout
        self.awaits_controller = options.udp_await_controller
        self.samples: dict[int, int] = {}
        """Sample counter -> measurement sequence, of the measurements sent."""
        self.latest = -1
        """The newest measurement of record (answered by a layout without the counter)."""
        self.controls_taken = 0

    def open(self) -> None:
        self.link.start()
        print(f"emulator: UDP I/O ({self.layout_file}): measurements to "
              f"{self.link.send_to}, the add-on input on {self.link.listen}"
              + exposure(parse_endpoint(self.link.listen, "udp")[0], "raw UDP"), flush=True)

    def close(self) -> None:
        self.link.close()

    def counters(self) -> dict:
        return self.link.counters()

    def controls(self) -> ControlSource:
        return self

    def publish(self, k: int, seq: int, sample: bool, values: tuple,
                measured: np.ndarray) -> None:
        """The sample's datagram, by the layout's names (it takes those it lists)."""
        self.latest = seq
        if not sample:
            return
        plant = self.context.plant
        counter = k // self.context.every
        self.samples[counter] = seq
        self.samples.pop(counter - PUBLISHED_KEEP, None)
        named = dict(zip(plant.measurement_names, measured.tolist(), strict=True))
        named.update(sample=counter, time=plant.time, y=values[0], y_ref=values[1],
                     u_applied=values[2])
        self.link.send(named)

    def take(self) -> Frame | None:
        """The newest control datagram not taken yet, as a control frame answering the
        measurement of its sample (or the latest one, for a layout without the counter)."""
        got = self.link.take()
        if got is None:
            return None
        sample = got.values.get("sample")
        answers = self.samples.get(int(sample), -1) if sample is not None else self.latest
        u = got.values["u"]
        if answers < 0 or abs(u) > VALUE_LIMIT:  # as the Zenoh frames' checks count them
            self.link.rejected["unknown_answer" if answers < 0 else "range"] += 1
            return None
        self.controls_taken += 1
        return Frame(KIND_CTRL, self.controls_taken, self.context.plant.time, got.arrived_ns,
                     answers=answers, u=u)

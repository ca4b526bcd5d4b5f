"""The emulator's C37.118 transport (``--pmu``): each controller sample's phasors as a data
frame of the PMU server (``emulator.pmu``), from the server's own thread: the Kundur plant's
stations, or a case's (a station per bus of the declared signal and at the UPFC).

A PDC-fed controller answers a data frame by its timestamp over Zenoh: each sample's stamp
is booked against its measurement's sequence (``PortContext.stamps``), so the control
source resolves the answer to that measurement.
"""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from bridge.endpoints import exposure
from bridge.wire import LAYOUT_CASE, LAYOUT_TWO_AREA, SAMPLE_TIME_S
from emulator import dynamics as dyn
from emulator.case_plant import CasePlant
from emulator.pmu import Channels, PmuServer, Sample, case_channels, channels
from emulator.ports import MeasurementSink, PortContext
from emulator.two_area import TwoAreaPlant


@dataclass(kw_only=True)
class PmuOptions:
    """The PMU's flags (each field named as its flag)."""

    name: ClassVar[str] = "pmu"
    pmu: str | None = None
    """Serve the plant's phasors over IEEE C37.118.2 at this tcp/HOST:PORT (emulator.pmu)."""
    pmu_rate: int = 50
    pmu_idcode: int = 1
    pmu_epoch: float | None = None
    """Unix seconds of plant time 0 in the PMU's timestamps (None: the loop's UTC start)."""

    def make(self, context: PortContext) -> "PmuPort | None":
        """The PMU, not yet listening (ValueError for a bad address, rate or IDCODE, or a
        plant without buses)."""
        if self.pmu is None:
            return None
        if context.layout not in (LAYOUT_TWO_AREA, LAYOUT_CASE):
            raise ValueError("--pmu serves a plant's phasors: the SISO plant has no buses")
        plant = context.plant
        if abs(context.every * plant.dt - SAMPLE_TIME_S) > 1e-9:
            raise ValueError(f"--pmu frames the controller's samples: --dt {plant.dt:g} must "
                             f"divide {SAMPLE_TIME_S:g} s")
        if self.pmu_epoch is not None and \
                not 0 <= self.pmu_epoch < 2**32 - context.duration - 1:
            raise ValueError(f"--pmu-epoch must be Unix seconds that SOC (32 bits) can hold "
                             f"to the end of the run, got {self.pmu_epoch:g}")
        if isinstance(plant, TwoAreaPlant):
            chans, system, read = _two_area(plant, self)
        else:
            assert isinstance(plant, CasePlant), "the case layout's plant"
            chans, system, read = _case(plant, self)
        header = (f"upfc-hil emulator PMU: {system}, scenario "
                  f"{context.scenario}, run {context.run_id}. Positive-sequence phasors of "
                  f"the network solution, RMS line-to-neutral V and A; FREQ/ROCOF from the bus "
                  f"angle over 20 ms. Time is plant time from an epoch, not UTC-synchronised "
                  f"(STAT bit 13 set).")
        server = PmuServer(self.pmu, chans, realtime=context.mode == "realtime",
                           epoch_us=None if self.pmu_epoch is None
                           else round(self.pmu_epoch * 1e6), header=header)
        return PmuPort(server, read, context, self)


Readings = Callable[[np.ndarray], tuple[np.ndarray, Any, float, float]]
"""A plant's values for a PMU sample, from its measurement: (its voltages, what the UPFC
line's current is worked out of, the power analog in pu, m_se), as ``emulator.pmu.Sample``
has them."""


def _two_area(plant: TwoAreaPlant, options: PmuOptions) -> tuple[Channels, str, Readings]:
    """The Kundur plant's stream, its name in the header, its readings."""
    def read(measured: np.ndarray) -> tuple[np.ndarray, Any, float, float]:
        return (plant.v_bus.copy(), plant.tie_in_force, float(measured[dyn.A_P78]),
                float(measured[dyn.A_MSE]))

    chans = channels(plant.network, options.pmu_idcode, options.pmu_rate, plant.has_upfc)
    return chans, "Kundur two-area system", read


def _case(plant: CasePlant, options: PmuOptions) -> tuple[Channels, str, Readings]:
    """A case's stream (``emulator.pmu.case_channels``), its name in the header, its
    readings (without a UPFC no block carries the line's values: NaN)."""
    grid = plant.grid
    m_se = plant.measurement_names.index("m_se") if grid.has_upfc else -1

    def read(measured: np.ndarray) -> tuple[np.ndarray, Any, float, float]:
        if not grid.has_upfc:
            return plant.port_voltages().copy(), 0j, math.nan, math.nan
        line = plant.line_power()
        return plant.port_voltages().copy(), line, line.real, float(measured[m_se])

    chans = case_channels(plant, options.pmu_idcode, options.pmu_rate)
    upfc = f"UPFC on {grid.upfc_branch}, " if grid.has_upfc else ""
    return chans, f"case {plant.case.name} ({upfc}signal {plant.signal.text})", read


class PmuPort(MeasurementSink):
    """The paced loop's side of the PMU server."""

    def __init__(self, server: PmuServer, read: Readings, context: PortContext,
                 options: PmuOptions) -> None:
        self.server = server
        self.read = read
        self.plant = context.plant
        self.context = context
        self.options = options
        self.pending: Sample | None = None
        """The sample measured in this real-time step, for the server at its end."""
        self._started = False

    def open(self) -> None:
        self.server.start()
        print(f"emulator: PMU (IEEE C37.118.2) on {self.server.address}, "
              f"{self.options.pmu_rate} frames/s, IDCODE {self.options.pmu_idcode}"
              + exposure(self.server.host, "C37.118"), flush=True)

    def close(self) -> None:
        self.server.close()

    def counters(self) -> dict:
        return self.server.counters()

    def started(self) -> None:
        self._started = True
        self.server.anchor(time.time_ns() // 1000)

    def publish(self, k: int, seq: int, sample: bool, values: tuple,
                measured: np.ndarray) -> None:
        """A sample's values for the server's thread (known by their stamp before they leave:
        the answer may come first). Lockstep hands them over at once; real time at the end
        of the step (``step_end``), so that the server's encoding and sending fall in the
        loop's sleep and not in the rest of its step (GIL)."""
        if not sample:
            return
        plant = self.plant
        t = plant.time
        self.context.stamps.stamped(self.server.stamp_us(t), seq)
        lag = self.context.wall_s(time.monotonic_ns()) - t if self._started else math.nan
        self.pending = Sample(round(t * 1e6), lag, *self.read(measured), values[2])
        if self.context.mode == "lockstep":
            self.step_end()

    def step_end(self) -> None:
        if self.pending is not None:
            self.server.offer(self.pending)
            self.pending = None

"""The controller's PDC input (``--pdc``): samples from an IEEE C37.118.2 PMU's data frames.

It connects over TCP (retrying until the PMU listens, up to the peer wait), asks for CFG-2,
finds the chosen signal among the channels and turns the stream on; each data frame is then
one sample. The signal is a channel (an analog such as P78 or a case's P, a phasor's
magnitude, STATION/FREQ) or a declared signal read from the stations (``locate``):
``angle:A-B`` the voltage angle of station BUSA less BUSB's (rad, wrapped to (-pi, pi]),
``f:A`` station BUSA's FREQ and ``f:A-B`` the difference of two, in pu of the nominal
frequency (Hz / 60). The add-on's input is the signal's change since the first data frame,
scaled (``--pdc-scale``: P78 in MW x 0.01, pu on 100 MVA, the default; an angle or a frequency
in pu wants 1), the operating point removed as the emulator's own inputs remove it; the
applied add-on input comes from its channel when the stream has one.

A sample becomes a measurement ``Frame`` whose sequence is ``ANSWERS_BY_STAMP`` | the data
frame's timestamp: the control answers that frame by its time (``bridge.wire``), and the
emulator accounts it against its own sample of that instant. Frames that cannot be taken
(bad CRC or sync, another IDCODE, a size the configuration does not make, a non-finite
value) are counted by reason and skipped.
"""

import cmath
import contextlib
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar

from bridge.c37118 import (
    CMD_CFG2,
    CMD_OFF,
    CMD_ON,
    TYPE_CFG2,
    TYPE_DATA,
    C37FrameError,
    Config,
    DataParser,
    Measured,
    StreamSplitter,
    encode_command,
    parse_config,
)
from bridge.endpoints import parse_endpoint
from bridge.wire import ANSWERS_BY_STAMP, KIND_MEAS, LAYOUT_TWO_AREA, SAMPLE_TIME_S, Frame
from controller.ports import SampleSource, SourceClosedError

CONFIG_WAIT_S = 5.0
"""How long the PMU may take to answer the CFG-2 request."""
REJECT_REASONS = ("sync", "size", "type", "crc", "idcode", "nonfinite", "before_config",
                  "config")


class PdcClosedError(SourceClosedError):
    """The PMU closed the stream."""


@dataclass(kw_only=True)
class PdcOptions:
    """The PDC input's flags (each field named as its flag)."""

    name: ClassVar[str] = "pdc"
    flag: ClassVar[str] = "--pdc"
    pdc: str | None = None
    """Sample on an IEEE C37.118.2 stream at this tcp/HOST:PORT."""
    pdc_signal: str = "P78"
    pdc_scale: float = 0.01
    pdc_applied: str | None = "UADD"
    pdc_idcode: int = 1

    def requested(self) -> bool:
        return self.pdc is not None

    def make(self) -> "PdcInput | None":
        if self.pdc is None:
            return None
        return PdcInput(self.pdc, self.pdc_signal, self.pdc_scale, self.pdc_applied,
                        self.pdc_idcode)


Reader = Callable[[tuple[Measured, ...]], float]
"""One channel's value out of a data frame's blocks."""


def _freq(i: int, blocks: tuple[Measured, ...]) -> float:
    return blocks[i].freq_hz


def _rocof(i: int, blocks: tuple[Measured, ...]) -> float:
    return blocks[i].rocof_hz_s


def _analog(i: int, j: int, blocks: tuple[Measured, ...]) -> float:
    return blocks[i].analogs[j]


def _magnitude(i: int, j: int, blocks: tuple[Measured, ...]) -> float:
    return abs(blocks[i].phasors[j])


def _phase(i: int, j: int, blocks: tuple[Measured, ...]) -> float:
    return cmath.phase(blocks[i].phasors[j])


def _freq_pu(i: int, nominal_hz: float, blocks: tuple[Measured, ...]) -> float:
    return blocks[i].freq_hz / nominal_hz


def _difference(a: Reader, b: Reader, blocks: tuple[Measured, ...]) -> float:
    return a(blocks) - b(blocks)


def _angle_difference(a: Reader, b: Reader, blocks: tuple[Measured, ...]) -> float:
    """a - b wrapped to (-pi, pi], as the emulator's ``angle:A-B`` signal."""
    return math.pi - (math.pi - (a(blocks) - b(blocks))) % (2 * math.pi)


BUS_SIGNALS = ("angle", "f", "p")
"""The declared signals' kinds (``emulator.signals``) a name may take as ``KIND:...``."""


def _channels(config: Config) -> list[str]:
    """Every name ``locate`` takes as a channel, for its errors."""
    return [n for b in config.blocks for n in (*b.channel_names(), f"{b.station}/FREQ",
                                                f"{b.station}/ROCOF")]


def _station(config: Config, bus: str, name: str) -> int:
    """The block of the station at ``bus`` (its name is, or ends in, ``BUSn``)."""
    for i, block in enumerate(config.blocks):
        if block.station.split()[-1:] == [f"BUS{bus}"]:
            return i
    raise KeyError(f"no station BUS{bus} for {name!r} in the stream (stations "
                   f"{[b.station for b in config.blocks]}); it has {_channels(config)}")


def _bus_reader(config: Config, kind: str, bus: str, name: str) -> Reader:
    """Station ``BUSbus``'s voltage angle (its phasor V<bus>) or frequency (pu)."""
    i = _station(config, bus, name)
    block = config.blocks[i]
    if kind == "f":
        return partial(_freq_pu, i, block.nominal_hz)
    names = [p.name for p in block.phasors]
    if f"V{bus}" not in names:
        raise KeyError(f"station {block.station} has no voltage V{bus} for {name!r}; the "
                       f"stream has {_channels(config)}")
    return partial(_phase, i, names.index(f"V{bus}"))


def _declared(config: Config, name: str) -> Reader:
    """A declared signal's reader: ``angle:A-B`` (rad, wrapped), ``f:A`` or ``f:A-B`` (pu of
    the nominal frequency), buses by number (the stations' BUSn)."""
    kind, _, rest = name.partition(":")
    if kind == "p":
        raise KeyError(f"{name!r}: a C37.118 stream carries a branch's power only as its UPFC "
                       f"line's analog (P on a case's stream, P78 on the Kundur plant's): "
                       f"name that; the stream has {_channels(config)}")
    buses = rest.split("-")
    counted = len(buses) == 2 or (kind == "f" and len(buses) == 1)
    if not (counted and all(b.isdigit() for b in buses)):
        raise KeyError(f"{name!r}: give angle:A-B, f:A or f:A-B, buses by number; the stream "
                       f"has {_channels(config)}")
    first, *other = (_bus_reader(config, kind, bus, name) for bus in buses)
    if not other:
        return first
    return partial(_angle_difference if kind == "angle" else _difference, first, other[0])


def locate(config: Config, name: str) -> Reader:
    """The reader of channel ``name``: an analog, a phasor (its magnitude), STATION/FREQ,
    STATION/ROCOF, or a declared signal (``_declared``: angle:A-B, f:A, f:A-B). KeyError
    naming the channels there are."""
    kind, declared, _ = name.partition(":")
    if declared and kind in BUS_SIGNALS:
        return _declared(config, name)
    station, _, quantity = name.rpartition("/")
    for i, block in enumerate(config.blocks):
        if station == block.station and quantity in ("FREQ", "ROCOF"):
            return partial(_freq if quantity == "FREQ" else _rocof, i)
        if not station:
            if name in block.analogs:
                return partial(_analog, i, block.analogs.index(name))
            names = [p.name for p in block.phasors]
            if name in names:
                return partial(_magnitude, i, names.index(name))
    raise KeyError(f"no channel {name!r} in the stream; it has {_channels(config)}, and "
                   f"angle:A-B, f:A, f:A-B of its BUSn stations")


@dataclass
class PdcInput(SampleSource):
    """One C37.118 stream read on the caller's thread (``samples`` blocks up to a timeout);
    its answers go over Zenoh."""

    label: ClassVar[str] = "PDC"

    address: str
    signal: str = "P78"
    scale: float = 0.01
    applied: str | None = "UADD"
    idcode: int = 1
    config: Config | None = None
    counts: dict = field(default_factory=lambda: {
        "data_frames": 0, "other_frames": 0, "rejected": dict.fromkeys(REJECT_REASONS, 0)})
    last_u: float = 0.0
    """The law's last output: the applied input of a stream without its channel."""
    first_stamp_us: int | None = None
    _sock: socket.socket | None = None
    _splitter: StreamSplitter = field(default_factory=StreamSplitter)
    _parser: DataParser | None = None
    _value: Reader | None = None
    _applied: Reader | None = None
    _first_value: float | None = None

    def open(self, wait_s: float, stopped: Callable[[], bool]) -> None:
        """Connect (retrying up to ``wait_s``), take CFG-2, turn the stream on."""
        host, port = parse_endpoint(self.address, "tcp")
        if not 1 <= self.idcode <= 65535:
            raise ValueError(f"--pdc-idcode must be 1..65535, got {self.idcode}")
        until = time.monotonic() + wait_s
        while True:
            try:
                self._sock = socket.create_connection((host, port), timeout=1.0)
                break
            except OSError as exc:
                if time.monotonic() >= until or stopped():
                    raise ConnectionError(f"no PMU answers at {self.address}: "
                                          f"{exc.strerror or exc}") from exc
                time.sleep(0.1)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._send(CMD_CFG2)
        until = time.monotonic() + CONFIG_WAIT_S
        while self.config is None:
            if time.monotonic() >= until:
                raise ConnectionError(f"the PMU at {self.address} sent no CFG-2 within "
                                      f"{CONFIG_WAIT_S:g} s (IDCODE {self.idcode}?)")
            self._read(0.2)
        if self.config.rate != round(1.0 / SAMPLE_TIME_S):
            raise ValueError(f"the PMU at {self.address} sends {self.config.rate} frames/s; "
                             f"the controller samples at {SAMPLE_TIME_S * 1e3:g} ms: it needs "
                             f"{round(1.0 / SAMPLE_TIME_S)} (--pmu-rate)")
        try:
            self._value = locate(self.config, self.signal)
        except KeyError as exc:
            raise ValueError(f"--pdc-signal: {exc.args[0]}") from None
        self._applied = None
        if self.applied:
            try:
                self._applied = locate(self.config, self.applied)
            except KeyError:
                self._applied = None  # the law's own last output instead
        self._send(CMD_ON)

    def _send(self, cmd: int) -> None:
        assert self._sock is not None, "connected"
        self._sock.sendall(encode_command(self.idcode, cmd))

    def _read(self, timeout: float) -> list:
        """Whatever whole frames arrive within ``timeout`` (data frames parsed)."""
        assert self._sock is not None, "connected"
        self._sock.settimeout(timeout)
        try:
            data = self._sock.recv(65536)
        except TimeoutError:
            return []
        except OSError as exc:
            raise PdcClosedError(f"the PMU stream broke: {exc}") from exc
        if not data:
            raise PdcClosedError("the PMU closed the stream")
        self._splitter.feed(data)
        out = []
        for item in self._splitter.frames():
            if isinstance(item, C37FrameError):
                self.counts["rejected"][item.reason] += 1
            elif item.idcode != self.idcode:
                self.counts["rejected"]["idcode"] += 1
            elif item.ftype == TYPE_CFG2 and self.config is None:
                try:
                    self.config = parse_config(item)
                    self._parser = DataParser(self.config)
                except C37FrameError:
                    self.counts["rejected"]["config"] += 1
            elif item.ftype != TYPE_DATA:
                self.counts["other_frames"] += 1
            elif self._parser is None:
                self.counts["rejected"]["before_config"] += 1
            else:
                try:
                    blocks = self._parser.parse(item)
                    out.append((item.stamp_us(self._parser.config.time_base), blocks))
                except C37FrameError as exc:
                    self.counts["rejected"][exc.reason] += 1
        return out

    def samples(self, timeout: float) -> list[Frame]:
        """The measurement frames of the data frames that arrived within ``timeout``."""
        received = self._read(timeout)
        arrived = time.monotonic_ns()
        frames = []
        for stamp_us, blocks in received:
            frame = self._frame(stamp_us, blocks, arrived)
            if frame is not None:
                frames.append(frame)
        return frames

    def _frame(self, stamp_us: int, blocks: tuple[Measured, ...], arrived: int) -> Frame | None:
        assert self._value is not None, "open() located the signal"
        value = float(self._value(blocks))
        applied = self.last_u if self._applied is None else float(self._applied(blocks))
        if not (math.isfinite(value) and math.isfinite(applied)):
            self.counts["rejected"]["nonfinite"] += 1
            return None
        if self._first_value is None:
            self._first_value, self.first_stamp_us = value, stamp_us
        self.counts["data_frames"] += 1
        return Frame(KIND_MEAS, ANSWERS_BY_STAMP | stamp_us,
                     (stamp_us - (self.first_stamp_us or 0)) / 1e6, arrived,
                     values=((value - self._first_value) * self.scale, 0.0, applied),
                     layout=LAYOUT_TWO_AREA)

    def feed(self) -> str:
        assert self.config is not None, "open() waits for the configuration"
        return (f"the C37.118 stream at {self.address} (IDCODE {self.idcode}, "
                f"{self.config.rate} frames/s, signal {self.signal})")

    def close(self) -> None:
        if self._sock is None:
            return
        with contextlib.suppress(OSError):
            self._send(CMD_OFF)
        self._sock.close()
        self._sock = None

    def counters(self) -> dict:
        c = self.config
        return {"address": self.address, "signal": self.signal, "scale": self.scale,
                "applied": self.applied if self._applied is not None else "own output",
                "idcode": self.idcode, "rate": None if c is None else c.rate,
                "stations": None if c is None else [b.station for b in c.blocks],
                "first_stamp_us": self.first_stamp_us, **self.counts,
                "rejected": dict(self.counts["rejected"]),
                "rejected_total": sum(self.counts["rejected"].values())}

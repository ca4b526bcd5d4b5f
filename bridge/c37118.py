"""IEEE C37.118.2-2011 synchrophasor frames: the codec of the emulator's PMU server and of the
controller's PDC input.

Hand-written on ``struct``: no maintained Python package implements the standard correctly
(``synchrophasor`` 1.0.0a0 fails on Python >= 3.10 and decodes float FREQ wrongly), and a
frame is a handful of fixed big-endian layouts. The CRC is the standard's CRC-CCITT
(polynomial 0x1021, initial 0xFFFF, no reflection, no final XOR), which is exactly the
standard library's ``binascii.crc_hqx(data, 0xFFFF)``.

Every frame: ``SYNC (0xAA, type << 4 | version) | FRAMESIZE | IDCODE | SOC | FRACSEC | ... |
CHK``, FRACSEC's top byte the time-quality flags, its low 24 bits the fraction of the second
in 1/TIME_BASE. The encoder writes what this project sends (float phasors in polar form,
float FREQ/DFREQ and analogs, version 2); the parser reads any format a bench sends (integer
or float, rectangular or polar; CFG-1, CFG-2 and CFG-3; version 1 or 2).
"""

import binascii
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass

SYNC_BYTE = 0xAA
VERSION = 2
"""C37.118.2-2011 (1 is C37.118-2005; commands of either are understood)."""
TYPE_DATA, TYPE_HEADER, TYPE_CFG1, TYPE_CFG2, TYPE_COMMAND, TYPE_CFG3 = 0, 1, 2, 3, 4, 5
TYPE_NAMES = {TYPE_DATA: "data", TYPE_HEADER: "header", TYPE_CFG1: "cfg1", TYPE_CFG2: "cfg2",
              TYPE_COMMAND: "command", TYPE_CFG3: "cfg3"}
CMD_OFF, CMD_ON, CMD_HEADER, CMD_CFG1, CMD_CFG2, CMD_CFG3, CMD_EXTENDED = 1, 2, 3, 4, 5, 6, 8
COMMAND_NAMES = {CMD_OFF: "off", CMD_ON: "on", CMD_HEADER: "header", CMD_CFG1: "cfg1",
                 CMD_CFG2: "cfg2", CMD_CFG3: "cfg3", CMD_EXTENDED: "extended"}
TIME_BASE = 1_000_000
"""Fractions of a second in microseconds."""
PREFIX = struct.Struct(">BBHHII")
"""SYNC (two bytes), FRAMESIZE, IDCODE, SOC, FRACSEC."""
CHK = struct.Struct(">H")
MIN_FRAME = PREFIX.size + CHK.size
MAX_FRAME = 65535

FORMAT_POLAR, FORMAT_PHASOR_FLOAT, FORMAT_ANALOG_FLOAT, FORMAT_FREQ_FLOAT = 1, 2, 4, 8
FLOAT_POLAR = FORMAT_POLAR | FORMAT_PHASOR_FLOAT | FORMAT_ANALOG_FLOAT | FORMAT_FREQ_FLOAT
"""The FORMAT word of every block this project sends."""
PHASOR_VOLTAGE, PHASOR_CURRENT = 0, 1
NAME_BYTES = 16
"""CFG-1/CFG-2 names: 16 bytes, ASCII, space padded."""


def crc_ccitt(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def fracsec_word(fraction: int, time_quality: int) -> int:
    """FRACSEC: the time-quality byte over the 24-bit fraction."""
    return (time_quality & 0xFF) << 24 | (fraction & 0xFFFFFF)


def stamp_parts(stamp_us: int) -> tuple[int, int]:
    """(SOC, fraction) of a timestamp in microseconds since 1970 (TIME_BASE 1e6)."""
    return stamp_us // TIME_BASE, stamp_us % TIME_BASE


def frame(ftype: int, idcode: int, soc: int, fracsec: int, body: bytes,
          version: int = VERSION) -> bytes:
    """A whole frame: prefix, ``body`` and the CRC over both."""
    size = MIN_FRAME + len(body)
    if size > MAX_FRAME:
        raise ValueError(f"a C37.118 frame holds at most {MAX_FRAME} bytes, this one {size}")
    head = PREFIX.pack(SYNC_BYTE, ftype << 4 | version, size, idcode, soc, fracsec)
    data = head + body
    return data + CHK.pack(crc_ccitt(data))


# --- configuration --------------------------------------------------------------------------
@dataclass(frozen=True)
class Phasor:
    name: str
    kind: int
    """PHASOR_VOLTAGE or PHASOR_CURRENT."""
    unit: int = 0
    """PHUNIT's 24-bit scale (1e-5 V or A per bit of an integer phasor; unused for floats)."""
    factor: float | None = None
    """CFG-3's PHSCALE factor (V or A per bit), which takes the place of ``unit``."""

    @property
    def per_bit(self) -> float:
        """Volts or amps per bit of an integer phasor."""
        return self.unit * 1e-5 if self.factor is None else self.factor


@dataclass(frozen=True)
class Block:
    """One PMU's data block: its station, channels and formats (as CFG-2 lists them)."""

    station: str
    idcode: int
    phasors: tuple[Phasor, ...]
    analogs: tuple[str, ...]
    digitals: int = 0
    """Digital status words (16 channel names each)."""
    digital_names: tuple[str, ...] = ()
    fmt: int = FLOAT_POLAR
    nominal_hz: float = 60.0
    cfgcnt: int = 0
    analog_units: tuple[int, ...] = ()
    """ANUNIT words (parsed; sent as 0: float analogs in engineering units)."""

    def channel_names(self) -> tuple[str, ...]:
        return (*(p.name for p in self.phasors), *self.analogs, *self.digital_names)


@dataclass(frozen=True)
class Config:
    """A data stream's configuration (CFG-1, CFG-2 or CFG-3)."""

    idcode: int
    blocks: tuple[Block, ...]
    rate: int
    """DATA_RATE: frames per second when positive, seconds per frame when negative."""
    time_base: int = TIME_BASE

    def block_named(self, station: str) -> Block:
        for block in self.blocks:
            if block.station == station:
                return block
        raise KeyError(station)


def _name16(name: str) -> bytes:
    raw = name.encode("ascii")
    if len(raw) > NAME_BYTES:
        raise ValueError(f"a CFG-2 name holds {NAME_BYTES} characters: {name!r}")
    return raw.ljust(NAME_BYTES)


def _fnom(block: Block) -> int:
    return 1 if block.nominal_hz == 50.0 else 0


def encode_config(config: Config, soc: int, fracsec: int, ftype: int = TYPE_CFG2) -> bytes:
    """CFG-1 (what the PMU can send) or CFG-2 (what it sends): the same here."""
    parts = [struct.pack(">IH", config.time_base, len(config.blocks))]
    for b in config.blocks:
        parts.append(_name16(b.station) + struct.pack(">HHHHH", b.idcode, b.fmt,
                                                       len(b.phasors), len(b.analogs),
                                                       b.digitals))
        parts.extend(_name16(n) for n in b.channel_names())
        parts.extend(struct.pack(">I", p.kind << 24 | (p.unit & 0xFFFFFF)) for p in b.phasors)
        parts.append(b"\0\0\0\0" * len(b.analogs))  # ANUNIT: type 0, scale 0 (floats)
        parts.append(b"\0\0\xff\xff" * b.digitals)  # DIGUNIT: normal 0, all valid
        parts.append(struct.pack(">HH", _fnom(b), b.cfgcnt))
    parts.append(struct.pack(">h", config.rate))
    return frame(ftype, config.idcode, soc, fracsec, b"".join(parts))


@dataclass(frozen=True)
class Placement:
    """What CFG-3 adds per block: where the PMU is and how it measures."""

    g_pmu_id: bytes = bytes(16)
    latitude: float = math.inf
    longitude: float = math.inf
    elevation: float = math.inf
    """Infinity: unspecified (the standard's convention)."""
    service_class: str = "P"
    window_us: int = 0
    group_delay_us: int = 0


def _name_var(name: str) -> bytes:
    raw = name.encode("utf-8")
    if len(raw) > 255:
        raise ValueError(f"a CFG-3 name holds 255 bytes: {name!r}")
    return bytes((len(raw),)) + raw


_SEQUENCE_POSITIVE = 1
"""PHSCALE's phasor component: positive sequence."""


def encode_config3(config: Config, soc: int, fracsec: int,
                   placements: tuple[Placement, ...] | None = None,
                   scales: tuple[tuple[float, ...], ...] | None = None) -> bytes:
    """CFG-3 (2011): names of any length, scale factors and the PMU's place and window.
    ``scales`` per block: the PHSCALE factor of each phasor (1.0: values as sent)."""
    placements = placements or tuple(Placement() for _ in config.blocks)
    parts = [struct.pack(">HIH", 0, config.time_base, len(config.blocks))]  # CONT_IDX 0: one
    for i, b in enumerate(config.blocks):
        pl = placements[i]
        parts.append(_name_var(b.station) + struct.pack(">H", b.idcode) + pl.g_pmu_id
                     + struct.pack(">HHHH", b.fmt, len(b.phasors), len(b.analogs), b.digitals))
        parts.extend(_name_var(n) for n in b.channel_names())
        for j, p in enumerate(b.phasors):
            factor = 1.0 if scales is None else scales[i][j]
            parts.append(struct.pack(">HBBff", 0, p.kind << 3 | _SEQUENCE_POSITIVE, 0,
                                     factor, 0.0))
        parts.append(struct.pack(">ff", 1.0, 0.0) * len(b.analogs))
        parts.append(b"\0\0\xff\xff" * b.digitals)
        parts.append(struct.pack(">fffciiHH", pl.latitude, pl.longitude, pl.elevation,
                                 pl.service_class.encode("ascii"), pl.window_us,
                                 pl.group_delay_us, _fnom(b), b.cfgcnt))
    parts.append(struct.pack(">h", config.rate))
    return frame(TYPE_CFG3, config.idcode, soc, fracsec, b"".join(parts))


def encode_header(idcode: int, text: str, soc: int, fracsec: int) -> bytes:
    """The header frame: ``text`` in ASCII (anything else replaced by "?")."""
    return frame(TYPE_HEADER, idcode, soc, fracsec, text.encode("ascii", "replace"))


def encode_command(idcode: int, command: int, soc: int = 0, fracsec: int = 0,
                   version: int = VERSION) -> bytes:
    return frame(TYPE_COMMAND, idcode, soc, fracsec, struct.pack(">H", command), version)


class DataPacker:
    """Data frames of one float/polar configuration: one precompiled layout, so a frame is
    one ``pack`` (STAT, then magnitude and angle per phasor, FREQ, DFREQ, analogs, per
    block)."""

    def __init__(self, config: Config) -> None:
        body = ""
        for b in config.blocks:
            if b.fmt != FLOAT_POLAR or b.digitals:
                raise ValueError("this encoder writes float polar blocks without digitals")
            body += "H" + "ff" * len(b.phasors) + "ff" + "f" * len(b.analogs)
        self.idcode = config.idcode
        self._layout = struct.Struct(">BBHHII" + body)
        self.size = self._layout.size + CHK.size

    def pack(self, soc: int, fracsec: int, values: tuple) -> bytes:
        """``values``: per block STAT, (magnitude, angle) per phasor, FREQ, DFREQ, analogs."""
        data = self._layout.pack(SYNC_BYTE, TYPE_DATA << 4 | VERSION, self.size, self.idcode,
                                 soc, fracsec, *values)
        return data + CHK.pack(crc_ccitt(data))


# --- parsing ----------------------------------------------------------------------------
class C37FrameError(ValueError):
    """A frame that cannot be taken, with the reason it is counted under."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class Received:
    """One frame off a stream: its prefix fields and its body (between FRACSEC and CHK)."""

    ftype: int
    version: int
    idcode: int
    soc: int
    fracsec: int
    body: bytes

    def stamp_us(self, time_base: int = TIME_BASE) -> int:
        """The timestamp in microseconds since 1970, for the stream's ``time_base``."""
        return self.soc * 1_000_000 + (self.fracsec & 0xFFFFFF) * 1_000_000 // time_base

    @property
    def time_quality(self) -> int:
        return self.fracsec >> 24


class StreamSplitter:
    """Cuts a TCP byte stream into frames by FRAMESIZE, checking SYNC and the CRC.

    A bad frame is skipped and reported (``C37FrameError`` from ``frames``' iteration, with
    ``sync``, ``size``, ``crc`` or ``type``); the next SYNC byte resynchronises the stream.
    A FRAMESIZE above ``max_frame`` is refused before its body is waited for (a server that
    takes only commands caps it low: garbage claiming 64 KB frames would otherwise cost a CRC
    of 64 KB at every byte)."""

    def __init__(self, limit: int = 1 << 20, max_frame: int = MAX_FRAME) -> None:
        self._buffer = bytearray()
        self.limit = limit
        self.max_frame = max_frame

    def feed(self, data: bytes) -> None:
        self._buffer += data
        if len(self._buffer) > self.limit:
            del self._buffer[: len(self._buffer) - self.limit]

    def frames(self) -> Iterator[Received | C37FrameError]:
        """The whole frames buffered, in order, each a Received or the error it raised."""
        buf = self._buffer
        while len(buf) >= 4:
            if buf[0] != SYNC_BYTE:
                skip = buf.find(SYNC_BYTE, 1)
                skip = len(buf) if skip < 0 else skip
                del buf[:skip]
                yield C37FrameError("sync", f"{skip} bytes before a SYNC byte")
                continue
            size = int.from_bytes(buf[2:4], "big")
            ftype, version = buf[1] >> 4 & 0x7, buf[1] & 0xF
            if (not MIN_FRAME <= size <= self.max_frame or ftype not in TYPE_NAMES
                    or version not in (1, 2)):
                del buf[:1]
                yield C37FrameError("type" if MIN_FRAME <= size <= self.max_frame else "size",
                                    f"frame size {size}, type {ftype}, version {version}")
                continue
            if len(buf) < size:
                return
            data = bytes(buf[:size])
            if crc_ccitt(data[:-2]) != CHK.unpack_from(data, size - 2)[0]:
                del buf[:1]
                yield C37FrameError("crc", f"bad checksum on a {TYPE_NAMES[ftype]} frame")
                continue
            del buf[:size]
            _, _, _, idcode, soc, fracsec = PREFIX.unpack_from(data)
            yield Received(ftype, version, idcode, soc, fracsec, data[PREFIX.size : -2])


def _text(raw: bytes) -> str:
    return raw.decode("ascii", "replace").strip(" \0")


class _Reader:
    def __init__(self, body: bytes) -> None:
        self.body, self.at = body, 0

    def take(self, fmt: str) -> tuple:
        s = struct.Struct(">" + fmt)
        if self.at + s.size > len(self.body):
            raise C37FrameError("size", "configuration frame ends inside a field")
        values = s.unpack_from(self.body, self.at)
        self.at += s.size
        return values

    def raw(self, n: int) -> bytes:
        if self.at + n > len(self.body):
            raise C37FrameError("size", "configuration frame ends inside a name")
        out = self.body[self.at : self.at + n]
        self.at += n
        return out

    def name_var(self) -> str:
        (n,) = self.take("B")
        return self.raw(n).decode("utf-8", "replace")


def parse_config(received: Received) -> Config:
    """The Config of a CFG-1, CFG-2 or CFG-3 frame."""
    r = _Reader(received.body)
    cfg3 = received.ftype == TYPE_CFG3
    if cfg3:
        r.take("H")  # CONT_IDX
    time_base, n_blocks = r.take("IH")
    time_base &= 0xFFFFFF
    blocks = []
    for _ in range(n_blocks):
        if cfg3:
            station = r.name_var()
            (idcode,) = r.take("H")
            r.raw(16)
        else:
            station = _text(r.raw(NAME_BYTES))
            (idcode,) = r.take("H")
        fmt, n_ph, n_an, n_dg = r.take("HHHH")
        read_name = r.name_var if cfg3 else (lambda: _text(r.raw(NAME_BYTES)))
        names = [read_name() for _ in range(n_ph + n_an + 16 * n_dg)]
        factors: list[float | None] = [None] * n_ph
        if cfg3:
            scales = [r.take("HBBff") for _ in range(n_ph)]
            kinds = [s[1] >> 3 & 1 for s in scales]
            factors = [s[3] for s in scales]
            units = [0] * n_ph
            analog_units = tuple(0 for _ in range(n_an))
            r.raw(8 * n_an + 4 * n_dg + 13 + 8)
            fnom, cfgcnt = r.take("HH")
        else:
            words = r.take("I" * n_ph)
            kinds = [w >> 24 & 1 for w in words]
            units = [w & 0xFFFFFF for w in words]
            analog_units = r.take("I" * n_an)
            r.raw(4 * n_dg)
            fnom, cfgcnt = r.take("HH")
        phasors = tuple(Phasor(names[i], kinds[i], units[i], factors[i]) for i in range(n_ph))
        blocks.append(Block(station, idcode, phasors, tuple(names[n_ph : n_ph + n_an]),
                            n_dg, tuple(names[n_ph + n_an :]), fmt,
                            50.0 if fnom & 1 else 60.0, cfgcnt, tuple(analog_units)))
    (rate,) = r.take("h")
    return Config(received.idcode, tuple(blocks), rate, time_base)


@dataclass(frozen=True)
class Measured:
    """One block of a data frame: phasors (V, A), FREQ (Hz) and ROCOF (Hz/s) in engineering
    units whatever the format; integer analogs as sent (ANUNIT's scaling is user-defined)."""

    stat: int
    phasors: tuple[complex, ...]
    freq_hz: float
    rocof_hz_s: float
    analogs: tuple[float, ...]
    digitals: tuple[int, ...]


def _block_layout(b: Block) -> str:
    ph = "ff" if b.fmt & FORMAT_PHASOR_FLOAT else "hh"
    fr = "ff" if b.fmt & FORMAT_FREQ_FLOAT else "hh"
    an = "f" if b.fmt & FORMAT_ANALOG_FLOAT else "h"
    return "H" + ph * len(b.phasors) + fr + an * len(b.analogs) + "H" * b.digitals


def _phasor(b: Block, j: int, first: float, second: float) -> complex:
    polar = b.fmt & FORMAT_POLAR
    if not b.fmt & FORMAT_PHASOR_FLOAT:  # integers: PHUNIT's (or PHSCALE's) per bit, 1e-4 rad
        scale = b.phasors[j].per_bit
        if polar:
            first, second = (int(first) & 0xFFFF) * scale, second * 1e-4
        else:
            first, second = first * scale, second * scale
    if polar:
        return complex(first * math.cos(second), first * math.sin(second))
    return complex(first, second)


class DataParser:
    """Data frames of one configuration, block by block."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self._layouts = [struct.Struct(">" + _block_layout(b)) for b in config.blocks]
        self.size = sum(s.size for s in self._layouts)

    def parse(self, received: Received) -> tuple[Measured, ...]:
        if len(received.body) != self.size:
            raise C37FrameError("size", f"data frame of {len(received.body)} bytes, the "
                                        f"configuration makes {self.size}")
        out, at = [], 0
        for b, layout in zip(self.config.blocks, self._layouts, strict=True):
            v = layout.unpack_from(received.body, at)
            at += layout.size
            n = len(b.phasors)
            phasors = tuple(_phasor(b, j, v[1 + 2 * j], v[2 + 2 * j]) for j in range(n))
            freq, dfreq = v[1 + 2 * n], v[2 + 2 * n]
            if not b.fmt & FORMAT_FREQ_FLOAT:  # mHz from nominal; ROCOF x 100
                freq, dfreq = b.nominal_hz + freq / 1000.0, dfreq / 100.0
            rest = v[3 + 2 * n :]
            analogs = tuple(float(a) for a in rest[: len(b.analogs)])
            out.append(Measured(v[0], phasors, float(freq), float(dfreq), analogs,
                                tuple(rest[len(b.analogs) :])))
        return tuple(out)


def command_of(received: Received) -> int:
    if len(received.body) < 2:
        raise C37FrameError("size", "command frame without its command")
    return int.from_bytes(received.body[:2], "big")

"""A small IEEE C37.118.2-2011 client (the PDC side), for tests.

Written from the standard (IEEE Std C37.118.2-2011, clause 6: the common frame header and
SYNC word of 6.2 / Table 2, then data, configuration 1/2/3, header and command frames),
independently of this project's own server (bridge/c37118.py, emulator/pmu.py): it imports
nothing from the project and was written without reading that code, so that tests can check
the server against it rather than against itself. Standard library only.

Where the standard's layout needed a second reading, the field order and sizes were
cross-checked against public implementations: Wireshark's dissector
(epan/dissectors/packet-synphasor.c, CFG-1/2/3 and data frames), the Grid Protection Alliance's
GSF (GSF.PhasorProtocols/IEEEC37_118: ConfigurationCell3.cs, PhasorDefinition3.cs) and the
Kaitai description of CFG-3 in sonusz/PhasorToolBox (which quotes the standard's field
descriptions). The reference frames pyPMU validates against (iicsys/pypmu,
tests/validate_frames.py: "Station A", IDCODE 7734, which reproduce the example frames of the
standard's annex) are test vectors in test_c37118_client.py. The choices made
where the standard leaves room are noted next to the code (search for "AMBIGUOUS").

Everything is big-endian ("network byte order"), as the standard requires.
"""

from __future__ import annotations

import contextlib
import math
import socket
import struct
import time
from dataclasses import dataclass, field
from typing import Any

# --- constants from the standard ---------------------------------------------------------------

SYNC_BYTE = 0xAA  # first byte of every frame (Table 2, SYNC)

# frame types: SYNC second byte, bits 6-4 (6.2, Table 2); note CFG-3 is 5 and command is 4
FRAME_TYPES = {0: "data", 1: "header", 2: "cfg1", 3: "cfg2", 4: "command", 5: "cfg3"}
TYPE_CODES = {kind: code for code, kind in FRAME_TYPES.items()}

# commands (Table 15, CMD)
CMD_OFF = 1  # turn off transmission of data frames
CMD_ON = 2  # turn on transmission of data frames
CMD_HDR = 3  # send the header frame
CMD_CFG1 = 4  # send CFG-1
CMD_CFG2 = 5  # send CFG-2
CMD_CFG3 = 6  # send CFG-3 (optional in the standard)

HEADER_SIZE = 14  # SYNC(2) FRAMESIZE(2) IDCODE(2) SOC(4) FRACSEC(4)
MIN_FRAME_SIZE = HEADER_SIZE + 2  # plus CHK: a header frame with no text
NAME_LEN = 16  # CFG-1/2 station and channel names are 16-byte fields
G_PMU_ID_LEN = 16  # CFG-3 global PMU ID, 128 bits


# --- errors -------------------------------------------------------------------------------------


class C37118Error(Exception):
    """Anything this client rejects: a clear reason in the message."""


class FrameTimeoutError(C37118Error, TimeoutError):
    """No whole frame arrived before the deadline."""


class ConnectionClosedError(C37118Error, ConnectionError):
    """The peer closed the stream (EOF), possibly in the middle of a frame."""


class FrameError(C37118Error, ValueError):
    """A frame that breaks the standard: bad layout, sizes, or values."""


class SyncError(FrameError):
    """The first byte is not 0xAA (the stream is misaligned or not C37.118)."""


class CrcError(FrameError):
    """CHK does not match the CRC-CCITT of the frame."""


# --- CRC ----------------------------------------------------------------------------------------


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc_ccitt(data: bytes) -> int:
    """CRC-CCITT of `data` as the standard's CHK field: polynomial 0x1021 (x^16+x^12+x^5+1),
    initial value 0xFFFF, bits not reflected, no final XOR (check value of b"123456789":
    0x29B1). Computed over the whole frame up to, not including, CHK."""
    crc = 0xFFFF
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ byte]
    return crc


# --- building frames ----------------------------------------------------------------------------


def _frame(type_code: int, version: int, idcode: int, soc: int, fracsec: int,
           time_quality: int, payload: bytes) -> bytes:
    """Common header + payload + CHK: the framing every frame type shares."""
    if not 0 <= version <= 15:
        raise ValueError(f"version {version} does not fit the 4-bit version field")
    if not 0 <= idcode <= 0xFFFF:
        raise ValueError(f"IDCODE {idcode} does not fit 16 bits")
    if not 0 <= soc <= 0xFFFFFFFF:
        raise ValueError(f"SOC {soc} does not fit 32 bits")
    if not 0 <= fracsec < 1 << 24:
        raise ValueError(f"fraction-of-second {fracsec} does not fit 24 bits")
    if not 0 <= time_quality <= 0xFF:
        raise ValueError(f"time quality {time_quality} does not fit 8 bits")
    size = HEADER_SIZE + len(payload) + 2
    if size > 0xFFFF:
        raise ValueError(f"frame of {size} bytes does not fit FRAMESIZE")
    head = struct.pack(">BBHHII", SYNC_BYTE, (type_code << 4) | version, size, idcode, soc,
                       (time_quality << 24) | fracsec)
    body = head + payload
    return body + struct.pack(">H", crc_ccitt(body))


def command_frame(idcode: int, cmd: int, soc: int = 0, fracsec: int = 0, version: int = 2,
                  time_quality: int = 0) -> bytes:
    """A command frame: SYNC 0xAA, (4 << 4) | version, FRAMESIZE 18, IDCODE (of the
    stream addressed), SOC, FRACSEC (`time_quality` << 24 | `fracsec`, the 24-bit fraction),
    CMD, CHK. The standard's version numbers: 1 for C37.118-2005, 2 for C37.118.2-2011."""
    if not 0 <= cmd <= 0xFFFF:
        raise ValueError(f"CMD {cmd} does not fit 16 bits")
    return _frame(TYPE_CODES["command"], version, idcode, soc, fracsec, time_quality,
                  struct.pack(">H", cmd))


# --- decoded content ----------------------------------------------------------------------------


def stat_bits(stat: int) -> dict[str, Any]:
    """The STAT word of a data frame's PMU block, bit by bit (2011 meanings), so tests
    can assert on flags by name rather than by mask.

    data_error (bits 15-14: 0 good, 1 PMU error, 2 test mode or absent data, 3 PMU error, do not
    use), pmu_sync (bit 13: True means NOT in sync with a UTC-traceable source), sorting (bit 12:
    True = by arrival, False = by time stamp), trigger (bit 11), config_change (bit 10: the
    configuration changes within a minute), data_modified (bit 9), time_quality (bits 8-6, the
    PMU time quality code), unlocked_time (bits 5-4: 0 locked or < 10 s, 1: 10-100 s, 2:
    100-1000 s, 3: > 1000 s), trigger_reason (bits 3-0)."""
    return {
        "data_error": (stat >> 14) & 0x3,
        "pmu_sync": bool(stat & (1 << 13)),
        "sorting": bool(stat & (1 << 12)),
        "trigger": bool(stat & (1 << 11)),
        "config_change": bool(stat & (1 << 10)),
        "data_modified": bool(stat & (1 << 9)),
        "time_quality": (stat >> 6) & 0x7,
        "unlocked_time": (stat >> 4) & 0x3,
        "trigger_reason": stat & 0xF,
    }


def time_quality_bits(time_quality: int) -> dict[str, Any]:
    """The message time quality byte (FRACSEC bits 31-24): leap second direction
    (bit 6, True = delete), occurred (bit 5), pending (bit 4), and the 4-bit time quality code
    (bits 3-0: 0 locked to UTC, 1-0xB unlocked within 10^(code-10) s, 0xF fault)."""
    return {
        "reserved": bool(time_quality & 0x80),
        "leap_second_direction": bool(time_quality & 0x40),
        "leap_second_occurred": bool(time_quality & 0x20),
        "leap_second_pending": bool(time_quality & 0x10),
        "code": time_quality & 0x0F,
    }


@dataclass
class PhasorScale:
    """One CFG-3 PHSCALE entry (12 bytes): what the phasor is and how to scale integer data."""

    modification_flags: int  # first 2 bytes: how the data was modified (0 = none)
    phasor_type: int  # 3rd byte: bit 3 current(1)/voltage(0), bits 2-0 component
    user_flags: int  # 4th byte: user designation
    scale: float  # Y: magnitude multiplier to primary volts/amperes (1 for pre-scaled floats)
    angle_offset: float  # theta, radians (0 for pre-scaled floats)

    @property
    def is_current(self) -> bool:
        return bool(self.phasor_type & 0x08)

    @property
    def component(self) -> int:
        """0 zero sequence, 1 positive, 2 negative, 4/5/6 phase A/B/C (3 and 7 reserved)."""
        return self.phasor_type & 0x07


@dataclass
class PmuConfig:
    """One PMU block of a configuration frame (CFG-1/2, or CFG-3)."""

    stn: str
    idcode: int
    format: int
    phnmr: int
    annmr: int
    dgnmr: int
    phasor_names: list[str]
    analog_names: list[str]
    digital_names: list[str]  # 16 per digital word, bit 0 of the first word first
    digunit: list[tuple[int, int]]  # (normal status mask, valid inputs mask) per digital word
    fnom: int  # 50 or 60 (Hz)
    fnom_raw: int
    cfgcnt: int
    # CFG-1/2 only: raw 32-bit PHUNIT / ANUNIT words
    phunit: list[int] = field(default_factory=list)
    anunit: list[int] = field(default_factory=list)
    # CFG-3 only
    g_pmu_id: bytes | None = None
    phscale: list[PhasorScale] = field(default_factory=list)
    anscale: list[tuple[float, float]] = field(default_factory=list)  # (M, B): value = M x + B
    lat: float | None = None  # degrees; +-inf means "unspecified"
    lon: float | None = None
    elev: float | None = None  # metres
    svc_class: str | None = None  # "M" or "P"
    window: int | None = None  # microseconds, signed
    grp_dly: int | None = None  # microseconds, signed

    # FORMAT word: bit 0 polar, bit 1 float phasors, bit 2 float analogs, bit 3 float
    # FREQ/DFREQ; bits 15-4 unused
    @property
    def polar(self) -> bool:
        return bool(self.format & 0x1)

    @property
    def phasor_float(self) -> bool:
        return bool(self.format & 0x2)

    @property
    def analog_float(self) -> bool:
        return bool(self.format & 0x4)

    @property
    def freq_float(self) -> bool:
        return bool(self.format & 0x8)

    @property
    def phasor_is_current(self) -> list[bool]:
        """Per phasor: current (True) or voltage, from PHUNIT (CFG-1/2) or PHSCALE (CFG-3)."""
        if self.phscale:
            return [p.is_current for p in self.phscale]
        return [(word >> 24) != 0 for word in self.phunit]

    @property
    def location_specified(self) -> bool:
        """Whether CFG-3 gave a real location (the standard sends infinity for 'unspecified')."""
        values = (self.lat, self.lon, self.elev)
        return all(v is not None and math.isfinite(v) for v in values)

    def block_size(self) -> int:
        """Bytes this PMU's block takes in a data frame."""
        phasor = 8 if self.phasor_float else 4
        freq = 8 if self.freq_float else 4
        analog = 4 if self.analog_float else 2
        return 2 + self.phnmr * phasor + freq + self.annmr * analog + self.dgnmr * 2


@dataclass
class Config:
    """A parsed configuration frame: what the data frames of the stream will contain."""

    kind: str  # "cfg1", "cfg2" or "cfg3"
    version: int
    idcode: int  # the stream's IDCODE (frame header)
    soc: int
    fracsec: int
    time_base: int  # FRACSEC / TIME_BASE = fraction of a second
    time_base_flags: int  # upper byte of the TIME_BASE word (reserved)
    num_pmu: int
    pmus: list[PmuConfig]
    data_rate: int  # > 0: frames per second; < 0: seconds per frame (negated)
    cont_idx: int = 0  # CFG-3 only: 0 = the only frame of the configuration

    @property
    def frames_per_second(self) -> float:
        """DATA_RATE as a rate in Hz (0.0 for DATA_RATE 0, which the standard leaves undefined)."""
        if self.data_rate > 0:
            return float(self.data_rate)
        if self.data_rate < 0:
            return 1.0 / -self.data_rate
        return 0.0

    def data_size(self) -> int:
        """FRAMESIZE a data frame of this configuration must have."""
        return HEADER_SIZE + sum(p.block_size() for p in self.pmus) + 2


@dataclass
class Frame:
    """One frame read off the stream: the common header, the raw bytes, and the parsed body."""

    kind: str  # "data", "header", "cfg1", "cfg2", "cfg3", "command"
    version: int
    idcode: int
    soc: int
    fracsec: int  # the 24-bit fraction of the second (FRACSEC bits 23-0)
    time_quality: int  # FRACSEC bits 31-24
    raw: bytes
    # header: str; cfg1/2/3: Config; data: list of per-PMU dicts; command: dict(cmd, extended)
    body: Any = None


def timestamp_us(frame: Frame, time_base: int) -> int:
    """The frame's time stamp in integer microseconds since 1970 (SOC, no leap seconds):
    SOC * 1e6 + fracsec * 1e6 / TIME_BASE, rounded to the nearest microsecond with integer
    arithmetic (no float rounding at 1.7e15 us)."""
    if time_base <= 0:
        raise ValueError(f"TIME_BASE must be positive, got {time_base}")
    return frame.soc * 1_000_000 + (frame.fracsec * 1_000_000 * 2 + time_base) // (2 * time_base)


# --- parsing ------------------------------------------------------------------------------------


class _Reader:
    """Sequential big-endian reads from a frame body, with a clear error on a short body."""

    def __init__(self, data: bytes, what: str) -> None:
        self.data = data
        self.pos = 0
        self.what = what

    def take(self, fmt: str) -> tuple[Any, ...]:
        size = struct.calcsize(fmt)
        if self.pos + size > len(self.data):
            raise FrameError(f"{self.what}: body ends at byte {len(self.data)}, needed "
                             f"{self.pos + size} (field layout and FRAMESIZE disagree)")
        values = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += size
        return values

    def one(self, fmt: str) -> Any:
        return self.take(">" + fmt)[0]

    def raw(self, size: int) -> bytes:
        if self.pos + size > len(self.data):
            raise FrameError(f"{self.what}: body ends at byte {len(self.data)}, needed "
                             f"{self.pos + size}")
        chunk = self.data[self.pos:self.pos + size]
        self.pos += size
        return chunk

    def name16(self) -> str:
        """A CFG-1/2 16-byte ASCII name, padding (spaces, NULs) stripped."""
        raw = self.raw(NAME_LEN)
        try:
            return raw.decode("ascii").strip(" \x00")
        except UnicodeDecodeError as err:
            raise FrameError(f"{self.what}: name {raw!r} is not ASCII") from err

    def name_prefixed(self) -> str:
        """A CFG-3 name: 1 length byte (0 = no name), then that many bytes of UTF-8."""
        raw = self.raw(self.one("B"))
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise FrameError(f"{self.what}: name {raw!r} is not UTF-8") from err

    def end(self) -> None:
        if self.pos != len(self.data):
            raise FrameError(f"{self.what}: {len(self.data) - self.pos} bytes left over after "
                             f"the last field (field layout and FRAMESIZE disagree)")


def _fnom(raw: int) -> int:
    # FNOM: bit 0 = 1 for 50 Hz, 0 for 60 Hz; bits 15-1 reserved
    return 50 if raw & 0x1 else 60


def _parse_cfg12(body: bytes, head: dict[str, Any]) -> Config:
    """CFG-1 / CFG-2 body: TIME_BASE, NUM_PMU, the PMU blocks, DATA_RATE."""
    r = _Reader(body, head["kind"])
    tb_word = r.one("I")
    num_pmu = r.one("H")
    pmus = []
    for _ in range(num_pmu):
        stn = r.name16()
        idcode, fmt, phnmr, annmr, dgnmr = r.take(">HHHHH")
        phasor_names = [r.name16() for _ in range(phnmr)]
        analog_names = [r.name16() for _ in range(annmr)]
        digital_names = [r.name16() for _ in range(16 * dgnmr)]
        phunit = [r.one("I") for _ in range(phnmr)]
        anunit = [r.one("I") for _ in range(annmr)]
        digunit = [r.take(">HH") for _ in range(dgnmr)]
        fnom_raw = r.one("H")
        cfgcnt = r.one("H")
        pmus.append(PmuConfig(
            stn=stn, idcode=idcode, format=fmt, phnmr=phnmr, annmr=annmr, dgnmr=dgnmr,
            phasor_names=phasor_names, analog_names=analog_names, digital_names=digital_names,
            digunit=digunit, fnom=_fnom(fnom_raw), fnom_raw=fnom_raw,
            cfgcnt=cfgcnt, phunit=phunit, anunit=anunit))
    data_rate = r.one("h")
    r.end()
    return Config(kind=head["kind"], version=head["version"], idcode=head["idcode"],
                  soc=head["soc"], fracsec=head["fracsec"], time_base=tb_word & 0xFFFFFF,
                  time_base_flags=tb_word >> 24, num_pmu=num_pmu, pmus=pmus,
                  data_rate=data_rate)


def _parse_cfg3(body: bytes, head: dict[str, Any]) -> Config:
    """CFG-3 body (2011; word definitions in Table 11): CONT_IDX, TIME_BASE, NUM_PMU, the PMU
    blocks, DATA_RATE.

    Per PMU, in this order (cross-checked with Wireshark's dissect_config_3_frame, GSF's
    ConfigurationCell3 and the PhasorToolBox Kaitai description; all three agree): STN
    (length-prefixed), IDCODE, G_PMU_ID (16 bytes), FORMAT, PHNMR, ANNMR, DGNMR, CHNAM
    (length-prefixed: phasors, analogs, then 16 per digital word), PHSCALE (12 bytes a phasor),
    ANSCALE (8 bytes an analog), DIGUNIT (4 bytes a digital word), PMU_LAT, PMU_LON, PMU_ELEV
    (float32), SVC_CLASS (1 byte), WINDOW (int32), GRP_DLY (int32), FNOM, CFGCNT."""
    r = _Reader(body, "cfg3")
    cont_idx = r.one("H")
    if cont_idx != 0:
        # a configuration split over several CFG-3 frames (1 first, 2.. next, 0xFFFF last):
        # not needed for one small stream, so rejected rather than half-parsed
        raise FrameError(f"cfg3: CONT_IDX {cont_idx:#06x}: fragmented CFG-3 is not supported")
    tb_word = r.one("I")
    num_pmu = r.one("H")
    pmus = []
    for _ in range(num_pmu):
        stn = r.name_prefixed()
        idcode = r.one("H")
        # AMBIGUOUS: the standard leaves the coding of the 16 G_PMU_ID bytes to the user (GSF
        # writes a GUID in RFC 4122 byte order); kept as raw bytes
        g_pmu_id = r.raw(G_PMU_ID_LEN)
        fmt, phnmr, annmr, dgnmr = r.take(">HHHH")
        phasor_names = [r.name_prefixed() for _ in range(phnmr)]
        analog_names = [r.name_prefixed() for _ in range(annmr)]
        digital_names = [r.name_prefixed() for _ in range(16 * dgnmr)]
        # PHSCALE: bytes 0-1 modification flags, byte 2 phasor type, byte 3 user flags, then
        # float32 scale Y and float32 angle offset theta (the order Wireshark, GSF and the Kaitai
        # description all use)
        phscale = [PhasorScale(*r.take(">HBBff")) for _ in range(phnmr)]
        anscale = [r.take(">ff") for _ in range(annmr)]
        digunit = [r.take(">HH") for _ in range(dgnmr)]
        lat, lon, elev = r.take(">fff")
        svc_raw = r.raw(1)
        # AMBIGUOUS: WINDOW and GRP_DLY are "4-byte signed integer" microseconds in the text
        # (the Kaitai description types them u4; GSF reads Int32): read signed
        window, grp_dly = r.take(">ii")
        fnom_raw = r.one("H")
        cfgcnt = r.one("H")
        pmus.append(PmuConfig(
            stn=stn, idcode=idcode, format=fmt, phnmr=phnmr, annmr=annmr, dgnmr=dgnmr,
            phasor_names=phasor_names, analog_names=analog_names, digital_names=digital_names,
            digunit=digunit, fnom=_fnom(fnom_raw), fnom_raw=fnom_raw,
            cfgcnt=cfgcnt, g_pmu_id=g_pmu_id, phscale=phscale,
            anscale=anscale, lat=lat, lon=lon, elev=elev,
            svc_class=svc_raw.decode("ascii", errors="replace"), window=window,
            grp_dly=grp_dly))
    data_rate = r.one("h")
    r.end()
    return Config(kind="cfg3", version=head["version"], idcode=head["idcode"], soc=head["soc"],
                  fracsec=head["fracsec"], time_base=tb_word & 0xFFFFFF,
                  time_base_flags=tb_word >> 24, num_pmu=num_pmu, pmus=pmus,
                  data_rate=data_rate, cont_idx=cont_idx)


def _phasor_scale(pmu: PmuConfig, index: int) -> float:
    """Volts or amperes per count of an integer phasor: CFG-3 PHSCALE Y, or CFG-1/2 PHUNIT
    (lower 24 bits, unsigned, in 1e-5 V or A per bit)."""
    if pmu.phscale:
        return pmu.phscale[index].scale
    return (pmu.phunit[index] & 0xFFFFFF) * 1e-5


def _parse_data(body: bytes, config: Config) -> list[dict[str, Any]]:
    """A data frame body: per PMU, in the configuration's order, STAT, PHASORS, FREQ,
    DFREQ, ANALOG, DIGITAL, each in the format the PMU's FORMAT word gives.

    Floating-point values are taken as they are (phasors in V/A and radians, FREQ in Hz, DFREQ
    in Hz/s, analogs in their units). Integer values are converted to the same units:
    rectangular phasors times the phasor scale (CFG-1/2 PHUNIT x 1e-5, CFG-3 Y), with -32768
    meaning absent data (NaN); polar phasors as unsigned magnitude times the scale and angle in
    1e-4 rad; FREQ = FNOM + (deviation in mHz) / 1000; DFREQ = (ROCOF x 100, as sent) / 100;
    CFG-3 analogs as M x + B (CFG-1/2 integer analogs are user-scaled, so kept as the integer).
    The values as sent are in each block's "raw" entry.

    AMBIGUOUS: the CFG-3 angle offset theta is not applied (Wireshark subtracts it, GSF adds it
    as an "angle adder"); it is in PmuConfig.phscale for a test that needs it."""
    r = _Reader(body, "data")
    blocks = []
    for pmu in config.pmus:
        stat = r.one("H")
        phasors: list[Any] = []
        raw_phasors: list[tuple[Any, Any]] = []
        for k in range(pmu.phnmr):
            if pmu.phasor_float:
                a, b = r.take(">ff")
                raw_phasors.append((a, b))
                phasors.append((a, b) if pmu.polar else complex(a, b))
            elif pmu.polar:
                mag, ang = r.take(">Hh")
                raw_phasors.append((mag, ang))
                phasors.append((mag * _phasor_scale(pmu, k), ang * 1e-4))
            else:
                re_, im_ = r.take(">hh")
                raw_phasors.append((re_, im_))
                s = _phasor_scale(pmu, k)
                phasors.append(complex(math.nan if re_ == -32768 else re_ * s,
                                       math.nan if im_ == -32768 else im_ * s))
        if pmu.freq_float:
            freq_raw, dfreq_raw = r.take(">ff")
            freq, dfreq = freq_raw, dfreq_raw
        else:
            freq_raw, dfreq_raw = r.take(">hh")
            freq, dfreq = pmu.fnom + freq_raw / 1000.0, dfreq_raw / 100.0
        if pmu.analog_float:
            analogs_raw = list(r.take(f">{pmu.annmr}f"))
            analogs: list[Any] = list(analogs_raw)
        else:
            analogs_raw = list(r.take(f">{pmu.annmr}h"))
            if pmu.anscale:
                analogs = [m * x + b for x, (m, b) in zip(analogs_raw, pmu.anscale, strict=True)]
            else:
                analogs = list(analogs_raw)
        digitals = list(r.take(f">{pmu.dgnmr}H"))
        blocks.append({
            "idcode": pmu.idcode,
            "stat": stat,
            "phasors": phasors,
            "freq": freq,
            "dfreq": dfreq,
            "analogs": analogs,
            "digitals": digitals,
            "raw": {"phasors": raw_phasors, "freq": freq_raw, "dfreq": dfreq_raw,
                    "analogs": analogs_raw},
        })
    r.end()
    return blocks


def parse_frame(raw: bytes, config: Config | None = None) -> Frame:
    """Check and parse one whole frame (`raw` is exactly FRAMESIZE bytes); data frames need the
    stream's configuration. Raises SyncError, CrcError or FrameError with the reason."""
    raw = bytes(raw)
    if len(raw) < MIN_FRAME_SIZE:
        raise FrameError(f"frame of {len(raw)} bytes is shorter than the minimum "
                         f"{MIN_FRAME_SIZE}")
    if raw[0] != SYNC_BYTE:
        raise SyncError(f"first byte {raw[0]:#04x}, expected SYNC {SYNC_BYTE:#04x}")
    type_byte = raw[1]
    framesize, idcode, soc, fracsec_word = struct.unpack_from(">HHII", raw, 2)
    if framesize != len(raw):
        raise FrameError(f"FRAMESIZE {framesize} but the frame has {len(raw)} bytes")
    chk = struct.unpack_from(">H", raw, len(raw) - 2)[0]
    crc = crc_ccitt(raw[:-2])
    if chk != crc:
        raise CrcError(f"CHK {chk:#06x}, computed CRC-CCITT {crc:#06x}")
    if type_byte & 0x80:
        raise FrameError(f"SYNC second byte {type_byte:#04x}: reserved bit 7 set")
    type_code = (type_byte >> 4) & 0x7
    if type_code not in FRAME_TYPES:
        raise FrameError(f"SYNC second byte {type_byte:#04x}: unknown frame type {type_code}")
    kind = FRAME_TYPES[type_code]
    head = {"kind": kind, "version": type_byte & 0x0F, "idcode": idcode, "soc": soc,
            "fracsec": fracsec_word & 0xFFFFFF}
    frame = Frame(kind=kind, version=head["version"], idcode=idcode, soc=soc,
                  fracsec=head["fracsec"], time_quality=fracsec_word >> 24, raw=raw)
    body = raw[HEADER_SIZE:-2]
    if kind == "header":
        try:
            frame.body = body.decode("ascii")
        except UnicodeDecodeError as err:
            raise FrameError(f"header frame text is not ASCII: {body!r}") from err
    elif kind in ("cfg1", "cfg2"):
        frame.body = _parse_cfg12(body, head)
    elif kind == "cfg3":
        frame.body = _parse_cfg3(body, head)
    elif kind == "command":
        if len(body) < 2:
            raise FrameError("command frame without a CMD field")
        frame.body = {"cmd": struct.unpack_from(">H", body)[0], "extended": body[2:]}
    else:  # data
        if config is None:
            raise FrameError("data frame before any configuration frame: cannot parse it")
        if idcode != config.idcode:
            raise FrameError(f"data frame IDCODE {idcode}, configuration is for {config.idcode}")
        if framesize != config.data_size():
            raise FrameError(f"data frame of {framesize} bytes, the {config.kind} describes "
                             f"{config.data_size()}")
        frame.body = _parse_data(body, config)
    return frame


# --- the TCP client -----------------------------------------------------------------------------


class Client:
    """A PDC-side TCP connection to one C37.118 data stream: sends commands, reads frames one at
    a time (by FRAMESIZE), checks them, and keeps the configuration to parse data frames with.

    After a SyncError, a ConnectionClosedError or a FRAMESIZE below 16 the stream is no longer
    aligned on frame boundaries: close the client. Any other CrcError or FrameError consumed
    exactly one frame, so reading can go on."""

    def __init__(self, host: str, port: int, idcode: int, timeout: float = 5.0,
                 version: int = 2, sock: socket.socket | None = None) -> None:
        self.idcode = idcode
        self.timeout = timeout
        self.version = version
        self.sock = sock if sock is not None else socket.create_connection((host, port),
                                                                           timeout=timeout)
        self._buf = bytearray()
        self.config: Config | None = None  # the one data frames are parsed with
        self.configs: dict[str, Config] = {}  # the last of each kind
        self.frames_read = 0

    @classmethod
    def from_socket(cls, sock: socket.socket, idcode: int, timeout: float = 5.0,
                    version: int = 2) -> Client:
        """Wrap an already connected socket (a socketpair end in tests)."""
        return cls("", 0, idcode, timeout=timeout, version=version, sock=sock)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the socket (idempotent)."""
        with contextlib.suppress(OSError):
            self.sock.close()

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are: for malformed or hand-made frames."""
        self.sock.settimeout(self.timeout)
        self.sock.sendall(data)

    def send(self, cmd: int) -> bytes:
        """Send command `cmd` to this stream's IDCODE, time-stamped now (the fraction in the
        stream's TIME_BASE once a configuration is known, else 0); returns the frame sent."""
        now = time.time()
        soc = int(now)
        fracsec = 0
        if self.config is not None and self.config.time_base > 0:
            fracsec = min(int((now - soc) * self.config.time_base), self.config.time_base - 1)
            fracsec = min(fracsec, (1 << 24) - 1)
        frame = command_frame(self.idcode, cmd, soc=soc, fracsec=fracsec, version=self.version)
        self.send_raw(frame)
        return frame

    def _fill(self, size: int, deadline: float) -> None:
        """Receive until the buffer holds `size` bytes, or raise at the deadline or on EOF."""
        while len(self._buf) < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise FrameTimeoutError(f"timed out with {len(self._buf)} of {size} bytes of a "
                                        f"frame received")
            self.sock.settimeout(remaining)
            try:
                chunk = self.sock.recv(max(4096, size - len(self._buf)))
            except TimeoutError as err:
                raise FrameTimeoutError(f"timed out with {len(self._buf)} of {size} bytes of a "
                                        f"frame received") from err
            if not chunk:
                raise ConnectionClosedError(f"connection closed (EOF) with {len(self._buf)} of "
                                            f"{size} bytes of a frame received")
            self._buf += chunk

    def read_frame(self, timeout: float | None = None) -> Frame:
        """Read exactly one frame (SYNC, FRAMESIZE, then the rest), check SYNC and CHK, parse it;
        a configuration frame becomes the one data frames are parsed with (CFG-2 and CFG-3
        always; CFG-1 only while no CFG-2/3 has come, since CFG-1 describes what the PMU can
        do, not what it sends)."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        self._fill(4, deadline)
        if self._buf[0] != SYNC_BYTE:
            raise SyncError(f"first byte {self._buf[0]:#04x}, expected SYNC {SYNC_BYTE:#04x}")
        size = struct.unpack_from(">H", self._buf, 2)[0]
        if size < MIN_FRAME_SIZE:
            raise FrameError(f"FRAMESIZE {size} is below the minimum {MIN_FRAME_SIZE}")
        self._fill(size, deadline)
        raw = bytes(self._buf[:size])
        del self._buf[:size]
        self.frames_read += 1
        frame = parse_frame(raw, self.config)
        if isinstance(frame.body, Config):
            self.configs[frame.kind] = frame.body
            if frame.kind != "cfg1" or self.config is None or self.config.kind == "cfg1":
                self.config = frame.body
        return frame

    def wait_for(self, kind: str, timeout: float | None = None, max_frames: int = 1000) -> Frame:
        """Read frames until one of `kind` arrives (others are parsed and dropped), within
        `timeout` seconds and `max_frames` frames."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        for _ in range(max_frames):
            frame = self.read_frame(max(0.0, deadline - time.monotonic()))
            if frame.kind == kind:
                return frame
        raise FrameTimeoutError(f"no {kind} frame among {max_frames} frames")

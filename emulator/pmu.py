"""The emulator's PMU: an IEEE C37.118.2-2011 server of the plant's phasors (``--pmu``).

C37.118 has no authentication: whoever reaches the port reads the stream and turns it on or
off. The server binds where it is told, loopback by default.

Threads: the paced loop hands each controller sample's values to ``offer`` (one queue put: no
encoding, no client I/O; in real time at the end of the step that measured them, so that the
server works while the loop sleeps); the server's own thread estimates frequency and ROCOF,
encodes the frames and serves every client over non-blocking sockets.
A client that vanishes, sends a malformed or foreign command, or reads too slowly is counted
by reason and dropped or ignored; nothing stops the plant.

The stream: one IDCODE (``--pmu-idcode``), its PMU blocks IDCODE + 1, + 2, ..., each with
the frequency of its station's bus (a block has one FREQ/DFREQ). The Kundur plant's
(``channels``) has two:

- ``AREA1 BUS7`` (IDCODE + 1): voltages V1, V2, V7, V8 and VUPFC (the series converter's
  line-side node), the current IUPFC of tie circuit 7-8 a leaving that node; FREQ/ROCOF of
  bus 7; analogs P78 (MW, both circuits at bus 7), MSE (the series modulation index, pu) and
  UADD (the add-on input the limit let through, pu);
- ``AREA2 BUS9`` (IDCODE + 2): voltages V3, V4, V9; FREQ/ROCOF of bus 9.

A case's (``case_channels``) has one station ``BUSn`` per bus of the declared signal (the
case's bus numbers, a bus once) and, with a UPFC, at the UPFC's bus (after them, or the
same station): its voltage Vn, and at the UPFC's station VUPFC, IUPFC (the UPFC line's
current leaving the series node, conj(S / V) of the line's power S there) and analogs P (the
UPFC line's MW at the series node), MSE and UADD.

Phasors are the network solution's positive-sequence phasors, polar, RMS line-to-neutral
volts and amps (the Kundur plant's buses 1-4 on 20 kV, the rest on 230 kV; a case's on each
bus's base_kv, VUPFC and IUPFC on the UPFC bus's; on the system base); angles in the frame
rotating at the nominal frequency. Frequency is the nominal (60 Hz) plus the bus angle's
change over the last 20 ms sample over 2 pi (WINDOW 20 ms, GRP_DLY 10 ms in CFG-3), ROCOF its
change per second.

Time: SOC/FRACSEC = the epoch (``--pmu-epoch``, by default the UTC instant the paced loop
starts) + plant time, TIME_BASE 1 000 000. The time source is the simulation, not a UTC
clock, so the STAT and time-quality bits say:

- STAT bit 13 (PMU sync) is 1 always: not synchronised to a UTC-traceable source;
- STAT bits 8-6 (PMU time quality) and FRACSEC's message time quality: in real time with
  the default epoch, the bracket of the stamp's error against the wall clock (how far plant
  time lags it: microseconds on a paced loop, a step or more after an overrun re-anchor,
  counted as ``lagging`` beyond 10 ms); otherwise (lockstep, or an epoch of the user's)
  "unknown" (7 and 0xF);
- STAT bits 5-4 (unlocked time) are 11, the longest bracket: the clock never locked;
- data error, trigger, configuration change and data modified bits are 0: the values are the
  model's own, the configuration never changes during a run.

The stream carries the plant's own values: ``--meas-delay`` and the ambient measurement
noise act on the Zenoh measurement frames (the controller's inputs), not on this instrument.
"""

import math
import queue
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from bridge.c37118 import (
    CMD_CFG1,
    CMD_CFG2,
    CMD_CFG3,
    CMD_EXTENDED,
    CMD_HEADER,
    CMD_OFF,
    CMD_ON,
    COMMAND_NAMES,
    PHASOR_CURRENT,
    PHASOR_VOLTAGE,
    TIME_BASE,
    TYPE_CFG1,
    TYPE_CFG2,
    TYPE_COMMAND,
    Block,
    C37FrameError,
    Config,
    DataPacker,
    Phasor,
    Placement,
    StreamSplitter,
    command_of,
    encode_config,
    encode_config3,
    encode_header,
    fracsec_word,
    stamp_parts,
)
from bridge.endpoints import family, format_endpoint, parse_endpoint
from bridge.wire import SAMPLE_TIME_S
from emulator.network import S_BASE_MVA, SERIES_NODE

if TYPE_CHECKING:
    from emulator.case_plant import CasePlant

RATES = (10, 25, 50)
DEFAULT_PORT = 4712
"""The port IEEE C37.118 streams are registered on."""
MAX_CLIENTS = 16
CLIENT_BUFFER_BYTES = 4 << 20
"""A client this far behind is dropped (``slow``): its data would be stale anyway."""
PENDING_SAMPLES = 4096
"""Samples the server thread may fall behind the loop by (more are dropped, counted)."""
POLL_S = 0.02
"""How long the thread waits for a sample before it looks at the sockets: commands are
answered within this while no samples flow (during a run every sample wakes it)."""
CLOSE_FLUSH_S = 2.0
MAX_COMMAND = 1024
"""The largest command frame taken (the extended frame's data is ignored anyway)."""
COMMAND_BUFFER_BYTES = 64 << 10
"""At the end, how long the thread may take to send what is queued."""
LAG_COUNTED_S = 0.01

STATIONS = (
    # station, its frequency bus, its voltage buses (and the UPFC node and circuit on AREA1)
    ("AREA1 BUS7", 7, (1, 2, 7, 8)),
    ("AREA2 BUS9", 9, (3, 4, 9)),
)
ANALOGS = ("P78", "MSE", "UADD")
CASE_ANALOGS = ("P", "MSE", "UADD")
"""A case's UPFC station's analogs: its line's MW at the series node, m_se, the add-on input."""
_KV = {1: 20.0, 2: 20.0, 3: 20.0, 4: 20.0}
_KV_TRANSMISSION = 230.0
NOMINALS_HZ = (50.0, 60.0)
"""The nominal frequencies CFG-2's FNOM can say."""
REJECT_REASONS = ("sync", "size", "type", "crc", "unknown_idcode", "not_command",
                  "unknown_command")


def _rms(kv: float) -> float:
    """RMS line-to-neutral volts of 1 pu on ``kv`` (line-to-line)."""
    return kv * 1e3 / math.sqrt(3.0)


def _volts(bus: int) -> float:
    """RMS line-to-neutral volts of 1 pu at the Kundur plant's ``bus``."""
    return _rms(_KV.get(bus, _KV_TRANSMISSION))


def _amps(s_base_mva: float, kv: float) -> float:
    """RMS amps of 1 pu of current on ``s_base_mva`` at ``kv``."""
    return s_base_mva * 1e6 / (math.sqrt(3.0) * kv * 1e3)


def _voltage(name: str, volts: float) -> Phasor:
    return Phasor(name, PHASOR_VOLTAGE, round(volts * 10))


def _current(name: str, amps: float) -> Phasor:
    return Phasor(name, PHASOR_CURRENT, round(amps * 10))


def _check(idcode: int, rate: int, blocks: int) -> None:
    """The rate and IDCODE a stream of ``blocks`` PMU blocks can have (ValueError)."""
    if rate not in RATES:
        raise ValueError(f"PMU rate must be one of {RATES} frames/s, got {rate}")
    last = 65535 - blocks
    if not 1 <= idcode <= last:
        raise ValueError(f"PMU IDCODE must be 1..{last} (its blocks take the next {blocks}), "
                         f"got {idcode}")


@dataclass(slots=True)
class Sample:
    """What the paced loop already has at a controller sample (``offer``)."""

    plant_us: int
    lag_s: float
    """Wall-clock seconds since the loop began less plant time (NaN: not in real time)."""
    v: np.ndarray
    """The plant's complex voltages (a copy): the Kundur plant's bus vector, a case's
    ports (``CasePlant.port_voltages``)."""
    line: Any
    """What ``Channels.current`` works the UPFC line's current out of, on the server's
    thread: the tie record in force (``TwoAreaPlant.tie_in_force``), or a case's UPFC line's
    complex power at its series node (pu)."""
    p_pu: float
    """The power analog's (P78, or a case's UPFC line's P), pu."""
    m_se: float
    u_applied: float


def circuit_current(v: np.ndarray, tie) -> complex:
    """The current of tie circuit 7-8 a (the UPFC's) leaving its line-side node, pu on 100 MVA
    / 230 kV, from the bus voltages ``v`` and the tie record ``tie``: what a PMU at the UPFC
    measures (the pi section's series and half its charging)."""
    v_out = v[tie["series_out"]]
    return complex(tie["y_a"] * (v_out - v[tie["bus8"]]) + 0.5j * tie["b_a"] * v_out)


def _tie_current(s: Sample) -> complex:
    """The Kundur plant's UPFC circuit current of a sample."""
    return circuit_current(s.v, s.line[0])


def _power_current(node: int, s: Sample) -> complex:
    """A case's UPFC line current leaving the series node (port ``node``): conj(S / V)."""
    return complex((s.line / s.v[node]).conjugate())


@dataclass(frozen=True)
class Channels:
    """Where each block's values come from in the plant's voltages, and their scales."""

    rows: tuple[tuple[int, ...], ...]
    """Per block, the rows of its voltage phasors in ``Sample.v``."""
    scales: tuple[tuple[float, ...], ...]
    """Per block, volts (or amps) of 1 pu for each phasor."""
    freq_rows: tuple[int, ...]
    config: Config
    current: Callable[[Sample], complex]
    """The UPFC line's current (pu) of a sample."""
    line_block: int | None = 0
    """The block that carries that current (its last phasor) and the analogs (None: no
    block does)."""
    s_base_mva: float = S_BASE_MVA


def channels(network, idcode: int, rate: int, has_upfc: bool) -> Channels:
    """The stream's configuration for a two-area network (``emulator.network.Network``)."""
    _check(idcode, rate, len(STATIONS))
    rows, scales, blocks, freq_rows = [], [], [], []
    for i, (station, freq_bus, buses) in enumerate(STATIONS):
        r = [network.index(b) for b in buses]
        s = [_volts(b) for b in buses]
        phasors = [_voltage(f"V{b}", _volts(b)) for b in buses]
        analogs: tuple[str, ...] = ()
        if i == 0:
            if has_upfc:
                r.append(network.index(SERIES_NODE))
                s.append(_volts(SERIES_NODE))
                phasors.append(_voltage("VUPFC", _volts(SERIES_NODE)))
            amps = _amps(S_BASE_MVA, _KV_TRANSMISSION)
            phasors.append(_current("IUPFC" if has_upfc else "I78A", amps))
            s.append(amps)
            analogs = ANALOGS
        rows.append(tuple(r))
        scales.append(tuple(s))
        freq_rows.append(network.index(freq_bus))
        blocks.append(Block(station, idcode + 1 + i, tuple(phasors), analogs,
                            analog_units=(0,) * len(analogs)))
    return Channels(tuple(rows), tuple(scales), tuple(freq_rows),
                    Config(idcode, tuple(blocks), rate), _tie_current)


def station_buses(plant: "CasePlant") -> tuple[int, ...]:
    """A case plant's stations' buses: its declared signal's, then its UPFC's (each once;
    ValueError naming ``--signal`` when there is none)."""
    grid = plant.grid
    buses = tuple(dict.fromkeys((*plant.signal.buses,
                                 *((grid.upfc_bus,) if grid.has_upfc else ()))))
    if not buses:
        raise ValueError(f"--pmu: on case {plant.case.name} the signal {plant.signal.text!r} "
                         "reads no bus and there is no UPFC: a PMU has no bus to stand at. "
                         "Declare a bus signal with --signal (angle:A-B, f:BUS, f:A-B, "
                         "p:BRANCH) or put a UPFC on a branch (--upfc BRANCH)")
    return buses


def case_channels(plant: "CasePlant", idcode: int, rate: int) -> Channels:
    """The stream's configuration for a case's plant (module docstring): station ``BUSn``
    per bus of ``station_buses``, its voltage on the bus's base_kv, the UPFC's station with
    VUPFC, IUPFC and the analogs."""
    case, grid = plant.case, plant.grid
    buses = station_buses(plant)
    _check(idcode, rate, len(buses))
    if case.frequency_hz not in NOMINALS_HZ:
        raise ValueError(f"--pmu: case {case.name} runs at {case.frequency_hz:g} Hz; "
                         f"C37.118's FNOM says {' or '.join(f'{f:g}' for f in NOMINALS_HZ)} Hz")
    rows, scales, blocks = [], [], []
    line_block = None
    for i, bus in enumerate(buses):
        kv = case.bus(bus).base_kv
        if kv <= 0:
            raise ValueError(f"--pmu: bus {bus} of case {case.name} has no base_kv: its "
                             "voltage has no scale in volts")
        r, s, phasors = [grid.port(bus)], [_rms(kv)], [_voltage(f"V{bus}", _rms(kv))]
        analogs: tuple[str, ...] = ()
        if grid.has_upfc and bus == grid.upfc_bus:
            line_block = i
            amps = _amps(case.s_base_mva, kv)
            r.append(int(grid.upfc_ports[1]))
            s += [_rms(kv), amps]
            phasors += [_voltage("VUPFC", _rms(kv)), _current("IUPFC", amps)]
            analogs = CASE_ANALOGS
        rows.append(tuple(r))
        scales.append(tuple(s))
        blocks.append(Block(f"BUS{bus}", idcode + 1 + i, tuple(phasors), analogs,
                            analog_units=(0,) * len(analogs), nominal_hz=case.frequency_hz))
    return Channels(tuple(rows), tuple(scales), tuple(r[0] for r in rows),
                    Config(idcode, tuple(blocks), rate),
                    partial(_power_current, int(grid.upfc_ports[1]) if grid.has_upfc else 0),
                    line_block, case.s_base_mva)


def time_quality(lag_s: float) -> tuple[int, int]:
    """(STAT bits 8-6, FRACSEC message time quality) for a stamp ``lag_s`` off the wall
    clock; NaN: unknown."""
    if not math.isfinite(lag_s):
        return 7, 0xF
    err = abs(lag_s)
    stat = next((c for c, limit in enumerate((1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2), 1)
                 if err < limit), 7)
    message = next((n for n in range(1, 12) if err < 10.0 ** (n - 10)), 0xF)
    return stat, message


_STAT_NOT_SYNCED = 1 << 13 | 0b11 << 4
"""PMU sync bit 13 (not synchronised) and unlocked time 11 (> 1000 s: never locked)."""


@dataclass
class PmuCounts:
    """What the server did, for the stats file."""

    clients_accepted: int = 0
    clients_refused: int = 0
    """Beyond MAX_CLIENTS."""
    clients_closed: int = 0
    accept_errors: int = 0
    clients_dropped: dict[str, int] = field(default_factory=lambda: {"reset": 0, "slow": 0})
    frames_sent: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("data", "header", "cfg1", "cfg2", "cfg3"), 0))
    commands: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        COMMAND_NAMES.values(), 0))
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))
    samples_offered: int = 0
    samples_dropped: int = 0
    lagging: int = 0
    """Data frames stamped more than LAG_COUNTED_S off the wall clock (real time)."""
    error: str | None = None
    """What stopped the server thread, if anything did."""


@dataclass
class _Client:
    sock: socket.socket
    peer: str
    splitter: StreamSplitter = field(default_factory=StreamSplitter)
    out: bytearray = field(default_factory=bytearray)
    streaming: bool = False
    waiting: bool = False
    """The selector watches for room to write (some of ``out`` is left)."""


class PmuServer:
    """Serves the stream to any number of clients (up to MAX_CLIENTS) from its own thread."""

    def __init__(self, address: str, chans: Channels, realtime: bool,
                 epoch_us: int | None = None, header: str = "") -> None:
        self.host, self.port = parse_endpoint(address, "tcp")
        self.chans = chans
        self.config = chans.config
        self.realtime = realtime
        self.epoch_us = epoch_us
        self.own_epoch = epoch_us is None
        """The epoch is the loop's UTC start: the stamps' error against UTC is known."""
        self.header = header
        self.period_us = TIME_BASE // self.config.rate
        self._packer = DataPacker(self.config)
        self._pending: queue.SimpleQueue[Sample | None] = queue.SimpleQueue()
        """The loop's samples (None: close), the server thread's wake-up: a put cost the
        loop ~15 us after its sleep, a socket-pair byte ~25 us (measured on this VM)."""
        self._clients: dict[int, _Client] = {}
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._freq_state = [(math.nan, b.nominal_hz, -1) for b in self.config.blocks]
        self.counts = PmuCounts()

    @property
    def address(self) -> str:
        """Where it listens, ``tcp/HOST:PORT`` (the port bound once started)."""
        return format_endpoint("tcp", self.host, self.port)

    # --- the loop's side ---------------------------------------------------------------
    def start(self) -> None:
        """Bind and serve (ValueError when the address cannot be bound)."""
        sock = socket.socket(family(self.host), socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise ValueError(f"PMU: cannot listen on {self.address}: {exc.strerror}") from exc
        sock.listen(MAX_CLIENTS)
        sock.setblocking(False)
        self.port = sock.getsockname()[1]
        self._listener = sock
        self._selector = selectors.DefaultSelector()
        self._selector.register(sock, selectors.EVENT_READ, "accept")
        self._thread = threading.Thread(target=self._serve, name="pmu", daemon=True)
        self._thread.start()

    def anchor(self, epoch_us: int) -> None:
        """The paced loop starts now: plant time 0 is ``epoch_us`` unless one was given."""
        if self.epoch_us is None:
            self.epoch_us = epoch_us

    def stamp_us(self, plant_time: float) -> int:
        """The C37.118 timestamp (microseconds since 1970) of plant instant ``plant_time``."""
        return (self.epoch_us or 0) + round(plant_time * 1e6)

    def offer(self, sample: Sample) -> None:
        """Hand one controller sample to the server thread (cheap: no encoding here)."""
        self.counts.samples_offered += 1
        if self._pending.qsize() >= PENDING_SAMPLES:
            self.counts.samples_dropped += 1
            return
        self._pending.put(sample)

    def close(self) -> None:
        """Send what is queued (up to CLOSE_FLUSH_S), then close every socket."""
        if self._thread is not None:
            self._pending.put(None)
            self._thread.join(CLOSE_FLUSH_S + 1.0)

    def counters(self) -> dict:
        c = asdict(self.counts)
        return {"address": self.address, "idcode": self.config.idcode,
                "rate": self.config.rate, "epoch_us": self.epoch_us,
                "clients_now": len(self._clients), **c,
                "rejected_total": sum(c["rejected"].values())}

    # --- the server thread ---------------------------------------------------------------
    def _serve(self) -> None:
        try:
            while self._publish_pending():
                pass
            self._flush_all(time.monotonic() + CLOSE_FLUSH_S)
        except Exception as exc:  # the PMU may fail; the plant runs on
            self.counts.error = f"{type(exc).__name__}: {exc}"
            print(f"emulator: PMU server stopped: {self.counts.error}", flush=True)
        finally:
            for client in list(self._clients.values()):
                self._drop(client, None)
            if self._listener is not None:
                self._listener.close()
            self._selector.close()

    def _ready(self, key: selectors.SelectorKey, events: int) -> None:
        if key.data == "accept":
            self._accept()
        else:
            client = key.data
            if events & selectors.EVENT_READ:
                self._read(client)
            if events & selectors.EVENT_WRITE and client.sock.fileno() in self._clients:
                self._send(client)

    def _accept(self) -> None:
        assert self._listener is not None, "started"
        try:
            sock, peer = self._listener.accept()
        except BlockingIOError:
            return
        except OSError:  # aborted before accepted, out of descriptors: the next one may do
            self.counts.accept_errors += 1
            return
        if len(self._clients) >= MAX_CLIENTS:
            self.counts.clients_refused += 1
            sock.close()
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = _Client(sock, f"{peer[0]}:{peer[1]}",
                         StreamSplitter(limit=COMMAND_BUFFER_BYTES, max_frame=MAX_COMMAND))
        self._clients[sock.fileno()] = client
        self._selector.register(sock, selectors.EVENT_READ, client)
        self.counts.clients_accepted += 1

    def _read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            self._drop(client, "reset")
            return
        if not data:
            self.counts.clients_closed += 1
            self._drop(client, None)
            return
        client.splitter.feed(data)
        for item in client.splitter.frames():
            if isinstance(item, C37FrameError):
                self.counts.rejected[item.reason] += 1
            elif item.ftype != TYPE_COMMAND:
                self.counts.rejected["not_command"] += 1
            elif item.idcode != self.config.idcode:
                self.counts.rejected["unknown_idcode"] += 1
            else:
                self._command(client, item)

    def _command(self, client: _Client, received) -> None:
        try:
            cmd = command_of(received)
        except C37FrameError as exc:
            self.counts.rejected[exc.reason] += 1
            return
        name = COMMAND_NAMES.get(cmd)
        if name is None:
            self.counts.rejected["unknown_command"] += 1
            return
        self.counts.commands[name] += 1
        if cmd == CMD_ON:
            client.streaming = True
        elif cmd == CMD_OFF:
            client.streaming = False
        elif cmd != CMD_EXTENDED:  # an extended frame carries nothing for this PMU
            self._queue(client, self._reply(cmd), {CMD_HEADER: "header", CMD_CFG1: "cfg1",
                                                   CMD_CFG2: "cfg2", CMD_CFG3: "cfg3"}[cmd])

    def _reply(self, cmd: int) -> bytes:
        soc, fraction = stamp_parts(time.time_ns() // 1000)
        fracsec = fracsec_word(fraction, 0xF)  # stamped by the host clock: quality unknown
        idcode = self.config.idcode
        if cmd == CMD_HEADER:
            return encode_header(idcode, self.header, soc, fracsec)
        if cmd == CMD_CFG3:
            window = round(SAMPLE_TIME_S * 1e6)
            return encode_config3(self.config, soc, fracsec,
                                  tuple(Placement(window_us=window, group_delay_us=window // 2)
                                        for _ in self.config.blocks))
        return encode_config(self.config, soc, fracsec, TYPE_CFG1 if cmd == CMD_CFG1 else TYPE_CFG2)

    def _poll_sockets(self) -> None:
        for key, events in self._selector.select(timeout=0):
            self._ready(key, events)

    def _publish_pending(self) -> bool:
        """The sockets' news (connections, commands: a client's "turn on" is taken before
        the first sample that it asks for), then the data frames of the samples the loop
        handed over, waiting up to POLL_S for the first; False once the loop closed."""
        try:
            sample = self._pending.get(timeout=POLL_S)
        except queue.Empty:
            self._poll_sockets()
            return True
        self._poll_sockets()
        while sample is not None:
            self._publish(sample)
            try:
                sample = self._pending.get_nowait()
            except queue.Empty:
                return True
        return False

    def _publish(self, sample: Sample) -> None:
        values = self._values(sample)
        if sample.plant_us % self.period_us:
            return  # between two frames of a slower rate (the estimate still moved on)
        streaming = [c for c in self._clients.values() if c.streaming]
        if not streaming:
            return
        stat_q, message_q = self._quality(sample.lag_s)
        stat = _STAT_NOT_SYNCED | stat_q << 6
        soc, fraction = stamp_parts(self.stamp_us(sample.plant_us / 1e6))
        data = self._packer.pack(soc, fracsec_word(fraction, message_q),
                                 tuple(stat if v is None else v for v in values))
        for client in streaming:
            self._queue(client, data, "data")

    def _quality(self, lag_s: float) -> tuple[int, int]:
        if not (self.realtime and self.own_epoch):
            return time_quality(math.nan)
        if abs(lag_s) > LAG_COUNTED_S:
            self.counts.lagging += 1
        return time_quality(lag_s)

    def _values(self, s: Sample) -> list:
        """The data frame's values after STAT (None marks each block's STAT), with this
        sample's step of the frequency estimates."""
        out: list = []
        ch = self.chans
        for i, rows in enumerate(ch.rows):
            out.append(None)
            for row, scale in zip(rows, ch.scales[i], strict=False):
                v = s.v[row]
                out += (abs(v) * scale, math.atan2(v.imag, v.real))
            if i == ch.line_block:
                current = ch.current(s)
                out += (abs(current) * ch.scales[i][-1], math.atan2(current.imag, current.real))
            out += self._frequency(i, s)
            if i == ch.line_block:
                out += (s.p_pu * ch.s_base_mva, s.m_se, s.u_applied)
        return out

    def _frequency(self, i: int, s: Sample) -> tuple[float, float]:
        v = s.v[self.chans.freq_rows[i]]
        angle = math.atan2(v.imag, v.real)
        nominal = self.config.blocks[i].nominal_hz
        last_angle, last_freq, last_us = self._freq_state[i]
        if last_us < 0 or s.plant_us <= last_us:
            freq, rocof = nominal, 0.0
        else:
            dt = (s.plant_us - last_us) / 1e6
            step = (angle - last_angle + math.pi) % (2 * math.pi) - math.pi
            freq = nominal + step / (2 * math.pi * dt)
            rocof = (freq - last_freq) / dt
        self._freq_state[i] = (angle, freq, s.plant_us)
        return freq, rocof

    def _queue(self, client: _Client, data: bytes, kind: str) -> None:
        client.out += data
        self.counts.frames_sent[kind] += 1
        if len(client.out) > CLIENT_BUFFER_BYTES:
            self._drop(client, "slow")
            return
        self._send(client)

    def _send(self, client: _Client) -> None:
        """What the socket takes now; the selector watches for room only while some is left
        (a modify per frame was two system calls per client)."""
        try:
            sent = client.sock.send(client.out)
        except BlockingIOError:
            sent = 0
        except OSError:
            self._drop(client, "reset")
            return
        del client.out[:sent]
        if bool(client.out) != client.waiting:
            client.waiting = bool(client.out)
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if client.waiting else 0)
            self._selector.modify(client.sock, events, client)

    def _flush_all(self, until: float) -> None:
        """At the end: what each client still has queued, for at most until - now."""
        while time.monotonic() < until:
            behind = [c for c in self._clients.values() if c.out]
            if not behind:
                return
            for client in behind:
                self._send(client)
            time.sleep(0.01)

    def _drop(self, client: _Client, reason: str | None) -> None:
        if self._clients.pop(client.sock.fileno(), None) is None:
            return
        if reason is not None:
            self.counts.clients_dropped[reason] += 1
        self._selector.unregister(client.sock)
        client.sock.close()

"""Raw UDP I/O in the GTNET-SKT style: one datagram a controller sample each way, in the
user's layout (``bridge.udp_layout``).

Either process may speak it (``--udp-layout FILE --udp-listen udp/HOST:PORT --udp-send
udp/HOST:PORT``): the emulator sends its measurements and takes its add-on input, the
controller takes the measurements and sends its control. Off by default; a listening address
off loopback draws a warning: raw UDP has no authentication, anyone who can reach the port
can actuate the plant.

A receive thread decodes each datagram and keeps the newest (and, for a side that samples on
them, queues every one); a datagram that does not fit the layout is counted by reason and
dropped. A lost datagram
is simply not there: the emulator holds the last input, then its watchdog returns the add-on
input to 0.
"""

import queue
import socket
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from bridge.endpoints import family, parse_endpoint
from bridge.udp_layout import REJECT_REASONS, DatagramError, Layout

CONTROLLER_SIGNALS = ("sample", "time", "y", "y_ref", "u_applied")
"""What a measurement datagram may carry besides the plant's outputs by name: the sample
counter, plant time, and the add-on's inputs (``bridge.wire``'s first three values)."""
PLANT_SIGNALS = ("sample", "u")
"""What a control datagram carries: the sample it answers and the add-on input."""
RECEIVE_BYTES = 65536


@dataclass(kw_only=True)
class UdpOptions:
    """A process's UDP flags (each field named as its flag)."""

    udp_layout: Path | None = None
    """Raw UDP I/O in this layout: the datagrams' values and their order."""
    udp_listen: str | None = None
    udp_send: str | None = None

    def requested(self) -> bool:
        """Whether the flags ask for UDP I/O: all three, or none (ValueError for some but
        not all)."""
        given = [v is not None for v in (self.udp_layout, self.udp_listen, self.udp_send)]
        if any(given) and not all(given):
            raise ValueError("UDP I/O needs --udp-layout, --udp-listen and --udp-send")
        return all(given)


@dataclass
class Received:
    values: dict[str, float]
    arrived_ns: int


@dataclass
class UdpLink:
    """One side's socket: datagrams of ``outgoing`` to ``send_to``, of ``incoming`` heard on
    ``listen``."""

    incoming: Layout
    outgoing: Layout
    listen: str
    send_to: str
    keep_all: bool = False
    """Queue every datagram (a side that samples on each) besides keeping the newest."""
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        (*REJECT_REASONS, "range", "unknown_answer"), 0))
    """By reason: the layout's (size, nonfinite) and the receiver's own checks."""
    received: int = 0
    sent: int = 0
    send_errors: int = 0
    newest: Received | None = None
    queue: "queue.SimpleQueue[Received]" = field(default_factory=queue.SimpleQueue)
    arrived: threading.Event = field(default_factory=threading.Event)
    _taken: bool = True
    target: tuple[str, int] = ("", 0)
    port: int = 0
    """The port bound (the one asked for, or the system's pick for 0)."""
    _sock: socket.socket | None = None
    _thread: threading.Thread | None = None
    _closing: bool = False
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def start(self) -> None:
        """Bind and receive (ValueError when the address cannot be bound)."""
        host, port = parse_endpoint(self.listen, "udp")
        self.target = parse_endpoint(self.send_to, "udp")
        if family(host) != family(self.target[0]):
            raise ValueError(f"UDP: {self.listen} and {self.send_to} are of different address "
                             f"families (IPv4 and IPv6): one socket sends and receives")
        sock = socket.socket(family(host), socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            raise ValueError(f"UDP: cannot listen on {self.listen}: {exc.strerror}") from exc
        sock.settimeout(0.2)
        self._sock = sock
        self.port = sock.getsockname()[1]
        self._thread = threading.Thread(target=self._receive, name="udp", daemon=True)
        self._thread.start()

    def send(self, values: Mapping[str, float]) -> None:
        """One datagram of ``values`` (a send the network refuses is counted, not raised: a
        peer not listening yet is a lost datagram)."""
        assert self._sock is not None, "started"
        try:
            self._sock.sendto(self.outgoing.pack(values), self.target)
            self.sent += 1
        except (OSError, ValueError):  # refused, or a value the layout cannot carry (NaN)
            self.send_errors += 1

    def take(self) -> Received | None:
        """The newest datagram if not taken yet, else None."""
        with self._lock:
            if self._taken:
                return None
            self._taken = True
            return self.newest

    def _receive(self) -> None:
        assert self._sock is not None, "started"
        while not self._closing:
            try:
                data = self._sock.recv(RECEIVE_BYTES)
            except TimeoutError:
                continue
            except OSError:
                return  # closed
            try:
                values = self.incoming.unpack(data)
            except DatagramError as exc:
                self.rejected[exc.reason] += 1
                continue
            got = Received(values, time.monotonic_ns())
            with self._lock:
                self.newest, self._taken = got, False
                self.received += 1
            if self.keep_all:
                self.queue.put(got)
            self.arrived.set()

    def close(self) -> None:
        self._closing = True
        if self._thread is not None:
            self._thread.join(1.0)
        if self._sock is not None:
            self._sock.close()

    def counters(self) -> dict:
        return {"listen": self.listen, "send_to": self.send_to, "received": self.received,
                "sent": self.sent, "send_errors": self.send_errors,
                "rejected": dict(self.rejected),
                "rejected_total": sum(self.rejected.values()),
                "incoming": list(self.incoming.names), "outgoing": list(self.outgoing.names)}

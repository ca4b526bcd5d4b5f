"""Zenoh session setup in one place (the keys measured to work on this machine:
docs/ARCHITECTURE.md, Sessions).

Peer mode with explicit TCP endpoints on loopback and multicast scouting off by default;
``--connect/--listen`` for other hosts, ``--zenoh-mode client`` to a router, a json5 file for
anything else. Zenoh's low-latency unicast transport (with its QoS off, as it requires) on
every session: it must be on at both ends of a link, and here every session is opened by this
module (measured: loopback round trip p50 88 -> 46 us, HIL loop latency p50 1.05 -> 0.70 ms).
Measurements and controls are small and periodic: published express, with the real-time
priority and DROP congestion control (both act only in Zenoh's queued transport, with QoS on).

The low-latency transport has no queue: ``put()`` writes the socket in the caller's thread
(zenoh ``unicast/lowlatency/link.rs``: ``block_in_place`` around ``write_all``), so no
congestion control is ever consulted and a TCP link that stops acknowledging blocks ``put()``
once the socket's send buffer is full. Hence every TCP and TLS link gets a send buffer large
enough to hold a whole lease of the emulator's stream (``SEND_BUFFER_BYTES``).
"""

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from bridge.security import Security

DEFAULT_PORT = 7447
SEND_BUFFER_BYTES = 4 * 1024 * 1024
"""SO_SNDBUF of TCP and TLS links (Linux grants twice this, at most 2 * net.core.wmem_max;
4 MiB is also the most its autotuning may grow a socket to). Autotuned, the emulator's
socket held 69 kB: in a 0.5 s blackout (no ACK coming back) it was full 65-85 ms in, and
``put()`` then blocked until the first retransmission after the blackout was acknowledged,
567-615 ms. Unacknowledged, the stream takes ~1 MB/s of buffer until the first
retransmission timeout, then ~210 kB/s: 8 MB outlasts the 10 s lease, after which Zenoh
closes the link and a put no longer waits on it (measured: 2.2 MB queued in a 14 s
blackout, no put over 8 ms). The lease cannot free a put already blocked (closing the link
first writes a Close message under the lock the blocked write holds). With the default
wmem_max (212 992) the buffer is 416 kB: full 1.7 s into a 2.5 s blackout, a put then
blocked 1.4 s."""


@dataclass(frozen=True)
class SessionOptions:
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: Path | None = None
    extra: dict = field(default_factory=dict)
    security: Security | None = None
    """Authentication, access control, TLS (bridge.security); its repr shows no secret."""

    def config(self) -> zenoh.Config:
        """The zenoh.Config: the file's content (if any), then our keys on top."""
        if self.mode not in ("peer", "client"):
            raise ValueError(f"zenoh mode must be peer or client, got {self.mode!r}")
        if self.config_file is not None:
            try:
                config = zenoh.Config.from_file(str(self.config_file))
            except Exception as exc:  # zenoh raises its own ZError for parse failures
                raise ValueError(f"zenoh config {self.config_file}: {exc}") from None
        else:
            config = zenoh.Config()
        config.insert_json5("mode", json.dumps(self.mode))
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        config.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        config.insert_json5("transport/unicast/lowlatency", "true")
        config.insert_json5("transport/unicast/qos/enabled", "false")
        for protocol in ("tcp", "tls"):
            config.insert_json5(f"transport/link/{protocol}/so_sndbuf", str(SEND_BUFFER_BYTES))
        for key, value in self.extra.items():
            config.insert_json5(key, json.dumps(value))
        return config


def add_session_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer",
                       help="peer (default) or client of a router")
    group.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    group.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to connect to (repeatable)")
    group.add_argument("--zenoh-config", type=Path, help="a json5 zenoh config file")


def options_from_args(args: argparse.Namespace, default_listen: tuple[str, ...] = (),
                      default_connect: tuple[str, ...] = ()) -> SessionOptions:
    listen = tuple(args.listen) or (() if args.connect else default_listen)
    connect = tuple(args.connect) or (() if args.listen else default_connect)
    return SessionOptions(args.zenoh_mode, listen, connect, args.zenoh_config)


def open_session(options: SessionOptions) -> zenoh.Session:
    """Open a session; a bind or connect failure is a ValueError naming the endpoints."""
    try:
        if options.security is not None:
            options.security.check_topology(options.mode, options.listen, options.connect)
            return options.security.open(options.config())
        return zenoh.open(options.config())
    except zenoh.ZError as exc:
        raise ValueError(f"cannot open the zenoh session (listen {list(options.listen)}, "
                         f"connect {list(options.connect)}): {exc}") from None


def realtime_publisher(session: zenoh.Session, key: str,
                       lossless: bool = False) -> zenoh.Publisher:
    """Express, real-time priority, drop under congestion: in real time a late frame is a
    useless frame. ``lossless`` (lockstep) blocks instead: there every frame is waited for.
    Both act only on a link with Zenoh's queued transport (a peer without the low-latency
    one): on the low-latency transport ``put()`` writes the socket (``SEND_BUFFER_BYTES``)."""
    congestion = zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP
    return session.declare_publisher(key, express=True, priority=zenoh.Priority.REAL_TIME,
                                     congestion_control=congestion)

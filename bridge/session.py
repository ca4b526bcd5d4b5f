"""Zenoh session setup in one place (the keys measured to work on this machine:
docs/ARCHITECTURE.md, Sessions).

Peer mode with explicit TCP endpoints on loopback and multicast scouting off by default;
``--connect/--listen`` for other hosts, ``--zenoh-mode client`` to a router, a json5 file for
anything else. Zenoh's low-latency unicast transport (with its QoS off, as it requires) on
every session: it must be on at both ends of a link, and here every session is opened by this
module (measured: loopback round trip p50 88 -> 46 us, HIL loop latency p50 1.05 -> 0.70 ms).
Measurements and controls are small and periodic: published express, dropped rather than
blocked under congestion (the real-time priority takes effect only where QoS is on).
"""

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from bridge.security import Security

DEFAULT_PORT = 7447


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
    useless frame. ``lossless`` (lockstep) blocks instead: there every frame is waited for."""
    congestion = zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP
    return session.declare_publisher(key, express=True, priority=zenoh.Priority.REAL_TIME,
                                     congestion_control=congestion)

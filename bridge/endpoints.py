"""Addresses of the standard interfaces, written as Zenoh writes its endpoints:
``tcp/HOST:PORT`` (C37.118) and ``udp/HOST:PORT`` (raw UDP); an IPv6 literal in brackets,
``tcp/[::1]:PORT``."""

import ipaddress
import socket


def parse_endpoint(text: str, scheme: str) -> tuple[str, int]:
    """(host, port) of ``SCHEME/HOST:PORT`` (an IPv6 host without its brackets); port 0 lets
    a listener take any free one."""
    given, _, rest = text.partition("/")
    host, _, port = rest.rpartition(":")
    bracketed = host.startswith("[") and host.endswith("]")
    if bracketed:
        host = host[1:-1]
    if (given != scheme or not host or not port.isdigit() or not 0 <= int(port) < 65536
            or bracketed != (":" in host) or (bracketed and not _is_ipv6(host))):
        raise ValueError(f"expected {scheme}/HOST:PORT (IPv6: {scheme}/[ADDRESS]:PORT), "
                         f"got {text!r}")
    return host, int(port)


def _is_ipv6(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).version == 6
    except ValueError:
        return False


def format_endpoint(scheme: str, host: str, port: int) -> str:
    """``SCHEME/HOST:PORT``, the inverse of ``parse_endpoint``."""
    return f"{scheme}/[{host}]:{port}" if ":" in host else f"{scheme}/{host}:{port}"


def family(host: str) -> socket.AddressFamily:
    """The socket family of a parsed host: IPv6 for an IPv6 literal, else IPv4 (a name is
    resolved as IPv4, as before IPv6 endpoints)."""
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def is_loopback(host: str) -> bool:
    if host == "localhost" or host.startswith("127."):
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    mapped = getattr(address, "ipv4_mapped", None)  # ::ffff:127.0.0.1
    return address.is_loopback or (mapped is not None and mapped.is_loopback)


def exposure(host: str, protocol: str) -> str:
    """What to say of a listener on ``host``: nothing on loopback, else that ``protocol``
    has no authentication."""
    if is_loopback(host):
        return ""
    return (f"; not loopback: {protocol} has no authentication, anyone who reaches the port "
            f"can read and command it")

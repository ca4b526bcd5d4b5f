"""Addresses of the standard interfaces, written as Zenoh writes its endpoints:
``tcp/HOST:PORT`` (C37.118) and ``udp/HOST:PORT`` (raw UDP)."""


def parse_endpoint(text: str, scheme: str) -> tuple[str, int]:
    """(host, port) of ``SCHEME/HOST:PORT``; port 0 lets a listener take any free one."""
    given, _, rest = text.partition("/")
    host, _, port = rest.rpartition(":")
    if given != scheme or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"expected {scheme}/HOST:PORT, got {text!r}")
    return host, int(port)


def is_loopback(host: str) -> bool:
    return host == "localhost" or host.startswith("127.") or host == "::1"


def exposure(host: str, protocol: str) -> str:
    """What to say of a listener on ``host``: nothing on loopback, else that ``protocol``
    has no authentication."""
    if is_loopback(host):
        return ""
    return (f"; not loopback: {protocol} has no authentication, anyone who reaches the port "
            f"can read and command it")

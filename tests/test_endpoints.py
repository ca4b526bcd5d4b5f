"""Endpoints ``tcp/HOST:PORT`` and ``udp/HOST:PORT``: IPv6 literals in brackets, written back
the same way, and a raw UDP link and the PMU with its PDC input over IPv6 loopback."""

import math
import socket
import time

import numpy as np
import pytest
from conftest import needs_ipv6

from bridge.endpoints import format_endpoint, is_loopback, parse_endpoint
from bridge.udp_layout import Layout
from bridge.udp_link import UdpLink


@pytest.mark.parametrize(("text", "scheme", "expected"), [
    ("tcp/127.0.0.1:4712", "tcp", ("127.0.0.1", 4712)),
    ("udp/0.0.0.0:0", "udp", ("0.0.0.0", 0)),
    ("tcp/localhost:65535", "tcp", ("localhost", 65535)),
    ("tcp/[::1]:4712", "tcp", ("::1", 4712)),
    ("udp/[::]:0", "udp", ("::", 0)),
    ("udp/[fe80::1%eth0]:5000", "udp", ("fe80::1%eth0", 5000)),
    ("tcp/[::ffff:127.0.0.1]:1", "tcp", ("::ffff:127.0.0.1", 1)),
])
def test_an_endpoint_parses_and_is_written_back_the_same(text, scheme, expected):
    assert parse_endpoint(text, scheme) == expected
    assert format_endpoint(scheme, *expected) == text


@pytest.mark.parametrize(("text", "scheme"), [
    ("tcp/::1:4712", "tcp"),  # an IPv6 literal needs its brackets
    ("tcp/[127.0.0.1]:4712", "tcp"),
    ("tcp/[::1]", "tcp"),
    ("tcp/[]:4712", "tcp"),
    ("tcp/[not:an:address]:4712", "tcp"),
    ("tcp/[::1]x:4712", "tcp"),
    ("udp/[::1]:4712", "tcp"),
    ("tcp/127.0.0.1:65536", "tcp"),
    ("tcp/127.0.0.1:", "tcp"),
    ("tcp/:4712", "tcp"),
    ("127.0.0.1:4712", "tcp"),
])
def test_a_bad_endpoint_is_refused_with_the_form_expected(text, scheme):
    with pytest.raises(ValueError, match=rf"expected {scheme}/HOST:PORT \(IPv6: "
                                         rf"{scheme}/\[ADDRESS\]:PORT\)"):
        parse_endpoint(text, scheme)


@pytest.mark.parametrize(("host", "loopback"), [
    ("127.0.0.1", True), ("127.1.2.3", True), ("localhost", True), ("::1", True),
    ("0:0:0:0:0:0:0:1", True), ("::ffff:127.0.0.1", True), ("0.0.0.0", False),
    ("::", False), ("192.168.1.5", False), ("fe80::1", False), ("example.org", False),
])
def test_loopback_in_either_family(host, loopback):
    assert is_loopback(host) == loopback


def _free_udp6_ports(n: int) -> list[int]:
    sockets = [socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in sockets:
            s.bind(("::1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


@needs_ipv6
def test_a_udp_link_over_ipv6_loopback():
    layout = Layout(("sample", "u"), ("int", "float"), "to_plant")
    a_port, b_port = _free_udp6_ports(2)
    a = UdpLink(layout, layout, f"udp/[::1]:{a_port}", f"udp/[::1]:{b_port}")
    b = UdpLink(layout, layout, f"udp/[::1]:{b_port}", f"udp/[::1]:{a_port}")
    a.start()
    b.start()
    try:
        for sender, receiver, sample in ((a, b, 1), (b, a, 2)):
            until = time.monotonic() + 5
            got = None
            while got is None and time.monotonic() < until:
                sender.send({"sample": sample, "u": 0.25})
                receiver.arrived.wait(0.2)
                got = receiver.take()
            assert got is not None and got.values == {"sample": sample, "u": 0.25}
    finally:
        a.close()
        b.close()
    assert a.send_errors == b.send_errors == 0


def test_a_udp_link_across_address_families_is_refused():
    layout = Layout(("sample", "u"), ("int", "float"), "to_plant")
    link = UdpLink(layout, layout, "udp/[::1]:0", "udp/127.0.0.1:5000")
    with pytest.raises(ValueError, match="different address families"):
        link.start()


@needs_ipv6
def test_the_pmu_and_its_pdc_input_over_ipv6_loopback():
    from controller.pdc import PdcInput
    from emulator.pmu import PmuServer, Sample, channels
    from emulator.scenarios import load_scenario
    from emulator.two_area import TwoAreaPlant

    scenario = load_scenario("I-A")
    plant = TwoAreaPlant(scenario.condition, "pi+st", 1e-3, events=scenario.events)
    plant.measurement()
    chans = channels(plant.network, 7, 50, plant.has_upfc)
    server = PmuServer("tcp/[::1]:0", chans, realtime=False, epoch_us=1_700_000_000 * 10**6)
    server.start()
    assert server.address == f"tcp/[::1]:{server.port}" == server.counters()["address"]
    source = PdcInput(server.address, "P78", 0.01, "UADD", 7)
    try:
        source.open(10.0, lambda: False)
        time.sleep(0.2)  # the ON before the samples
        samples: list = []
        until = time.monotonic() + 10
        k = 0
        while len(samples) < 2 and time.monotonic() < until:
            server.offer(Sample(k * 20_000, math.nan, plant.v_bus.copy(), plant.tie_in_force,
                                4.0, 0.5, 0.0))
            k += 1
            samples += source.samples(0.2)
    finally:
        source.close()
        server.close()
    assert len(samples) >= 2 and np.isfinite(samples[0].values[0])

"""Child program of the round-trip yardstick: a UDP echo on loopback that prints its port,
then answers COUNT datagrams (or gives up after 30 s without one).

``python -m tools.harness.udp_echo COUNT``."""

import socket
import sys


def main(argv: list[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        print(sock.getsockname()[1], flush=True)
        sock.settimeout(30)
        for _ in range(int(argv[0])):
            data, peer = sock.recvfrom(128)
            sock.sendto(data, peer)


if __name__ == "__main__":
    main(sys.argv[1:])

"""Child program of the round-trip yardstick: a Zenoh echo that listens on ENDPOINT and
answers COUNT pings with the real-time publisher the HIL processes use.

``python -m tools.harness.zenoh_echo COUNT ENDPOINT``."""

import sys

from bridge.session import SessionOptions, open_session, realtime_publisher


def main(argv: list[str]) -> None:
    with open_session(SessionOptions(listen=(argv[1],))) as session:
        pong = realtime_publisher(session, "pingpong/pong")
        sub = session.declare_subscriber("pingpong/ping")
        print("ready", flush=True)
        for _ in range(int(argv[0])):
            sample = sub.recv()
            pong.put(sample.payload.to_bytes())


if __name__ == "__main__":
    main(sys.argv[1:])

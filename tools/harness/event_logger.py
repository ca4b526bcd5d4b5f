"""Child program of the lossy-network tests: log the emulator's events (code, send and
receive times, plant time, value) until its stop event or LIMIT seconds, then print them as
JSON. It prints "ready" once the emulator's liveliness token is seen.

``python -m tools.harness.event_logger PREFIX ENDPOINT LIMIT_S``."""

import json
import sys
import threading
import time

import zenoh

from bridge.session import SessionOptions, open_session
from bridge.wire import EVENT_STOP, KIND_EVENT, Keys, parse


def main(argv: list[str]) -> None:
    prefix, endpoint, limit = argv[0], argv[1], float(argv[2])
    keys = Keys(prefix)
    events: list[tuple] = []
    seen, stop = threading.Event(), threading.Event()

    def on_event(sample: zenoh.Sample) -> None:
        frame = parse(sample.payload.to_bytes(), KIND_EVENT)
        events.append((frame.code, frame.send_ns, time.monotonic_ns(), frame.plant_time,
                       frame.value))
        if frame.code == EVENT_STOP:
            stop.set()

    with open_session(SessionOptions(connect=(endpoint,))) as session:
        sub = session.declare_subscriber(keys.event, on_event)
        alive = session.liveliness().declare_subscriber(keys.alive("emulator"),
                                                        lambda _s: seen.set(), history=True)
        if seen.wait(limit):
            print("ready", flush=True)
            stop.wait(limit)
        sub.undeclare()
        alive.undeclare()
    print(json.dumps(events), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

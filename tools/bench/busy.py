"""Child program of the HIL benchmark: keep one CPU busy for a bounded time.

``python -m tools.bench.busy CPU SECONDS``."""

import os
import sys
import time


def main(argv: list[str]) -> None:
    cpu, seconds = int(argv[0]), float(argv[1])
    os.sched_setaffinity(0, {cpu})
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


if __name__ == "__main__":
    main(sys.argv[1:])

"""Child program of the platform-floor benchmark: a bare paced loop with nothing to do, how
late its wake-ups are (JSON on stdout).

``python -m tools.bench.floor PRIORITY CPU PERIOD_S COUNT``."""

import json
import sys

import numpy as np

from bridge.clock import PacingClock, prepare_loop, realtime_setup


def main(argv: list[str]) -> None:
    priority, cpu, period_s, count = int(argv[0]), int(argv[1]), float(argv[2]), int(argv[3])
    warnings = realtime_setup(priority, cpu, False)
    prepare_loop()
    clock = PacingClock(period_s)
    clock.start()
    late = np.array([clock.wait() for _ in range(count)]) / 1e3
    print(json.dumps({"warnings": warnings, "late_us": late.tolist()}))


if __name__ == "__main__":
    main(sys.argv[1:])

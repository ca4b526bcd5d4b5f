"""The platform-floor benchmark: ``platform_floor`` runs this module's child program, a bare
paced loop with nothing to do, and reports how late its wake-ups are (JSON on stdout).

``python -m tools.bench.floor PRIORITY CPU PERIOD_S COUNT``."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from bridge.clock import PacingClock, prepare_loop, realtime_setup

RT_PRIORITY = 80
FLOOR_LATE_US = 500.0
"""A bare loop's wake-up this late would have cost a 1 ms plant step its deadline."""


def steal_jiffies() -> dict[str, int]:
    """Time the hypervisor ran something else on each virtual CPU (/proc/stat's steal)."""
    out = {}
    for line in Path("/proc/stat").read_text().splitlines():
        fields = line.split()
        if fields[0].startswith("cpu") and fields[0] != "cpu":
            out[fields[0]] = int(fields[8])
    return out


def steal_since(before: dict[str, int]) -> dict[str, float]:
    """Steal time in ms per virtual CPU since ``before``."""
    tick_ms = 1e3 / os.sysconf("SC_CLK_TCK")
    return {cpu: (v - before.get(cpu, 0)) * tick_ms for cpu, v in steal_jiffies().items()}


def platform_floor(seconds: float, cpu: int = 0, period_s: float = 1e-3) -> dict:
    """What this machine gives a paced loop with nothing else in it: a bare 1 ms PacingClock
    loop (SCHED_FIFO, pinned, idle CPUs held awake) in a child process, and the hypervisor's
    steal time meanwhile. The HIL targets cannot be better than this floor."""
    steps = round(seconds / period_s)
    before = steal_jiffies()
    done = subprocess.run([sys.executable, "-m", "tools.bench.floor", str(RT_PRIORITY), str(cpu),
                           str(period_s), str(steps)], capture_output=True, text=True,
                          check=True, timeout=seconds + 120)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    late = np.array(found["late_us"])
    return {"cpu": cpu, "seconds": seconds, "period_s": period_s, "wakeups": int(late.size),
            f"late_over_{FLOOR_LATE_US:g}_us": int((late > FLOOR_LATE_US).sum()),
            "wake_late_us": {"p99_us": float(np.percentile(late, 99)),
                             "p99.9_us": float(np.percentile(late, 99.9)),
                             "max_us": float(late.max())},
            "steal_ms": steal_since(before), "realtime_warnings": found["warnings"]}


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

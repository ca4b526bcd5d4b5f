"""The pacing clock: absolute deadlines on the monotonic clock, sleep then a busy-wait tail.

Absolute deadlines (t0 + k period) do not drift the way "sleep(period)" does. ``time.sleep``
wakes up late by tens of microseconds to milliseconds here (PLATFORM-NOTES), so the clock
sleeps until ``spin_s`` before the deadline and busy-waits the rest.
"""

import gc
import os
import time
from dataclasses import dataclass


@dataclass
class PacingClock:
    period_s: float
    spin_s: float = 300e-6
    start_ns: int = 0
    k: int = 0

    def start(self, at_ns: int | None = None) -> None:
        self.start_ns = time.monotonic_ns() if at_ns is None else at_ns
        self.k = 0

    def deadline_ns(self, k: int | None = None) -> int:
        return self.start_ns + round((self.k if k is None else k) * self.period_s * 1e9)

    def wait(self) -> int:
        """Wait for the next deadline; returns how late the wake-up was (ns, >= 0)."""
        self.k += 1
        target = self.deadline_ns()
        remaining = target - time.monotonic_ns()
        if remaining > self.spin_s * 1e9:
            time.sleep((remaining - self.spin_s * 1e9) / 1e9)
        now = time.monotonic_ns()
        while now < target:
            time.sleep(0)  # yield the GIL: Zenoh's receive callbacks need it
            now = time.monotonic_ns()
        return now - target

    def reanchor(self, skip: int) -> None:
        """Move the grid forward by ``skip`` periods (after an overrun too long to catch up)."""
        self.k += skip


def realtime_setup(priority: int | None, cpu: int | None, lock_memory: bool) -> list[str]:
    """Ask for SCHED_FIFO, CPU pinning and mlockall as requested; freeze the GC.

    Returns warnings for what was asked and refused (a bench without them still runs, with
    wake-up tails of several ms instead of tens of microseconds).
    """
    warnings = []
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (PermissionError, OSError) as exc:
            warnings.append(f"SCHED_FIFO {priority} refused ({exc}); running unprivileged")
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError as exc:
            warnings.append(f"pinning to CPU {cpu} refused ({exc})")
    if lock_memory:
        try:
            import ctypes

            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
                warnings.append(f"mlockall refused (errno {ctypes.get_errno()})")
        except OSError as exc:
            warnings.append(f"mlockall unavailable ({exc})")
    gc.collect()
    gc.freeze()
    return warnings

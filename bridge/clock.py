"""The pacing clock: absolute deadlines on the monotonic clock, one long sleep, then a tail.

Absolute deadlines (t0 + k period) do not drift the way "sleep(period)" does. ``time.sleep``
wakes up late by tens of microseconds to milliseconds here (docs/MEASUREMENTS.md), so the clock
sleeps until ``spin_s`` before the deadline and waits out the tail in short sleeps
(``_YIELD_SLEEP_S``, which hand the GIL to Zenoh's threads) while more than ``_YIELD_ABOVE_NS``
remain, busy-waiting only the last of it.
"""

import gc
import os
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path

_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4
_YIELD_ABOVE_NS = 80_000
_YIELD_SLEEP_S = 40e-6
GIL_SWITCH_INTERVAL_S = 1e-4
"""Forced GIL hand-over interval in the paced processes (CPython's default is 5 ms)."""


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
            if target - now > _YIELD_ABOVE_NS:
                # a short blocking sleep hands the GIL to Zenoh's receive threads, which
                # sleep(0) would not (the spinning thread takes it straight back)
                time.sleep(_YIELD_SLEEP_S)
            now = time.monotonic_ns()
        return now - target

    def reanchor(self, skip: int) -> None:
        """Move the grid forward by ``skip`` periods (after an overrun too long to catch up)."""
        self.k += skip

    def shift(self, ns: int) -> None:
        """Move the grid later by ``ns`` (re-phasing on a peer's clock)."""
        self.start_ns += ns


def phase_shift_ns(send_ns: int, expected_ns: int, period_ns: int, tolerance_ns: int) -> int:
    """How much later a grid must move so that a peer's instant ``send_ns``, expected at
    ``expected_ns``, falls on it again (modulo the period: the grid only ever moves later);
    0 within ``tolerance_ns`` either side."""
    offset = (send_ns - expected_ns) % period_ns
    return offset if tolerance_ns < offset < period_ns - tolerance_ns else 0


def realtime_setup(rt_priority: int | None, cpu: int | None, mlock: bool) -> list[str]:
    """Ask for SCHED_FIFO, CPU pinning and mlockall as requested.

    Lock memory before any peer waits on this process (it can still take a moment).
    Ask for SCHED_FIFO and pinning after the Zenoh session has started its threads, which
    would otherwise inherit both and then queue behind the paced thread's busy-wait on its
    CPU. Returns warnings for what was asked and refused (a bench without them still runs,
    with wake-up tails of several ms instead of tens of us).
    """
    warnings = []
    if rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        except (PermissionError, OSError) as exc:
            warnings.append(f"SCHED_FIFO {rt_priority} refused ({exc}); running unprivileged")
        warnings += hold_wakeup_latency()
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError as exc:
            warnings.append(f"pinning to CPU {cpu} refused ({exc})")
    if mlock:
        try:
            import ctypes

            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            # MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT: lock pages as they are touched. Without
            # ONFAULT mlockall faults in the whole 1 GB environment first: measured 5 s idle,
            # and more than 20 s with the other core busy (the peer gave up waiting)
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
                warnings.append(f"mlockall refused (errno {ctypes.get_errno()})")
        except OSError as exc:
            warnings.append(f"mlockall unavailable ({exc})")
    return warnings


CPU_DMA_LATENCY = Path("/dev/cpu_dma_latency")
_wakeup_latency_request: list[int] = []
"""The open PM QoS request (the kernel drops it when the file is closed, at exit)."""


def hold_wakeup_latency() -> list[str]:
    """Ask the kernel, for as long as this process lives, to wake idle CPUs within 0 us
    (``/dev/cpu_dma_latency``, as cyclictest does): the idle governor then polls instead of
    halting the virtual CPU. Measured here: a 1 kHz Zenoh stream's delivery p50 132 -> 81 us,
    p99 428 -> 200 us; the HIL run's emulator wake jitter p99 228 -> 4 us. It costs an idle
    CPU's power, which a bench run can afford. Returns warnings (empty when held)."""
    if _wakeup_latency_request:
        return []
    try:
        fd = os.open(CPU_DMA_LATENCY, os.O_WRONLY)
        try:
            os.write(fd, struct.pack("<i", 0))
        except OSError:
            os.close(fd)
            raise
    except OSError as exc:
        return [f"cannot hold {CPU_DMA_LATENCY} at 0 ({exc.strerror}): idle CPUs wake slowly"]
    _wakeup_latency_request.append(fd)
    return []


def prepare_loop() -> None:
    """Right before a paced loop: collect and freeze the GC (a loop then never pays for a full
    collection) and shorten the GIL switch interval so Zenoh's threads get the GIL promptly."""
    gc.collect()
    gc.freeze()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)

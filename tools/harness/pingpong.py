"""Raw round trips on loopback, the yardsticks of the HIL loop latency: UDP and Zenoh.

Each runs an echo in a child process and times ``count`` 64-byte round trips from this one,
back to back (both ends hot) or ``interval_s`` apart (both ends asleep in between, as the HIL
loop's are between controller samples: on this VM a thread woken after 20 ms asleep runs its
first tens of microseconds several times slower). Both are bounded in count and time, and the
child is stopped by PID.
"""

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager

import numpy as np

from bridge.clock import hold_wakeup_latency


def _summary(ns: np.ndarray) -> dict:
    us = ns / 1e3
    return {"n": int(us.size), "p50_us": float(np.percentile(us, 50)),
            "p99_us": float(np.percentile(us, 99)), "p999_us": float(np.percentile(us, 99.9)),
            "max_us": float(us.max())}


@contextmanager
def _realtime(priority: int | None):
    """SCHED_FIFO for the timed loop only. Left on, it would pass to every process this one
    starts afterwards (with their Zenoh threads at the same priority as their paced thread:
    measured, the loaded HIL case then hung the controller). Idle CPUs are held awake as in
    the HIL processes (``hold_wakeup_latency``: for the rest of this process)."""
    if priority is None:
        yield
        return
    hold_wakeup_latency()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        yield
        return
    try:
        yield
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def udp_pingpong(count: int = 5000, priority: int | None = None,
                 interval_s: float = 0.0) -> dict:
    echo = subprocess.Popen([sys.executable, "-m", "tools.harness.udp_echo", str(count)],
                            stdout=subprocess.PIPE, text=True)
    assert echo.stdout is not None  # stdout=PIPE
    try:
        port = int(echo.stdout.readline())
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(5)
        payload = b"x" * 64
        def round_trip() -> None:
            sock.sendto(payload, ("127.0.0.1", port))
            sock.recvfrom(128)

        times = _time_round_trips(round_trip, count, priority, interval_s)
        sock.close()
        return {**_summary(times), "interval_s": interval_s}
    finally:
        echo.kill()
        echo.wait()


def _pace(start_ns: int, k: int, interval_s: float) -> None:
    """Sleep until round trip ``k``'s start (nothing when back to back)."""
    if interval_s > 0:
        remaining = start_ns + round(k * interval_s * 1e9) - time.monotonic_ns()
        if remaining > 0:
            time.sleep(remaining / 1e9)


def _time_round_trips(round_trip: Callable[[], None], count: int, priority: int | None,
                      interval_s: float) -> np.ndarray:
    """Nanoseconds of each of ``count`` round trips, paced ``interval_s`` apart (back to back
    at 0), under SCHED_FIFO ``priority`` when given."""
    times = np.empty(count, dtype=np.int64)
    with _realtime(priority):
        begin = time.monotonic_ns()
        for k in range(count):
            _pace(begin, k, interval_s)
            start = time.monotonic_ns()
            round_trip()
            times[k] = time.monotonic_ns() - start
    return times


def zenoh_pingpong(count: int = 5000, priority: int | None = None,
                   interval_s: float = 0.0) -> dict:
    from bridge.session import SessionOptions, open_session, realtime_publisher
    from tools.drivers.pair import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    echo = subprocess.Popen([sys.executable, "-m", "tools.harness.zenoh_echo", str(count + 100),
                             endpoint], stdout=subprocess.PIPE, text=True)
    assert echo.stdout is not None  # stdout=PIPE
    try:
        if echo.stdout.readline().strip() != "ready":
            raise RuntimeError("zenoh echo did not start")
        with open_session(SessionOptions(connect=(endpoint,))) as session:
            ping = realtime_publisher(session, "pingpong/ping")
            pong = session.declare_subscriber("pingpong/pong")
            payload = b"x" * 64
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:  # until the link is up
                ping.put(payload)
                if pong.try_recv() is not None:
                    break
                time.sleep(0.01)
            while pong.try_recv() is not None:
                pass

            def round_trip() -> None:
                ping.put(payload)
                pong.recv()

            times = _time_round_trips(round_trip, count, priority, interval_s)
        return {**_summary(times), "interval_s": interval_s}
    finally:
        echo.kill()
        echo.wait()


if __name__ == "__main__":
    print(json.dumps({"udp": udp_pingpong(), "zenoh": zenoh_pingpong()}, indent=2))

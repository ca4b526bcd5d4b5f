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
from contextlib import contextmanager

import numpy as np

from bridge.clock import hold_wakeup_latency

_UDP_ECHO = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
s.settimeout(30)
for _ in range(int(sys.argv[1])):
    data, peer = s.recvfrom(128)
    s.sendto(data, peer)
"""

_ZENOH_ECHO = """
import sys
from bridge.session import SessionOptions, open_session, realtime_publisher
opts = SessionOptions(listen=(sys.argv[2],))
with open_session(opts) as session:
    pong = realtime_publisher(session, "pingpong/pong")
    sub = session.declare_subscriber("pingpong/ping")
    print("ready", flush=True)
    for _ in range(int(sys.argv[1])):
        sample = sub.recv()
        pong.put(sample.payload.to_bytes())
"""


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
    echo = subprocess.Popen([sys.executable, "-c", _UDP_ECHO, str(count)],
                            stdout=subprocess.PIPE, text=True)
    try:
        port = int(echo.stdout.readline())
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(5)
        payload = b"x" * 64
        times = np.empty(count, dtype=np.int64)
        with _realtime(priority):
            begin = time.monotonic_ns()
            for k in range(count):
                _pace(begin, k, interval_s)
                start = time.monotonic_ns()
                sock.sendto(payload, ("127.0.0.1", port))
                sock.recvfrom(128)
                times[k] = time.monotonic_ns() - start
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


def zenoh_pingpong(count: int = 5000, priority: int | None = None,
                   interval_s: float = 0.0) -> dict:
    from bridge.session import SessionOptions, open_session, realtime_publisher
    from tools.run import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    echo = subprocess.Popen([sys.executable, "-c", _ZENOH_ECHO, str(count + 100), endpoint],
                            stdout=subprocess.PIPE, text=True)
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
            times = np.empty(count, dtype=np.int64)
            with _realtime(priority):
                begin = time.monotonic_ns()
                for k in range(count):
                    _pace(begin, k, interval_s)
                    start = time.monotonic_ns()
                    ping.put(payload)
                    pong.recv()
                    times[k] = time.monotonic_ns() - start
        return {**_summary(times), "interval_s": interval_s}
    finally:
        echo.kill()
        echo.wait()


if __name__ == "__main__":
    print(json.dumps({"udp": udp_pingpong(), "zenoh": zenoh_pingpong()}, indent=2))

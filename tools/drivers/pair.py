"""``upfc-hil run``: the emulator and the controller as two OS processes, supervised.

Both get the same run id and prefix; the emulator listens on a free loopback port and the
controller connects to it. A child that dies is reported with its exit code and the other is
stopped cleanly (SIGINT, then SIGKILL after a grace period); Ctrl-C or SIGTERM stops both the
same way. Both leave their recording and stats file in the run folder, whatever happened.
"""

import json
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

from bridge.stats import format_table

GRACE_S = 10.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def child_commands(scenario: str, duration: float, out: Path, mode: str, run_id: str,
                   port: int, extra_emulator: list[str], extra_controller: list[str],
                   scheme: str = "tcp"):
    prefix = f"upfc-hil/{run_id}"
    endpoint = f"{scheme}/127.0.0.1:{port}"
    base = [sys.executable, "-m", "tools.cli"]
    emulator = [*base, "emulator", "--scenario", scenario, "--duration", str(duration),
                "--out", str(out), "--prefix", prefix, "--run-id", run_id, "--mode", mode,
                "--listen", endpoint, *extra_emulator]
    controller = [*base, "controller", "--out", str(out), "--prefix", prefix, "--run-id",
                  run_id, "--mode", mode, "--connect", endpoint, *extra_controller]
    return emulator, controller


def stop_process(proc: subprocess.Popen, grace_s: float = GRACE_S) -> None:
    """SIGINT (a clean stop: stats and recording written), SIGKILL after ``grace_s``; only
    this process, by its PID."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_pair(scenario: str, duration: float, out: Path, mode: str = "realtime",
             extra_emulator: list[str] | None = None,
             extra_controller: list[str] | None = None, quiet: bool = False,
             scheme: str = "tcp") -> int:
    """Start, supervise and stop both processes; returns 0 when both ended cleanly.

    ``quiet`` sends the children's output to ``emulator.log`` and ``controller.log`` in
    ``out`` and prints nothing (for benchmarks that print JSON)."""
    out.mkdir(parents=True, exist_ok=True)
    run_id = uuid.uuid4().hex[:12]
    emulator_cmd, controller_cmd = child_commands(
        scenario, duration, out, mode, run_id, free_port(), extra_emulator or [],
        extra_controller or [], scheme)
    logs = {role: (out / f"{role}.log").open("w") if quiet else None
            for role in ("emulator", "controller")}
    procs = {"emulator": subprocess.Popen(emulator_cmd, stdout=logs["emulator"],
                                          stderr=subprocess.STDOUT if quiet else None),
             "controller": subprocess.Popen(controller_cmd, stdout=logs["controller"],
                                            stderr=subprocess.STDOUT if quiet else None)}
    stopping: dict[str, str | None] = {"signal": None}

    def on_signal(signum, _frame):
        stopping["signal"] = signal.Signals(signum).name

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    deadline = time.monotonic() + duration + 120.0
    try:
        while True:
            codes = {name: p.poll() for name, p in procs.items()}
            if stopping["signal"] or time.monotonic() > deadline:
                break
            failed = [n for n, c in codes.items() if c not in (None, 0)]
            if failed or all(c is not None for c in codes.values()):
                break
            if codes["emulator"] == 0 and codes["controller"] is None:
                try:  # it stops by itself when the emulator's liveliness token goes
                    procs["controller"].wait(GRACE_S)
                except subprocess.TimeoutExpired:
                    print("run: the controller did not stop after the emulator; stopping it",
                          file=sys.stderr)
                break
            time.sleep(0.05)
    finally:
        for proc in procs.values():
            stop_process(proc)
        for s, handler in previous.items():
            signal.signal(s, handler)
        for log in logs.values():
            if log is not None:
                log.close()
    codes = {name: p.returncode for name, p in procs.items()}
    for name, code in codes.items():
        if code not in (0, -signal.SIGINT):
            print(f"run: {name} exited with code {code}", file=sys.stderr)
    if not quiet:
        print_stats(out)
    if stopping["signal"]:
        print(f"run: stopped by {stopping['signal']}")
    return 0 if all(c == 0 for c in codes.values()) else 1


def load_stats(out: Path) -> dict[str, dict]:
    stats = {}
    for role in ("emulator", "controller"):
        path = out / f"{role}-stats.json"
        if path.exists():
            stats[role] = json.loads(path.read_text())
    return stats


def print_stats(out: Path) -> None:
    stats = load_stats(out)
    if stats:
        print(format_table(stats))
    else:
        print(f"run: no stats files in {out}")

"""``upfc-hil run``: the emulator and the controller as two OS processes, supervised.

Both get the same run id and prefix; the emulator listens on a free loopback port and the
controller connects to it. A child that dies is reported with its exit code and the other is
stopped cleanly (SIGINT, then SIGKILL after a grace period); Ctrl-C or SIGTERM stops both the
same way. Both leave their recording and stats file in the run folder, whatever happened.

The children run with ``UPFC_HIL_SUPERVISED=1`` in their environment (``bridge.summary``):
they print no summary of their own; at the end the supervisor prints the one summary of both
with its verdict, and writes the verdict, the figures judged, the platform floor and the exit
codes into ``run-summary.json`` beside the stats files. In a terminal a status line (plant
time, overruns, misses, watchdog trips, the last output) is rewritten about once a second
from the stats files the children rewrite themselves: the supervisor only reads files, the
paced loops never wait on it. Not in a terminal (a log, a pipe) nothing is printed while the
run goes: the stats files already hold its progress.

Authentication (``authentication``): by default the run makes its own credentials, random
passwords for its two processes in a private file that the children find through
``UPFC_HIL_CREDENTIALS`` and that is removed when the run ends (a crashed run's is removed by
the next one: ``bridge.security.ephemeral_credentials``); the emulator then refuses every
link but the controller's, and access control allows only the controller to put controls.
``"given"``: the caller's credentials (flags or environment); ``"none"``: unauthenticated.
"""

import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from bridge.floor import last_floor
from bridge.run_folder import ROLES, load_stats, log_path, write_run_summary
from bridge.security import ENV_CREDENTIALS, ephemeral_credentials
from bridge.stats import OutputError
from bridge.summary import SUPERVISED_ENV, print_summary, status_line, verdict
from tools.analysis.run_story import folder_story

GRACE_S = 10.0
WAIT_PEER_S = 120.0
"""How long the two processes a supervisor started wait for each other (``--wait-peer``):
on a busy host a controller took more than the standalone default of 20 s to load its
kernels, and the emulator gave up on it. A child that dies is seen by the supervisor anyway."""
LIVE_EVERY_S = 1.0
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""What numpy's BLAS reads for its thread count when it loads (OpenBLAS here, OpenMP or MKL
in other builds)."""
"""How often the status line is rewritten (the stats files change about once a second)."""


PORT_TRIES = 200
PRIVILEGED_END = 1024


def free_port() -> int:
    """A loopback TCP port free now (the child binds it a few seconds later)."""
    return free_ports(1, socket.SOCK_STREAM)[0]


def free_ports(n: int, kind: socket.SocketKind) -> list[int]:
    """``n`` distinct loopback ports of ``kind`` free now (all held while picked), outside the
    kernel's ephemeral range: a port that ``bind(0)`` handed out lies where every
    ``connect()`` in the meantime takes its source port, and a PMU port was found taken
    when the emulator came to bind it. Outside, only an explicit bind can take it."""
    low, high = _ephemeral_range()
    candidates = [port for port in range(PRIVILEGED_END, 65536) if not low <= port <= high]
    held: list[socket.socket] = []
    try:
        for port in random.sample(candidates, min(PORT_TRIES, len(candidates))):
            sock = socket.socket(socket.AF_INET, kind)
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                sock.close()
                continue
            held.append(sock)
            if len(held) == n:
                return [s.getsockname()[1] for s in held]
        while len(held) < n:  # a crowded host: the kernel's pick, as before
            sock = socket.socket(socket.AF_INET, kind)
            held.append(sock)
            sock.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in held]
    finally:
        for sock in held:
            sock.close()


def _ephemeral_range() -> tuple[int, int]:
    try:
        low, high = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(low), int(high)
    except (OSError, ValueError):
        return 32768, 60999  # Linux's default


def child_commands(scenario: str, duration: float, out: Path, mode: str, run_id: str,
                   port: int, extra_emulator: list[str], extra_controller: list[str],
                   scheme: str = "tcp"):
    prefix = f"upfc-hil/{run_id}"
    endpoint = f"{scheme}/127.0.0.1:{port}"
    base = [sys.executable, "-m", "tools.cli"]
    both = ["--prefix", prefix, "--run-id", run_id, "--mode", mode]
    emulator = [*base, "emulator", "--scenario", scenario, "--duration", str(duration),
                "--out", str(out), *both, "--listen", endpoint, *extra_emulator]
    controller = [*base, "controller", "--out", str(out), *both, "--connect", endpoint,
                  *extra_controller]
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


AUTHENTICATION = ("run", "given", "none")
"""How a run authenticates its processes (module docstring)."""


@contextmanager
def _authentication(how: str) -> Iterator[tuple[list[str], dict[str, str]]]:
    """(flags for both children, their environment's additions) for ``how``."""
    if how not in AUTHENTICATION:
        raise ValueError(f"authentication must be one of {AUTHENTICATION}, got {how!r}")
    if how == "none":
        yield [], {}
    elif how == "given":
        yield ["--secure"], {}
    else:
        with ephemeral_credentials() as path:
            yield ["--secure"], {ENV_CREDENTIALS: str(path)}


def single_threaded_blas(environ: Mapping[str, str]) -> dict[str, str]:
    """``environ`` with numpy's BLAS held to one thread where the caller did not choose: two
    paced processes on a small host must not each start a BLAS thread per core that spins
    after a matrix call (docs/MEASUREMENTS.md, "BLAS threads in the pair")."""
    return {**{name: "1" for name in BLAS_THREAD_VARIABLES}, **environ}


def run_pair(scenario: str, duration: float, out: Path, mode: str = "realtime",
             extra_emulator: list[str] | None = None,
             extra_controller: list[str] | None = None, quiet: bool = False,
             scheme: str = "tcp", authentication: str = "run", floor: dict | None = None
             ) -> int:
    """Start, supervise and stop both processes; returns 0 when both ended cleanly (whatever
    the verdict on the run). The verdict judges timing against ``floor`` (default: this
    machine's recorded one, ``bridge.floor.last_floor``).

    ``quiet`` sends the children's output to ``emulator.log`` and ``controller.log`` in
    ``out`` and prints nothing (for benchmarks that print JSON). ``authentication``: the
    run's own credentials (``"run"``), the caller's (``"given"``) or none (``"none"``)."""
    with _authentication(authentication) as (secure, secrets_env):
        return _supervise(scenario, duration, out, mode, [*(extra_emulator or []), *secure],
                          [*(extra_controller or []), *secure], quiet, scheme,
                          {**single_threaded_blas(os.environ), **secrets_env,
                           SUPERVISED_ENV: "1"}, floor)


def _supervise(scenario: str, duration: float, out: Path, mode: str, extra_emulator: list[str],
               extra_controller: list[str], quiet: bool, scheme: str,
               env: dict[str, str], floor: dict | None) -> int:
    out.mkdir(parents=True, exist_ok=True)
    run_id = uuid.uuid4().hex[:12]
    wait = ["--wait-peer", f"{WAIT_PEER_S:g}"]  # before the extra flags: a given one wins
    emulator_cmd, controller_cmd = child_commands(
        scenario, duration, out, mode, run_id, free_port(), [*wait, *extra_emulator],
        [*wait, *extra_controller], scheme)
    logs = {role: log_path(out, role).open("w") if quiet else None for role in ROLES}
    procs = {"emulator": subprocess.Popen(emulator_cmd, stdout=logs["emulator"],
                                          stderr=subprocess.STDOUT if quiet else None,
                                          env=env),
             "controller": subprocess.Popen(controller_cmd, stdout=logs["controller"],
                                            stderr=subprocess.STDOUT if quiet else None,
                                            env=env)}
    live = LiveStatus(out, run_id, duration,
                      None if quiet or not sys.stdout.isatty() else sys.stdout)
    stopping: dict[str, str | None] = {"signal": None}

    def on_signal(signum, _frame):
        stopping["signal"] = signal.Signals(signum).name

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    deadline = time.monotonic() + duration + WAIT_PEER_S + 120.0  # a start, a slow end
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
                    live.clear()
                    print("run: the controller did not stop after the emulator; stopping it",
                          file=sys.stderr)
                break
            live.refresh(time.monotonic())
            time.sleep(0.05)
    finally:
        live.clear()
        for proc in procs.values():
            stop_process(proc)
        for s, handler in previous.items():
            signal.signal(s, handler)
        for log in logs.values():
            if log is not None:
                log.close()
    exits = {name: p.wait() for name, p in procs.items()}  # all ended: stop_process
    for name, code in exits.items():
        if code not in (0, -signal.SIGINT):
            print(f"run: {name} exited with code {code}", file=sys.stderr)
    report(out, run_id, exits, quiet, floor)
    if stopping["signal"]:
        print(f"run: stopped by {stopping['signal']}")
    return 0 if all(c == 0 for c in exits.values()) else 1


class LiveStatus:
    """The status line of a run in a terminal, rewritten in place every ``LIVE_EVERY_S`` from
    the stats files the children rewrite about once a second (their counters): this only
    reads files, and a file missing, being replaced or unreadable is skipped until the next
    refresh. Shown once the emulator's paced loop wrote its first stats (the children's
    start-up messages come first); ``stream`` None: nothing shown."""

    def __init__(self, out: Path, run_id: str, duration: float,
                 stream: TextIO | None) -> None:
        self._out = out
        self._run_id = run_id
        self._duration = duration
        self._stream = stream
        self._next = 0.0
        self._shown = False

    def refresh(self, now: float) -> None:
        """Rewrite the line if ``LIVE_EVERY_S`` passed since the last time (``now``: the
        monotonic clock, s)."""
        if self._stream is None or now < self._next:
            return
        self._next = now + LIVE_EVERY_S
        stats = load_stats(self._out, self._run_id)
        if "emulator" not in stats:
            return
        width = shutil.get_terminal_size().columns - 1  # no wrap: \r rewrites one line
        self._stream.write("\r" + status_line(stats, self._duration)[:width] + "\x1b[K")
        self._stream.flush()
        self._shown = True

    def clear(self) -> None:
        """Erase the line (before anything else is printed)."""
        if self._stream is not None and self._shown:
            self._stream.write("\r\x1b[K")
            self._stream.flush()
            self._shown = False


def report(out: Path, run_id: str, codes: dict[str, int], quiet: bool,
           floor: dict | None = None) -> None:
    """The verdict on the run (its stats, ``floor`` or this machine's, the exit codes) into
    ``run-summary.json`` and, unless ``quiet``, the summary printed."""
    stats = load_stats(out, run_id)
    floor = floor if floor is not None else last_floor()
    judged = verdict(stats, floor, exit_codes=codes)
    story = folder_story(out, stats)
    try:
        write_run_summary(out, {"run_id": run_id, "verdict": judged.as_dict(),
                                "floor": floor, "exit_codes": codes,
                                "addon": None if story is None else story.as_dict()})
    except OutputError as exc:
        print(f"run: {exc}", file=sys.stderr)
    if quiet:
        return
    if not stats:
        print(f"run: no stats files in {out}")
    print_summary(stats, judged, story=None if story is None else story.lines())

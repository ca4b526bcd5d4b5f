"""The bench survives what is under test misbehaving: a controller killed and replaced, an
emulator killed and restarted (issue 6, items 1 and 2). Real-time runs on loopback."""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from bridge.run_folder import read_trajectory
from bridge.session import SessionOptions
from controller.process import STOP_EVENT_GRACE_S, ControllerOptions, ControllerProcess
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.drivers.pair import child_commands, free_port
from tools.recordings.repair import verifies

RERUN = Path(sys.executable).with_name("rerun")


def _stats(out: Path, role: str) -> dict:
    return json.loads((out / f"{role}-stats.json").read_text())


def _wait_for_file(path: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not path.exists():
        time.sleep(0.05)
    assert path.exists(), f"{path} did not appear within {timeout_s} s"


def _printed(path: Path, text: str) -> bool:
    """Whether ``rerun rrd print -vvv`` of the recording mentions ``text``."""
    done = subprocess.run([str(RERUN), "rrd", "print", "-vvv", str(path)],
                          capture_output=True, text=True, timeout=60)
    return text in done.stdout


def _until(out: Path, role: str, done, timeout_s: float) -> dict:
    """The process's stats once ``done(stats)`` holds (it rewrites them once a second)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            stats = _stats(out, role)
        except (OSError, ValueError):
            stats = None  # not written yet
        if stats is not None and done(stats):
            return stats
        time.sleep(0.1)
    raise AssertionError(f"{role}'s stats never showed what was awaited within {timeout_s} s")


@pytest.mark.slow
def test_a_killed_controller_is_replaced_without_restarting_the_emulator(tmp_path):
    """SIGKILL the controller mid-run: the emulator keeps stepping, holds the last control
    until the watchdog trips, then applies exactly 0 until a new controller process takes
    over. Each phase
    waits for the emulator's stats to show the previous one, not for a fixed time: on a busy
    host a process can take seconds to start."""
    port = free_port()
    # the fixed add-on changes u every period, so the held control is the last one applied
    # (the self-tuning one holds its probe 100 ms while it commissions itself)
    emulator_cmd, controller_cmd = child_commands("I-A", 300.0, tmp_path, "realtime", "kill",
                                                  port, [], ["--addon", "pi+st-fixed"])
    emulator = subprocess.Popen(emulator_cmd, stdout=subprocess.DEVNULL)
    first = subprocess.Popen(controller_cmd, stdout=subprocess.DEVNULL)
    second = None
    try:
        _until(tmp_path, "emulator", lambda s: s["controls_applied"] > 50, 120)
        first.kill()  # SIGKILL, by PID
        first.wait(timeout=30)
        _until(tmp_path, "emulator", lambda s: s["watchdog"]["trips"] >= 1, 60)
        second = subprocess.Popen(controller_cmd, stdout=subprocess.DEVNULL)
        taken_over = _until(tmp_path, "emulator", lambda s: s["controller_appearances"] == 2,
                            120)["controls_applied"]
        _until(tmp_path, "emulator", lambda s: s["controls_applied"] > taken_over + 100, 120)
        emulator.send_signal(signal.SIGINT)
        assert emulator.wait(timeout=90) == 0
        assert second.wait(timeout=60) == 0  # it ends on the emulator's stop event
    finally:
        for proc in (emulator, first, second):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    stats = _stats(tmp_path, "emulator")
    assert stats["stopped_by"] == "SIGINT" and stats["steps"] > 0
    assert stats["watchdog"]["trips"] >= 1
    assert stats["controller_appearances"] == 2
    trajectory = read_trajectory(tmp_path)
    u = trajectory.column("u_applied")
    # the gap: the longest run of u == 0 after the add-on first acted
    active = np.flatnonzero(u != 0.0)
    gaps = np.diff(active)
    k = int(np.argmax(gaps))
    last, resumed = active[k], active[k + 1]
    assert resumed > last + 1
    # the last control was held until the watchdog tripped, then u was exactly 0 until the
    # next controller's first control. When it trips is wall-clock timing (3 periods after the
    # last control: 60-67 ms idle, docs/MEASUREMENTS.md): in plant time a stalled emulator
    # trips late, and a saturated add-on repeats its value, so no bound is asserted here
    assert np.all(u[last + 1:resumed] == 0.0)
    for note in ("watchdog trip", "controller #2 joined", "watchdog clear"):
        assert _printed(tmp_path / "emulator.rrd", note)


@pytest.mark.slow
def test_the_controller_carries_on_across_an_emulator_restart(tmp_path):
    """SIGKILL the emulator mid-run and start another: the controller notices, starts its
    identifier over, and controls the new plant; none of its controls answers a measurement
    of the old one (the new emulator would count those as unknown answers)."""
    port = free_port()
    emulator_cmd, controller_cmd = child_commands("I-A", 8.0, tmp_path, "realtime", "restart",
                                                  port, [], [])
    first = subprocess.Popen(emulator_cmd, stdout=subprocess.DEVNULL)
    controller = subprocess.Popen(controller_cmd, stdout=subprocess.PIPE, text=True)
    second = None
    try:
        _wait_for_file(tmp_path / "emulator-stats.json", 60)
        time.sleep(3.0)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
        old = _stats(tmp_path, "emulator")
        (tmp_path / "emulator-stats.json").unlink()
        time.sleep(1.0)
        second = subprocess.Popen(emulator_cmd, stdout=subprocess.DEVNULL)
        assert second.wait(timeout=90) == 0
        out, _ = controller.communicate(timeout=60)
        assert controller.returncode == 0
    finally:
        for proc in (first, second, controller):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    assert "emulator back (restart #1)" in out
    stats = _stats(tmp_path, "controller")
    assert stats["emulator_restarts"] == 1
    assert stats["stopped_by"] == "end"  # the new emulator's stop event ended it
    new = _stats(tmp_path, "emulator")
    assert new["steps"] == 8000 and 0 < old["steps"] < 8000
    assert new["frames"]["rejected"]["unknown_answer"] == 0
    frames = new["frames"]  # it controlled the new plant; every control it took accounted for
    assert new["controls_applied"] > 0
    assert frames["accepted"] == new["controls_applied"] + frames["superseded"] + frames[
        "untaken"]


@pytest.mark.slow
def test_a_flood_of_hostile_frames_is_rejected_and_changes_nothing(tmp_path):
    """10^5 malformed and hostile frames from a third process during a lockstep run: every one
    rejected and counted by reason, both processes finish, and the trajectory is the clean
    batch run's bit for bit. The attacker listens first and both processes connect to it (in
    peer mode Zenoh does not route between the other two)."""
    rogue_port, port = free_port(), free_port()
    rogue = f"tcp/127.0.0.1:{rogue_port}"
    duration = 120.0
    emulator_cmd, controller_cmd = child_commands("I-A", duration, tmp_path, "lockstep",
                                                  "flood", port, ["--connect", rogue],
                                                  ["--connect", rogue])
    attacker = subprocess.Popen([sys.executable, "-m", "tools.cli", "hostile", "--prefix",
                                 "upfc-hil/flood", "--listen", rogue, "--frames", "100000"],
                                stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)  # listening before the run's processes connect to it
    procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
             for cmd in (emulator_cmd, controller_cmd)]
    try:
        sent_json, _ = attacker.communicate(timeout=120)
        codes = [p.wait(timeout=180) for p in procs]
    finally:
        for proc in (attacker, *procs):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert attacker.returncode == 0 and codes == [0, 0]
    sent = json.loads(sent_json)
    assert sent["total"] == 100_000
    for role, key in (("controller", "meas"), ("emulator", "ctrl")):
        frames = _stats(tmp_path, role)["frames"]
        got, by = frames["rejected"], sent[key]
        assert frames["rejected_total"] == sum(by.values()), role
        assert got["size"] + got["magic"] == by["random"] + by["truncated"]
        for reason, category in (("version", "version"), ("kind", "kind"),
                                 ("nonfinite", "nonfinite"), ("range", "huge")):
            assert got[reason] == by[category], (role, reason)
        assert got["duplicate"] + got["out_of_order"] == by["replay"] + by["renumbered"]
        assert by["replay"] > 1000 and by["renumbered"] > 1000  # the genuine frames overheard
    assert _stats(tmp_path, "emulator")["frames"]["rejected"]["unknown_answer"] == \
        sent["ctrl"]["unknown_answer"]
    trajectory = read_trajectory(tmp_path)
    batch = simulate(builtin("I-A"), "pi+st", duration=duration)
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    np.testing.assert_array_equal(trajectory.column("u"), batch.column("delta_m_se"))


def _plant_seconds(path: Path) -> float:
    """The latest plant time in a recording, from ``rerun rrd print -vvv``."""
    done = subprocess.run([str(RERUN), "rrd", "print", "-vvv", str(path)],
                          capture_output=True, text=True, timeout=120)
    times = [float(m) for m in re.findall(r"PT(\d+(?:\.\d+)?)S", done.stdout)]
    return max(times, default=0.0)


@pytest.mark.slow
def test_a_child_crash_under_run_loses_nothing_and_a_killed_recording_is_repaired(tmp_path):
    """SIGKILL the emulator under ``upfc-hil run``: the run reports it and stops the
    controller cleanly (its files verify, its stats parse); the emulator's stats are those of
    its last second, and its recording, readable up to the last flush, is repaired."""
    run = subprocess.Popen([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                            "--duration", "30", "--out", str(tmp_path)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _wait_for_file(tmp_path / "emulator-stats.json", 60)
        time.sleep(4.0)
        children = subprocess.run(["pgrep", "-P", str(run.pid)], capture_output=True,
                                  text=True).stdout.split()
        emulator = [int(pid) for pid in children
                    if " emulator " in Path(f"/proc/{pid}/cmdline").read_text().replace(
                        "\0", " ")]
        assert len(emulator) == 1
        os.kill(emulator[0], signal.SIGKILL)  # our grandchild, by PID
        out, _ = run.communicate(timeout=90)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 1
    assert "emulator exited with code -9" in out
    controller = _stats(tmp_path, "controller")
    assert controller["cycles"] > 100
    assert subprocess.run([str(RERUN), "rrd", "verify", str(tmp_path / "controller.rrd")],
                          capture_output=True, timeout=60).returncode == 0
    steps = _stats(tmp_path, "emulator")["steps"]  # written once per plant second
    assert 2000 <= steps < 30000
    assert not verifies(tmp_path / "emulator.rrd")  # no footer after SIGKILL
    done = subprocess.run([sys.executable, "-m", "tools.cli", "repair", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "emulator.rrd: repaired" in done.stdout and "controller.rrd: verified" in done.stdout
    assert verifies(tmp_path / "emulator.rrd")
    assert (tmp_path / "emulator.rrd.unrepaired").exists()
    # everything up to the last flush (once per plant second) is there
    assert _plant_seconds(tmp_path / "emulator.rrd") >= steps / 1000 - 1.1


@contextmanager
def _small_tmpfs(tmp_path: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted for the test (root only: skipped elsewhere)."""
    mount = tmp_path / "small"
    mount.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {mounted.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True, timeout=60)


def _run_on(out: Path, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                           "--duration", "20", "--mode", "lockstep", "--out", str(out)],
                          capture_output=True, text=True, timeout=timeout_s)


@pytest.mark.slow
def test_a_full_disk_stops_the_run_cleanly_and_keeps_what_was_written(tmp_path):
    """The run folder on a 400 kB tmpfs the test mounts (root only): the run stops with a
    message naming the full disk; the stats files of the last good write still parse."""
    with _small_tmpfs(tmp_path, "400k") as mount:
        out = mount / "run"
        done = _run_on(out, timeout_s=180)
        assert done.returncode == 1
        assert "No space left on device: stopped; what was written before is kept" in \
            done.stdout
        emulator, controller = _stats(out, "emulator"), _stats(out, "controller")
        assert 0 < emulator["steps"] < 20000 and controller["cycles"] > 0
        assert not list(out.glob("*.tmp"))


@pytest.mark.slow
def test_a_disk_full_from_the_start_ends_the_run_soon(tmp_path):
    """A 100 kB tmpfs is full while the recordings are opened: Rerun's ``save`` then waited
    for its dead file writer for good, in native code, deaf to SIGINT and SIGTERM (2 of 2
    runs: the controller, the emulator waiting 120 s for it, then killed; with the test's
    timeout, both left behind). Now the run ends within seconds, naming the full disk."""
    with _small_tmpfs(tmp_path, "100k") as mount:
        out = mount / "run"
        done = _run_on(out, timeout_s=100)
        assert done.returncode == 1
        assert "No space left on device" in done.stdout or "(a full disk?)" in done.stdout
        assert not list(out.glob("*.tmp"))


_STUCK = """
import ctypes

def stuck(*_args, **_kwargs):
    # a native wait deaf to signals, the GIL released (as Rerun's after its writer died):
    # a normal mutex locked twice by one thread
    mutex = ctypes.create_string_buffer(64)
    ctypes.CDLL(None).pthread_mutex_lock(mutex)
    ctypes.CDLL(None).pthread_mutex_lock(mutex)
"""


def _started(code: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _STUCK + code, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _ended(proc: subprocess.Popen, timeout_s: float) -> tuple[int, str]:
    try:
        output, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()  # our child, by its PID
        proc.communicate()
        raise AssertionError(f"still running after {timeout_s} s") from None
    return proc.returncode, output


def test_a_recording_that_never_opens_ends_the_process(tmp_path):
    """Rerun's ``save`` never returning (seen on a full disk) is an OutputError after
    ``CLOSE_TIMEOUT_S``: the process says so and exits with 4, the full disk's code, though
    that call is still parked (it would hold the interpreter's exit: ``os._exit``)."""
    proc = _started("""
import sys
from pathlib import Path
import rerun as rr
from bridge import telemetry
from bridge.session import SessionOptions
from controller.process import ControllerOptions, ControllerProcess
rr.RecordingStream.save = stuck
telemetry.CLOSE_TIMEOUT_S = 0.5
options = ControllerOptions(out=Path(sys.argv[1]), prefix="upfc-hil/stuck", run_id="stuck",
                            session=SessionOptions())
sys.exit(ControllerProcess(options).run())
""", str(tmp_path))
    code, output = _ended(proc, timeout_s=60)
    assert code == 4, output
    assert "controller: cannot open the recording" in output
    assert "(a full disk?): stopped before the run began" in output


@pytest.mark.slow
def test_a_recording_closed_on_a_full_disk_ends_the_process(tmp_path):
    """The disk filled after the recording was opened (1 kB left, a tmpfs the test mounts):
    Rerun's ``disconnect`` at close then waited for its dead file writer for good, in native
    code, in about half the closes (an emulator was seen deaf to SIGTERM for 20 minutes), and
    so did its atexit flush. Closed until that happens, the close is now an OutputError after
    2 x ``CLOSE_TIMEOUT_S`` and the process ends."""
    with _small_tmpfs(tmp_path, "300k") as mount:
        proc = _started("""
import os
import sys
from pathlib import Path
from bridge.bounded import exit_if_abandoned
from bridge.entities import legends
from bridge.stats import OutputError
from bridge.telemetry import Telemetry
mount = Path(sys.argv[1])
for attempt in range(30):
    for path in mount.iterdir():
        path.unlink()
    telemetry = Telemetry(mount / "emulator.rrd", "full", names=legends("emulator"))
    free = os.statvfs(mount)
    (mount / "filler").write_bytes(bytes(free.f_bavail * free.f_bsize - 1024))
    try:
        telemetry.close()
    except OutputError as exc:
        if "no answer" in str(exc):
            print(f"close {attempt + 1}: {exc}", flush=True)
            exit_if_abandoned(4)
sys.exit(5)
""", str(mount))
        code, output = _ended(proc, timeout_s=90)
    assert code == 4, f"no close of 30 waited for the dead writer: {output}"
    assert "cannot finish the recording" in output


def test_sigterm_ends_a_process_held_in_native_code():
    """The stop flag's handler cannot run while the main thread is held in native code; the
    process still ends ``STOP_GRACE_S`` after SIGTERM (it ignored it for 20 minutes)."""
    proc = _started("""
from bridge import runtime
runtime.STOP_GRACE_S = 0.5
runtime.StopFlag()
print("held", flush=True)
stuck()
""")
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "held"
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    started = time.monotonic()
    code, output = _ended(proc, timeout_s=20)
    assert code == 128 + signal.SIGTERM
    assert "still running 0.5 s after SIGTERM" in output
    assert time.monotonic() - started < 10


class _GoneEmulator:
    """A PeerWatch whose emulator's token just went."""

    def __init__(self) -> None:
        self.gone = threading.Event()
        self.gone.set()
        self.appearances = 1


class _NoMeasurements:
    """A NewestFrame that receives nothing more."""

    def __init__(self) -> None:
        self.arrived = threading.Event()
        self.newest = None

    def clear(self) -> None:
        self.arrived.clear()


def _controller(tmp_path: Path, wait_peer: float) -> ControllerProcess:
    return ControllerProcess(ControllerOptions(out=tmp_path, prefix="upfc-hil/end",
                                               run_id="end", session=SessionOptions(),
                                               wait_peer=wait_peer))


@pytest.mark.parametrize("late_s", [0.1, 1.5])
def test_a_stop_event_after_the_token_went_ends_the_controller(tmp_path, late_s, capsys):
    """Zenoh may deliver the emulator's liveliness going before its stop event: the
    controller then ends on the event (within the grace, or while it waits for a restart),
    not after ``wait_peer`` (a CI run waited the whole 20 s for it)."""
    controller = _controller(tmp_path, wait_peer=20.0)
    timer = threading.Timer(late_s, controller.emulator_stopped.set)
    timer.start()
    started = time.monotonic()
    try:
        assert controller._emulator_came_back(_NoMeasurements(), _GoneEmulator()) is False
    finally:
        timer.cancel()
    assert time.monotonic() - started < late_s + 1.0
    waited = "waiting up to" in capsys.readouterr().out
    assert waited == (late_s > STOP_EVENT_GRACE_S)


def test_without_a_stop_event_the_controller_waits_for_a_restart(tmp_path, capsys):
    controller = _controller(tmp_path, wait_peer=0.5)
    started = time.monotonic()
    assert controller._emulator_came_back(_NoMeasurements(), _GoneEmulator()) is False
    assert time.monotonic() - started >= STOP_EVENT_GRACE_S + 0.5
    assert "vanished without stopping; waiting up to 0.5 s" in capsys.readouterr().out


def test_a_silent_emulator_is_waited_for_without_the_grace(tmp_path, capsys):
    """A stalled emulator (its token still there) is waited for at once: its next frame must
    be answered before its watchdog trips."""
    controller = _controller(tmp_path, wait_peer=0.05)
    emulator = _GoneEmulator()
    emulator.gone.clear()
    started = time.monotonic()
    assert controller._emulator_came_back(_NoMeasurements(), emulator) is False
    assert time.monotonic() - started < STOP_EVENT_GRACE_S
    assert "was silent" in capsys.readouterr().out

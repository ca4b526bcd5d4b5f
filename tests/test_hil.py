"""Emulator and controller as two processes over Zenoh on loopback."""

import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bridge.run_folder import read_trajectory
from bridge.session import SessionOptions, open_session
from bridge.wire import Keys, encode_ctrl, encode_meas
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.drivers.pair import child_commands, free_port, run_pair, stop_process
from tools.studies.siso import SisoCase, run_siso

RERUN = Path(sys.executable).with_name("rerun")


def _verifies(path: Path) -> bool:
    done = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=60)
    return done.returncode == 0


def _stepping(stats_file: Path, timeout: float) -> bool:
    """Wait until a running emulator's stats file counts steps."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if json.loads(stats_file.read_text())["steps"] > 0:
                return True
        except (OSError, ValueError, KeyError):
            pass  # not written yet
        time.sleep(0.2)
    return False


def _stats(out: Path) -> tuple[dict, dict]:
    return (json.loads((out / "emulator-stats.json").read_text()),
            json.loads((out / "controller-stats.json").read_text()))


def test_lockstep_siso_equals_batch_bit_for_bit(tmp_path):
    assert run_pair("siso", 4.0, tmp_path, mode="lockstep") == 0
    trajectory = read_trajectory(tmp_path)
    batch = run_siso(SisoCase(seed=1, duration=4.0))
    assert trajectory.data.shape[0] == batch.y.size == 200
    np.testing.assert_array_equal(trajectory.column("y"), batch.y)
    np.testing.assert_array_equal(trajectory.column("u_applied"), batch.u)
    emulator, controller = _stats(tmp_path)
    assert emulator["controls_applied"] == controller["controls_published"] == 200


def test_lockstep_upfc_equals_batch_bit_for_bit(tmp_path):
    assert run_pair("I-A", 2.0, tmp_path, mode="lockstep") == 0
    trajectory = read_trajectory(tmp_path)
    batch = simulate(builtin("I-A"), "pi+st", duration=2.0)
    assert trajectory.data.shape[0] == batch.data.shape[0] == 2000
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    np.testing.assert_array_equal(trajectory.column("u"), batch.column("delta_m_se"))
    np.testing.assert_array_equal(trajectory.column("m_se"), batch.column("m_se"))


def assert_accounted(emulator: dict, controller: dict) -> None:
    """What holds for a real-time run on any machine, however busy (timing figures belong to
    ``make bench``): the emulator ran its planned steps; each controller cycle answered a new
    measurement or found none (stale); every control the controller published was accepted
    by the emulator, rejected by reason, lost (a sequence gap) or, the answers to the last
    two samples at most, still on its way when the emulator stopped listening; every accepted
    control was applied, superseded by a newer one before a step took it, or (one at most)
    untaken when the loop ended. Measurements likewise, the last two at most on their way."""
    assert emulator["steps"] == emulator["steps_planned"]
    assert controller["cycles"] == controller["controls_published"] + controller["frames"][
        "stale"]
    assert controller["controls_published"] == controller["deadline"]["cycles"]
    ctrl = emulator["frames"]
    assert ctrl["accepted"] == emulator["controls_applied"] + ctrl["superseded"] + ctrl[
        "untaken"]
    in_flight = controller["controls_published"] - (ctrl["accepted"] + ctrl["rejected_total"]
                                                    + ctrl["gaps"])
    assert 0 <= in_flight <= 2
    meas = controller["frames"]
    in_flight = emulator["measurements_published"] - (meas["accepted"] + meas["rejected_total"]
                                                      + meas["gaps"])
    assert 0 <= in_flight <= 2


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["I-A", "siso"])
def test_realtime_run_completes_and_counts_add_up(tmp_path, scenario):
    assert run_pair(scenario, 10.0, tmp_path) == 0
    emulator, controller = _stats(tmp_path)
    assert_accounted(emulator, controller)
    assert controller["controls_published"] > 0  # the controller took part
    assert emulator["frames"]["rejected_total"] == 0
    assert controller["frames"]["rejected_total"] == 0
    if scenario == "siso":  # a plant that waits: each sample answered, or the wait counted
        answers = emulator["answers"]
        assert answers["answered"] + answers["unanswered"] == emulator["steps"]
        assert np.isfinite(np.load(tmp_path / "emulator-trajectory.npy")).all()
    for name in ("emulator.rrd", "controller.rrd"):
        assert _verifies(tmp_path / name)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_stopping_run_mid_way_leaves_valid_files(tmp_path, sig):
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                             "--duration", "60", "--out", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # mid-way: once the plant is stepping (its stats file counts steps once a second); a
    # fixed sleep after the recording appeared signalled a busy host's run before its loop
    assert _stepping(tmp_path / "emulator-stats.json", 120), "the run never started stepping"
    proc.send_signal(sig)
    proc.wait(timeout=60)
    emulator, controller = _stats(tmp_path)
    assert 0 < emulator["steps"] < 60_000
    assert controller["cycles"] > 0
    for name in ("emulator.rrd", "controller.rrd"):
        assert _verifies(tmp_path / name)


def test_missing_peer_times_out_with_a_message(tmp_path):
    emulator_cmd, _ = child_commands("siso", 2.0, tmp_path, "realtime", "lonely", free_port(),
                                     ["--wait-peer", "1"], [])
    done = subprocess.run(emulator_cmd, capture_output=True, text=True, timeout=60)
    assert done.returncode == 3
    assert "no controller after 1 s" in done.stdout
    assert json.loads((tmp_path / "emulator-stats.json").read_text())["steps"] == 0
    assert _verifies(tmp_path / "emulator.rrd")


def test_second_emulator_on_the_same_prefix_is_refused(tmp_path):
    port = free_port()
    first, _ = child_commands("siso", 3.0, tmp_path / "a", "realtime", "twin", port,
                              ["--wait-peer", "120"], [])
    second, _ = child_commands("siso", 3.0, tmp_path / "b", "realtime", "twin", port, [], [])
    second = [*second[: second.index("--listen")], "--connect", f"tcp/127.0.0.1:{port}"]
    proc = subprocess.Popen(first, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    try:
        assert proc.stdout is not None
        # the first is up (its token declared) once it waits for its controller: a fixed
        # sleep let it give up waiting before a slow start of the second on a busy host
        assert "waiting for the controller" in proc.stdout.readline()
        done = subprocess.run(second, capture_output=True, text=True, timeout=60)
    finally:
        stop_process(proc)
    assert done.returncode == 2
    assert "another emulator is already running" in done.stderr


def test_endpoint_that_cannot_be_bound(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        emulator_cmd, _ = child_commands("siso", 2.0, tmp_path, "realtime", "bound", port, [], [])
        done = subprocess.run(emulator_cmd, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "cannot open the zenoh session" in done.stderr


@pytest.mark.slow
def test_foreign_frames_are_rejected_and_counted(tmp_path):
    """Garbage on both keys and controls answering nothing, during a lockstep run. The rogue
    session listens first and both processes connect to it, so it is there before the first
    measurement (a lockstep run of 6 s takes about a second)."""
    port, rogue_port = free_port(), free_port()
    rogue = ["--connect", f"tcp/127.0.0.1:{rogue_port}"]
    emulator_cmd, controller_cmd = child_commands("I-A", 6.0, tmp_path, "lockstep", "rogue",
                                                  port, rogue, rogue)
    procs = []
    try:
        options = SessionOptions(listen=(f"tcp/127.0.0.1:{rogue_port}",))
        with open_session(options) as session:
            keys = Keys("upfc-hil/rogue")
            seen = threading.Event()
            watcher = session.declare_subscriber(keys.meas, lambda _sample: seen.set())
            procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL) for cmd in
                     (emulator_cmd, controller_cmd)]
            assert seen.wait(60), "the run never started"
            watcher.undeclare()
            meas = session.declare_publisher(keys.meas)
            ctrl = session.declare_publisher(keys.ctrl)
            for k in range(50):
                meas.put(bytes([k]) * (k + 1))
                ctrl.put(encode_ctrl(10**12 + k, 0.0, 0, 10**12 + k, 0.1, 0.9, 1))
                ctrl.put(encode_meas(k, 0.0, 0, [math.nan], 2))
            time.sleep(0.5)
    finally:
        for proc in procs:
            proc.wait(timeout=120)
    emulator, controller = _stats(tmp_path)
    assert all(p.returncode == 0 for p in procs)
    assert emulator["steps"] == 6000
    assert emulator["frames"]["rejected"]["unknown_answer"] + \
        emulator["frames"]["rejected"]["out_of_order"] >= 50
    assert emulator["frames"]["rejected"]["kind"] == 50
    assert controller["frames"]["rejected_total"] >= 50
    # and the trajectory is the clean batch run's, bit for bit
    trajectory = read_trajectory(tmp_path)
    batch = simulate(builtin("I-A"), "pi+st", duration=6.0)
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))


@pytest.mark.slow
def test_lockstep_emulator_notices_a_killed_controller(tmp_path):
    port = free_port()
    emulator_cmd, controller_cmd = child_commands("I-A", 120.0, tmp_path, "lockstep", "kill",
                                                  port, [], [])
    emulator = subprocess.Popen(emulator_cmd, stdout=subprocess.PIPE, text=True)
    controller = subprocess.Popen(controller_cmd, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (tmp_path / "emulator-stats.json").exists():
        time.sleep(0.1)
    controller.kill()  # SIGKILL, by PID
    controller.wait(timeout=30)
    out, _ = emulator.communicate(timeout=60)
    assert emulator.returncode == 3
    assert "the controller vanished" in out or "is silent" in out
    stats = json.loads((tmp_path / "emulator-stats.json").read_text())
    assert 0 < stats["steps"] < 120_000
    assert _verifies(tmp_path / "emulator.rrd")

"""Raw UDP I/O (GTNET-SKT style): the emulator against a peer written here from the layout
file, and the pair over UDP in real time."""

import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tools.cli.run import free_udp_ports
from tools.drivers.pair import child_commands, free_port, stop_process

LAYOUT = Path(__file__).parents[1] / "scenarios" / "udp" / "gtnet-skt.toml"
MEASUREMENT = struct.Struct(">ifff")  # sample, y, u_applied, p78: the example file's order
CONTROL = struct.Struct(">if")  # sample, u


@pytest.mark.slow
def test_a_lost_peer_is_held_then_tripped_and_a_bad_datagram_counted(tmp_path):
    """A peer that answers 50 samples with u = 0.01, sends one datagram of the wrong size and
    one answering a sample never sent, then falls silent: the plant holds 0.01, then its
    watchdog returns the input to 0."""
    plant_port, peer_port = free_udp_ports(2)
    emulator_cmd, _ = child_commands(
        "I-A", 3.0, tmp_path, "realtime", "udp", free_port(),
        ["--udp-layout", str(LAYOUT), "--udp-listen", f"udp/127.0.0.1:{plant_port}",
         "--udp-send", f"udp/127.0.0.1:{peer_port}", "--controller", "pi+st"], [])
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", peer_port))
    peer.settimeout(0.5)
    emulator = subprocess.Popen(emulator_cmd, stdout=subprocess.DEVNULL)
    samples = []
    try:
        until = time.monotonic() + 60
        while time.monotonic() < until:
            try:
                data = peer.recv(64)
            except TimeoutError:
                if emulator.poll() is not None:
                    break
                continue
            sample, y, u_applied, p78 = MEASUREMENT.unpack(data)
            samples.append((sample, y, u_applied, p78))
            if len(samples) <= 50:
                peer.sendto(CONTROL.pack(sample, 0.01), ("127.0.0.1", plant_port))
            elif len(samples) == 51:
                peer.sendto(b"\x00\x01\x02", ("127.0.0.1", plant_port))
                peer.sendto(CONTROL.pack(10**6, 0.02), ("127.0.0.1", plant_port))  # never sent
        emulator.wait(30)
    finally:
        stop_process(emulator)
        peer.close()
    stats = json.loads((tmp_path / "emulator-stats.json").read_text())
    assert stats["udp"]["received"] == 51 and stats["udp"]["rejected"]["size"] == 1
    assert stats["udp"]["rejected"]["unknown_answer"] == 1
    assert stats["watchdog"]["trips"] == 1
    assert len(samples) == 150 and [s[0] for s in samples] == list(range(150))
    assert samples[0][3] == pytest.approx(4.0, abs=0.1)  # P78 pu at the operating point
    u = np.load(tmp_path / "emulator-trajectory.npy")[:, 1]
    assert np.isclose(u, 0.01).sum() > 40 * 20  # held between datagrams, then ...
    assert u[-1] == 0.0  # ... the watchdog's 0


@pytest.mark.slow
def test_the_pair_over_udp_runs_in_real_time_from_the_command_line(tmp_path):
    """``upfc-hil run --udp-layout``: both processes on raw UDP (two loopback ports)."""
    out = tmp_path / "udp"
    done = subprocess.run([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                           "--duration", "8", "--controller", "pi+st-fixed", "--insecure",
                           "--udp-layout", str(LAYOUT), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    emulator = json.loads((out / "emulator-stats.json").read_text())
    controller = json.loads((out / "controller-stats.json").read_text())
    udp = emulator["udp"]
    assert udp["rejected_total"] == 0 and controller["udp"]["rejected_total"] == 0
    # every sample went out (the plant waited for run's controller to listen) and nearly
    # every one was answered (a lost one is held)
    assert udp["sent"] == 400 and controller["udp"]["received"] >= 398
    assert udp["received"] >= 390 and emulator["controls_applied"] >= 390
    assert emulator["frames"]["accepted"] == 0  # no control came over Zenoh
    u = np.load(out / "emulator-trajectory.npy")[:, 1]
    assert np.abs(u).max() > 0.01  # the add-on acted on the plant

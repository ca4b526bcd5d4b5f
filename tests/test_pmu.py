"""The emulator's IEEE C37.118.2 PMU and the controller's PDC input, checked against a client
written from the standard (tests/c37118_client.py, not the server's code) and Wireshark's
dissector (tests/tshark_synphasor.py)."""

import contextlib
import json
import math
import socket
import struct
import subprocess
import threading
import time

import c37118_client as std
import numpy as np
import pytest
import tshark_synphasor

from bridge import c37118
from bridge.wire import ANSWERS_BY_STAMP, KIND_CTRL, Frame
from emulator.pmu import PmuServer, Sample, channels, time_quality
from emulator.two_area import TwoAreaPlant
from tools.analysis.ringdown import analyse, dominant_mode
from tools.drivers.pair import child_commands, free_port, run_pair, stop_process

EPOCH = 1_700_000_000
IDCODE = 7


@pytest.fixture(scope="module")
def plant():
    from emulator.scenarios import load_scenario

    scenario = load_scenario("I-A")
    return TwoAreaPlant(scenario.condition, "pi+st", 1e-3, events=scenario.events)


def _connect(port: int, idcode: int = IDCODE, within_s: float = 30.0) -> std.Client:
    until = time.monotonic() + within_s
    while True:
        try:
            return std.Client("127.0.0.1", port, idcode, timeout=5.0)
        except OSError:
            if time.monotonic() > until:
                raise
            time.sleep(0.05)


# --- the codec against the independent client ------------------------------------------------
def test_the_stream_configuration_parses_as_the_standard_says(plant):
    chans = channels(plant.network, IDCODE, 50, plant.has_upfc)
    cfg2 = std.parse_frame(c37118.encode_config(chans.config, EPOCH, 0)).body
    cfg3 = std.parse_frame(c37118.encode_config3(chans.config, EPOCH, 0)).body
    for cfg in (cfg2, cfg3):
        assert cfg.idcode == IDCODE and cfg.time_base == 1_000_000 and cfg.data_rate == 50
        assert [p.stn for p in cfg.pmus] == ["AREA1 BUS7", "AREA2 BUS9"]
        a1, a2 = cfg.pmus
        assert a1.phasor_names == ["V1", "V2", "V7", "V8", "VUPFC", "IUPFC"]
        assert a1.phasor_is_current == [False] * 5 + [True]
        assert a1.analog_names == ["P78", "MSE", "UADD"] and a2.phasor_names == ["V3", "V4",
                                                                                 "V9"]
        assert a1.polar and a1.phasor_float and a1.freq_float and a1.analog_float
        assert a1.fnom == 60 and (a1.idcode, a2.idcode) == (IDCODE + 1, IDCODE + 2)
    assert not cfg3.pmus[0].location_specified and cfg3.pmus[0].svc_class == "P"
    splitter = c37118.StreamSplitter()  # and our own parser reads what the client read
    splitter.feed(c37118.encode_config(chans.config, EPOCH, 0)
                  + c37118.encode_config3(chans.config, EPOCH, 0))
    ours2, ours3 = (c37118.parse_config(r) for r in splitter.frames())
    assert ours2.blocks == chans.config.blocks  # CFG-3 has no PHUNIT: the names only
    assert [b.channel_names() for b in ours3.blocks] == [b.channel_names()
                                                        for b in chans.config.blocks]


def test_time_quality_brackets_the_lag_and_says_unknown_without_one():
    assert time_quality(math.nan) == (7, 0xF)
    assert time_quality(5e-5) == (4, 0x6)  # < 100 us
    assert time_quality(-3e-3) == (6, 0x8)  # < 10 ms
    assert time_quality(0.04) == (7, 0x9)  # a re-anchor's 40 ms: < 100 ms
    assert time_quality(20.0) == (7, 0xF)


def test_the_upfc_current_times_its_node_voltage_is_the_plants_line_power():
    """The PMU's IUPFC against the kernel's own P and Q of the UPFC line, mid-fault swing."""
    from emulator import dynamics as dyn
    from emulator.network import SERIES_NODE
    from emulator.pmu import circuit_current
    from emulator.scenarios import load_scenario

    scenario = load_scenario("I-A")
    plant = TwoAreaPlant(scenario.condition, "pi+st", 1e-3, events=scenario.events)
    for _ in range(1500):
        plant.step()
    measured = plant.measurement()
    power = plant.v_bus[plant.network.index(SERIES_NODE)] * circuit_current(
        plant.v_bus, plant.tie_in_force[0]).conjugate()
    assert power.real == pytest.approx(measured[dyn.A_PLINE], rel=1e-12)
    assert power.imag == pytest.approx(measured[dyn.A_QLINE], rel=1e-9)


# --- the server on its own, fed synthetic samples ------------------------------------------
def _samples(plant, n: int, every_us: int = 20_000):
    plant.measurement()
    v = plant.v_bus.copy()
    for k in range(n):
        # bus 7's angle advances 2 pi 0.1 rad/s: 60.1 Hz
        rot = np.exp(1j * 2 * math.pi * 0.1 * k * every_us / 1e6)
        yield Sample(k * every_us, math.nan, v * rot, plant.tie_in_force, 4.0, 0.5, 0.01 * k)


def test_a_slower_rate_sends_every_other_sample_and_frequency_follows_the_angle(plant):
    chans = channels(plant.network, IDCODE, 25, plant.has_upfc)
    server = PmuServer("tcp/127.0.0.1:0", chans, realtime=False, epoch_us=EPOCH * 10**6)
    server.start()
    client = _connect(server.port)
    try:
        client.send(std.CMD_CFG2)
        client.wait_for("cfg2")
        client.send(std.CMD_ON)
        time.sleep(0.2)  # the ON before the samples
        for s in _samples(plant, 10):
            server.offer(s)
        frames = [client.read_frame() for _ in range(5)]
    finally:
        client.close()
        server.close()
    stamps = [std.timestamp_us(f, 1_000_000) for f in frames]
    assert stamps == [EPOCH * 10**6 + 40_000 * k for k in range(5)]
    area1 = [f.body[0] for f in frames]
    assert area1[0]["freq"] == pytest.approx(60.0)  # no angle before the first
    for block in area1[1:]:
        assert block["freq"] == pytest.approx(60.1, abs=1e-4)
        assert block["analogs"][0] == pytest.approx(400.0)  # P78 4 pu: MW
        assert std.stat_bits(block["stat"])["pmu_sync"]  # not UTC-synchronised
        assert std.stat_bits(block["stat"])["time_quality"] == 7  # lockstep-like: unknown
    assert frames[0].time_quality & 0xF == 0xF
    assert server.counts.samples_offered == 10


def test_bad_commands_are_counted_and_the_stream_goes_on(plant):
    chans = channels(plant.network, IDCODE, 50, plant.has_upfc)
    server = PmuServer("tcp/127.0.0.1:0", chans, realtime=False, epoch_us=EPOCH * 10**6)
    server.start()
    good, bad = _connect(server.port), _connect(server.port)
    try:
        bad.send_raw(b"\x00\x01garbage")  # no SYNC
        broken = bytearray(std.command_frame(IDCODE, std.CMD_ON))
        broken[-1] ^= 0xFF
        bad.send_raw(bytes(broken))  # bad CRC
        bad.send_raw(std.command_frame(IDCODE + 100, std.CMD_ON))  # another stream
        bad.send_raw(std.command_frame(IDCODE, 0x0777))  # no such command
        bad.send_raw(c37118.encode_header(IDCODE, "not a command", 0, 0))
        gone = _connect(server.port)
        gone.send(std.CMD_ON)
        gone.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        gone.close()  # vanishes: a reset
        good.send(std.CMD_CFG2)
        good.wait_for("cfg2")
        good.send(std.CMD_ON)
        time.sleep(0.2)
        for s in _samples(plant, 3):
            server.offer(s)
        assert [good.read_frame().kind for _ in range(3)] == ["data"] * 3
        time.sleep(0.2)
    finally:
        good.close()
        bad.close()
        server.close()
    rejected = server.counts.rejected
    assert rejected["sync"] >= 1 and rejected["crc"] == 1 and rejected["unknown_idcode"] == 1
    assert rejected["unknown_command"] == 1 and rejected["not_command"] == 1
    assert server.counts.clients_accepted == 3
    assert server.counts.commands["on"] == 2


def test_a_control_answering_a_stamp_never_sent_is_foreign():
    from emulator.ports.zenoh_link import Outbox

    outbox = Outbox(2, None)
    outbox.sent_ns[5] = 1
    outbox.stamped(EPOCH * 10**6 + 20_000, 5)
    known = Frame(KIND_CTRL, 0, 0.0, 0, answers=ANSWERS_BY_STAMP | (EPOCH * 10**6 + 20_000))
    foreign = Frame(KIND_CTRL, 0, 0.0, 0, answers=ANSWERS_BY_STAMP | (EPOCH * 10**6 + 40_000))
    assert outbox.check(known) is None and outbox.resolve(known).answers == 5
    assert outbox.check(foreign) == "unknown_answer"


# --- the emulator's PMU in a lockstep run ----------------------------------------------------
DURATION_S = 3.0


@pytest.fixture(scope="module")
def lockstep_capture(tmp_path_factory):
    """A lockstep run with the PMU on; a client from the standard on from the start (the
    controller starts only once it is), a second that comes and goes, a third that sends
    garbage. Returns (frames and commands in order, the client's frames, emulator stats)."""
    out = tmp_path_factory.mktemp("pmu-lockstep")
    port = free_port()
    emulator_cmd, controller_cmd = child_commands(
        "I-A", DURATION_S, out, "lockstep", "pmu", free_port(),
        ["--pmu", f"tcp/127.0.0.1:{port}", "--pmu-idcode", str(IDCODE),
         "--pmu-epoch", str(EPOCH), "--controller", "pi+st"], ["--addon", "pi+st-fixed"])
    emulator = subprocess.Popen(emulator_cmd, stdout=subprocess.DEVNULL)
    controller = None
    segments: list[tuple[str, bytes]] = []
    frames = []
    try:
        client = _connect(port)
        for cmd in (std.CMD_HDR, std.CMD_CFG2, std.CMD_CFG3):
            segments.append(("to_server", client.send(cmd)))
            frame = client.read_frame(10.0)
            segments.append(("to_client", frame.raw))
            frames.append(frame)
        segments.append(("to_server", client.send(std.CMD_ON)))
        visitor = _connect(port)
        visitor.send(std.CMD_CFG2)
        visitor.wait_for("cfg2", 10.0)
        visitor.send(std.CMD_ON)
        controller = subprocess.Popen(controller_cmd, stdout=subprocess.DEVNULL)
        visitor.read_frame(30.0)
        visitor.close()  # comes and goes
        while True:
            try:
                frame = client.read_frame(30.0)
            except std.ConnectionClosedError:
                break
            segments.append(("to_client", frame.raw))
            frames.append(frame)
        client.close()
        emulator.wait(30)
        controller.wait(30)
    finally:
        stop_process(emulator)
        if controller is not None:
            stop_process(controller)
    stats = json.loads((out / "emulator-stats.json").read_text())
    return segments, frames, stats


def test_a_client_from_the_standard_gets_50_frames_a_plant_second_in_lockstep(
        lockstep_capture):
    _, frames, stats = lockstep_capture
    kinds = [f.kind for f in frames]
    assert kinds[:3] == ["header", "cfg2", "cfg3"]
    data = frames[3:]
    assert set(kinds[3:]) == {"data"}
    assert len(data) == round(50 * DURATION_S) == stats["steps"] // 20
    stamps = [std.timestamp_us(f, 1_000_000) for f in data]
    assert stamps[0] == EPOCH * 10**6
    assert set(np.diff(stamps)) == {20_000}
    # the values: the operating point's P78 (MW) and bus voltages near 1 pu
    first = data[0].body[0]
    assert first["analogs"][0] == pytest.approx(stats["last_output"]["value"], rel=0.05)
    v7_kv_ll = first["phasors"][2][0] * math.sqrt(3) / 1e3
    assert 0.9 * 230 < v7_kv_ll < 1.1 * 230
    assert stats["pmu"]["frames_sent"]["data"] >= len(data) + 1  # and the visitor's
    assert stats["pmu"]["clients_accepted"] == 2
    assert stats["pmu"]["samples_dropped"] == 0 and stats["pmu"]["error"] is None


@pytest.mark.skipif(tshark_synphasor.skip_reason() is not None,
                    reason=str(tshark_synphasor.skip_reason()))
def test_wiresharks_dissector_decodes_every_frame_type_sent(lockstep_capture):
    segments, frames, _ = lockstep_capture
    dissected = tshark_synphasor.dissect(segments)
    types = [d["type"] for d in dissected]
    assert types.count("command") == 4
    assert sorted(d["command"] for d in dissected if d["type"] == "command") == [2, 3, 5, 6]
    for kind in ("header", "cfg2", "cfg3"):
        assert types.count(kind) == 1
    assert types.count("data") == round(50 * DURATION_S)
    assert all(d["checksum_ok"] and not d["malformed"] for d in dissected)
    # the only expert notes: STAT bit 13, "PMU not sync" (our clock is the plant's)
    notes = {e["message"] for d in dissected for e in d["experts"]}
    assert all("sync" in n.lower() for n in notes), notes
    assert not [e for d in dissected for e in d["experts"] if e["severity"] in ("warn",
                                                                                "error")]
    for kind in ("cfg2", "cfg3"):
        cfg = next(d for d in dissected if d["type"] == kind)
        assert cfg["station_names"] == ["AREA1 BUS7", "AREA2 BUS9"]
        assert cfg["channel_names"] == ["V1", "V2", "V7", "V8", "VUPFC", "IUPFC", "P78", "MSE",
                                        "UADD", "V3", "V4", "V9"]
        assert cfg["data_rate"] == 50 and cfg["idcode"] == IDCODE
    cfg3 = next(d for d in dissected if d["type"] == "cfg3")["stations"][0]
    assert (cfg3["window"], cfg3["group_delay"]) == (20_000, 10_000)
    assert [p["type"] for p in cfg3["phasor_scale"]] == ["V"] * 5 + ["A"]
    header = next(d for d in dissected if d["type"] == "header")
    assert "not UTC-synchronised" in header["header_text"]
    data = [d for d in dissected if d["type"] == "data"]
    assert all(d["config_frame"] is not None for d in data)
    for theirs, ours in zip(data, frames[3:], strict=True):
        a1, a2 = theirs["pmus"]
        assert [a["value"] for a in a1["analogs"]] == pytest.approx(
            ours.body[0]["analogs"], abs=1e-3)
        assert a1["freq"] == pytest.approx(ours.body[0]["freq"], abs=1e-4)
        assert a2["freq"] == pytest.approx(ours.body[1]["freq"], abs=1e-4)
        assert [p["magnitude"] for p in a2["phasors"]] == pytest.approx(
            [m for m, _ in ours.body[1]["phasors"]], abs=1e-3)
    assert {d["soc"] for d in data} == {EPOCH, EPOCH + 1, EPOCH + 2}


# --- the controller fed over --pdc -----------------------------------------------------------
def _damping(out) -> tuple[float, float]:
    t = np.load(out / "emulator-trajectory.npy")
    mode = dominant_mode(analyse(t[:, 0], 100 * t[:, 2], start=1.2, end=t[-1, 0]), 0.2, 0.8)
    return mode.damping_ratio, mode.freq_hz


@pytest.mark.parametrize("setting", ["pi+st-fixed", "pi+pod"])
def test_the_controller_fed_over_pdc_damps_as_over_zenoh(tmp_path, setting):
    port = free_port()
    plant = ["--pmu", f"tcp/127.0.0.1:{port}", "--controller", setting]
    law = ["--addon", "pi+st-fixed"] if setting == "pi+st-fixed" else ["--law", "pod"]
    runs = {}
    for feed, extra in (("zenoh", []), ("pdc", ["--pdc", f"tcp/127.0.0.1:{port}"])):
        out = tmp_path / feed
        assert run_pair("I-A", 12.0, out, "lockstep", plant, [*law, *extra], quiet=True,
                        authentication="none") == 0
        runs[feed] = out
    zenoh_damping, zenoh_freq = _damping(runs["zenoh"])
    pdc_damping, pdc_freq = _damping(runs["pdc"])
    assert pdc_damping == pytest.approx(zenoh_damping, rel=0.01)
    assert pdc_freq == pytest.approx(zenoh_freq, rel=0.01)
    stats = json.loads((runs["pdc"] / "emulator-stats.json").read_text())
    assert stats["answers"]["unanswered"] == 0 and stats["frames"]["rejected_total"] == 0
    assert stats["controls_applied"] == 600
    controller = json.loads((runs["pdc"] / "controller-stats.json").read_text())
    assert controller["pdc"]["data_frames"] == 600 and controller["pdc"]["rejected_total"] == 0


def _stand_in_pmu(config, payload: bytes):
    """A one-connection PMU on loopback: answers the CFG-2 request with ``config``'s, then
    sends ``payload`` after the turn-on; returns (address, thread)."""
    listener = socket.create_server(("127.0.0.1", 0))

    def serve():
        with listener:
            conn, _ = listener.accept()
            with conn:
                conn.settimeout(5)
                conn.recv(100)  # the CFG-2 request
                conn.sendall(c37118.encode_config(config, EPOCH, 0))
                with contextlib.suppress(OSError):
                    conn.recv(100)  # turn on
                    conn.sendall(payload)
                    conn.recv(100)  # until the client goes

    thread = threading.Thread(target=serve)
    thread.start()
    return f"tcp/127.0.0.1:{listener.getsockname()[1]}", thread


def test_the_pdc_input_counts_what_it_cannot_take_and_samples_the_rest(plant):
    """Against a stand-in PMU: a bad CRC, another IDCODE and a short data frame are counted;
    the good frames become samples of the signal's change, answered by their stamp."""
    from controller.pdc import PdcInput, locate

    chans = channels(plant.network, IDCODE, 50, plant.has_upfc)
    packer = c37118.DataPacker(chans.config)

    def frame(k: int, p78_mw: float) -> bytes:
        values = [0] + [1.0] * 12 + [60.0, 0.0, p78_mw, 0.5, 0.02] + [0] + [1.0] * 6 + [60.0,
                                                                                       0.0]
        return packer.pack(EPOCH, k * 20_000, tuple(values))

    broken = bytearray(frame(0, 400.0))
    broken[-1] ^= 1
    foreign = c37118.encode_header(IDCODE + 5, "x", EPOCH, 0)
    short = c37118.frame(c37118.TYPE_DATA, IDCODE, EPOCH, 0, b"\0" * 8)
    address, thread = _stand_in_pmu(chans.config, frame(0, 400.0) + bytes(broken) + foreign
                                    + short + frame(1, 401.0))
    source = PdcInput(address, "P78", 0.01, "UADD", IDCODE)
    try:
        source.open(5.0, lambda: False)
        samples: list = []
        until = time.monotonic() + 5
        while len(samples) < 2 and time.monotonic() < until:
            samples += source.samples(0.2)
    finally:
        source.close()
        thread.join(5)
    assert [s.values[0] for s in samples] == [0.0, pytest.approx(0.01)]  # 1 MW in pu
    assert samples[1].values[2] == pytest.approx(0.02)  # UADD: the applied input
    assert samples[1].seq == ANSWERS_BY_STAMP | (EPOCH * 10**6 + 20_000)
    rejected = source.counters()["rejected"]
    assert rejected["crc"] == 1 and rejected["idcode"] == 1 and rejected["size"] == 1
    with pytest.raises(KeyError, match="no channel 'P99'"):
        locate(chans.config, "P99")


def test_the_pdc_input_refuses_a_stream_at_another_rate_than_its_samples(plant):
    from controller.pdc import PdcInput

    chans = channels(plant.network, IDCODE, 25, plant.has_upfc)
    address, thread = _stand_in_pmu(chans.config, b"")
    source = PdcInput(address, "P78", 0.01, "UADD", IDCODE)
    try:
        with pytest.raises(ValueError, match="25 frames/s"):
            source.open(5.0, lambda: False)
    finally:
        source.close()
        thread.join(5)


def test_garbage_claiming_huge_frames_is_refused_without_waiting_for_it():
    """A command-taking splitter refuses a FRAMESIZE above its cap at once, byte by byte,
    and finds the genuine command after 4 kB of such garbage."""
    splitter = c37118.StreamSplitter(limit=64 << 10, max_frame=1024)
    splitter.feed(b"\xaa\x41\xff\xff" * 1024 + std.command_frame(IDCODE, std.CMD_ON))
    items = list(splitter.frames())
    assert isinstance(items[-1], c37118.Received) and c37118.command_of(items[-1]) == 2
    assert {type(i) for i in items[:-1]} == {c37118.C37FrameError}


def test_an_integer_stream_from_a_bench_decodes_as_the_standards_client_decodes_it():
    """Integer rectangular phasors, integer FREQ/DFREQ and analogs (not what our PMU sends,
    what a bench may): our parser against the client written from the standard."""
    block = c37118.Block("BENCH", 9, (c37118.Phasor("VA", c37118.PHASOR_VOLTAGE, 1000),),
                         ("P",), fmt=0, analog_units=(0,))
    config = c37118.Config(9, (block,), 50)
    cfg2 = c37118.encode_config(config, EPOCH, 0)
    body = struct.pack(">Hhhhhh", 0, 12000, -3400, 25, -150, 777)
    data = c37118.frame(c37118.TYPE_DATA, 9, EPOCH, 20_000, body)
    splitter = c37118.StreamSplitter()
    splitter.feed(cfg2 + data)
    received_cfg, received_data = splitter.frames()
    ours = c37118.DataParser(c37118.parse_config(received_cfg)).parse(received_data)[0]
    theirs = std.parse_frame(data, std.parse_frame(cfg2).body).body[0]
    assert ours.phasors[0] == pytest.approx(theirs["phasors"][0])  # 1e-2 V a bit
    assert ours.phasors[0] == pytest.approx(complex(120.0, -34.0))
    assert (ours.freq_hz, ours.rocof_hz_s) == pytest.approx((theirs["freq"], theirs["dfreq"]))
    assert (ours.freq_hz, ours.rocof_hz_s) == pytest.approx((60.025, -1.5))
    assert ours.analogs == (777.0,) and theirs["analogs"] == [777]

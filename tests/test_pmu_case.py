"""The PMU on a case (``emulator.pmu.case_channels``) and the PDC reading a declared signal
from its stations (``controller.pdc.locate``): the stations follow the case's signal and
UPFC, the values are the plant's own port voltages and line power, and a lockstep pair fed
over the stream sees the plant's declared signal."""

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import tshark_synphasor
from conftest import run_args

from bridge import c37118
from bridge.run_folder import read_trajectory
from controller.pdc import locate
from emulator.case import load_case
from emulator.case_plant import CasePlant
from emulator.pmu import PmuServer, Sample, case_channels
from emulator.ports import PortContext
from emulator.ports.pmu import PmuOptions
from emulator.scenarios import parse_case_scenario
from emulator.signals import wrapped
from tools.cli.run import child_flags
from tools.drivers.pair import free_port, run_pair

IDCODE = 7
KV230 = 230e3 / math.sqrt(3.0)
"""RMS line-to-neutral volts of 1 pu at 230 kV."""
FAULT = {"name": "bus8", "events": [{"kind": "fault", "type": "3ph", "bus": 8,
                                     "start_s": 0.1, "cycles": 5}]}
FAULTY_LAW = Path(__file__).parent / "laws" / "faulty.py"
GAIN = 2.0 ** -10
"""The echo law's u = GAIN * y: exact in binary, small enough to leave the swing alone."""


@pytest.fixture(scope="module")
def full():
    return load_case("kundur-full")


@pytest.fixture(scope="module")
def swinging(full):
    """kundur-full with its UPFC on 7-8-1, the signal angle:7-9, through a fault: per 20 ms
    sample, the plant's port voltages and line power, and the stream's data frames of them
    (as the PMU's server encodes them)."""
    plant = CasePlant(full, 1e-3, parse_case_scenario(FAULT, full), upfc="7-8-1",
                      signal="angle:7-9")
    chans = case_channels(plant, IDCODE, 50)
    server = PmuServer("tcp/127.0.0.1:0", chans, realtime=False, epoch_us=0)
    packer = c37118.DataPacker(chans.config)
    parser = c37118.DataParser(chans.config)
    samples, parsed = [], []
    for k in range(800):
        if k % 20 == 0:
            v, line = plant.port_voltages().copy(), plant.line_power()
            sample = Sample(k * 1000, math.nan, v, line, line.real, 0.5, 0.01)
            values = server._values(sample)
            data = packer.pack(k // 1000, k % 1000 * 1000, tuple(0 if x is None else x
                                                                 for x in values))
            splitter = c37118.StreamSplitter()
            splitter.feed(data)
            (received,) = splitter.frames()
            samples.append((v, line))
            parsed.append(parser.parse(received))
        plant.step()
    return plant, chans, samples, parsed


def test_the_stations_follow_the_cases_signal_and_upfc(full):
    chans = case_channels(CasePlant(full, upfc="7-8-1", signal="angle:7-9"), IDCODE, 50)
    blocks = chans.config.blocks
    assert [(b.station, b.idcode) for b in blocks] == [("BUS7", IDCODE + 1),
                                                        ("BUS9", IDCODE + 2)]
    assert [b.channel_names() for b in blocks] == [
        ("V7", "VUPFC", "IUPFC", "P", "MSE", "UADD"), ("V9",)]
    assert [p.kind for p in blocks[0].phasors] == [c37118.PHASOR_VOLTAGE] * 2 + [
        c37118.PHASOR_CURRENT]
    amps = 100e6 / (math.sqrt(3.0) * 230e3)  # 1 pu on 100 MVA at 230 kV: 251.02 A
    assert [*chans.scales[0], *chans.scales[1]] == pytest.approx([KV230, KV230, amps, KV230])
    assert [p.unit for p in blocks[0].phasors] == [1327906, 1327906, 2510]
    assert chans.line_block == 0
    # the signal's buses first, the UPFC's after; buses 1-4 on 20 kV
    other = case_channels(CasePlant(full, upfc="7-8-1", signal="f:1-3"), IDCODE, 50)
    assert [b.station for b in other.config.blocks] == ["BUS1", "BUS3", "BUS7"]
    assert other.scales[0] == pytest.approx((20e3 / math.sqrt(3.0),))
    assert other.line_block == 2
    # a bus twice is one station; without a UPFC no line, no analogs
    plain = case_channels(CasePlant(full, signal="f:9-9"), IDCODE, 25)
    assert [b.channel_names() for b in plain.config.blocks] == [("V9",)]
    assert plain.line_block is None and plain.config.rate == 25


def test_the_68_bus_cases_stations_are_on_its_own_base_kv():
    plant = CasePlant(load_case("ieee68"), upfc="50-52-1", signal="angle:66-68")
    chans = case_channels(plant, IDCODE, 50)
    assert [b.station for b in chans.config.blocks] == ["BUS66", "BUS68", "BUS50"]
    volts = 1e3 / math.sqrt(3.0)  # the case's buses are on 1 kV
    amps = 100e6 / (math.sqrt(3.0) * 1e3)  # 57 735 A
    assert [s for block in chans.scales for s in block] == pytest.approx(
        [volts, volts, volts, volts, amps])
    assert chans.config.blocks[2].analogs == ("P", "MSE", "UADD")


def test_the_values_are_the_plants_port_voltages_and_line_power(swinging):
    plant, chans, samples, parsed = swinging
    grid = plant.grid
    node = int(grid.upfc_ports[1])
    moved = [abs(b[1].phasors[0]) for b in parsed]
    assert np.ptp(moved) > 0.01 * KV230  # the fault moved bus 9
    for (v, line), (bus7, bus9) in zip(samples, parsed, strict=True):
        v7, vupfc, current = bus7.phasors
        # float32 polar: 6e-8 relative
        assert v7 == pytest.approx(v[grid.port(7)] * KV230, rel=2e-7)
        assert vupfc == pytest.approx(v[node] * KV230, rel=2e-7)
        assert bus9.phasors[0] == pytest.approx(v[grid.port(9)] * KV230, rel=2e-7)
        # S = V conj(I) at the series node, back in pu
        power = vupfc * current.conjugate() / (KV230 * chans.scales[0][2])
        assert power == pytest.approx(line, rel=1e-6, abs=1e-6)
        assert bus7.analogs == pytest.approx((line.real * 100.0, 0.5, 0.01), rel=1e-6)


def test_the_pdc_reads_angle_and_frequency_from_the_stations(swinging):
    """Against the angles of the plant's own port voltages: angle:7-9 (rad), f:7 and f:7-9
    (pu of 60 Hz, the angle's change over the 20 ms between frames)."""
    plant, chans, samples, parsed = swinging
    config = chans.config
    angle, f7, f79 = (locate(config, n) for n in ("angle:7-9", "f:7", "f:7-9"))
    ports = plant.grid.port(7), plant.grid.port(9)
    theta = np.array([[np.angle(v[p]) for p in ports] for v, _ in samples])
    got = np.array([angle(b) for b in parsed])
    np.testing.assert_allclose(got, [wrapped(a - b) for a, b in theta], atol=1e-6)
    assert np.ptp(got) > 0.05  # it swings
    rate = np.diff(np.unwrap(theta, axis=0), axis=0) / (2 * np.pi * 60.0 * 0.02)
    np.testing.assert_allclose([f7(b) for b in parsed[1:]], 1.0 + rate[:, 0], atol=1e-7)
    np.testing.assert_allclose([f79(b) for b in parsed[1:]], rate[:, 0] - rate[:, 1],
                               atol=1e-7)
    assert f7(parsed[0]) == 1.0  # no angle before the first frame: nominal


def test_an_angle_difference_wraps_into_minus_pi_pi(swinging):
    _, chans, _, parsed = swinging
    block = parsed[0][0]
    turned = (c37118.Measured(block.stat, (complex(-1.0, -1e-9), *block.phasors[1:]),
                              block.freq_hz, block.rocof_hz_s, block.analogs, block.digitals),
              c37118.Measured(0, (complex(-1.0, 1e-9),), 60.0, 0.0, (), ()))
    assert locate(chans.config, "angle:7-9")(turned) == pytest.approx(2e-9, abs=1e-12)
    opposite = (turned[0], c37118.Measured(0, (complex(1.0, 0.0),), 60.0, 0.0, (), ()))
    assert locate(chans.config, "angle:7-9")(opposite) == pytest.approx(-math.pi + 1e-9)


@pytest.mark.parametrize(("name", "match"), [
    ("angle:7-8", "no station BUS8"), ("angle:7", "give angle:A-B"), ("f:x", "give angle"),
    ("f:7-9-1", "give angle"), ("p:7-8-1", "as its UPFC line's analog"),
    ("P78", "no channel 'P78'")])
def test_the_pdc_names_the_channels_a_stream_lacks(swinging, name, match):
    _, chans, _, _ = swinging
    with pytest.raises(KeyError, match=match) as raised:
        locate(chans.config, name)
    assert "BUS9/FREQ" in str(raised.value)  # the channels there are


def _context(plant) -> PortContext:
    from bridge.wire import LAYOUT_CASE

    class Book:
        def stamped(self, stamp_us: int, seq: int) -> None: ...

    return PortContext(plant, LAYOUT_CASE, 20, "lockstep", "flat", "x", 1.0, Book(),
                       lambda _: 0.0)


def test_a_case_without_a_bus_to_stand_at_refuses_the_pmu(full):
    options = PmuOptions(pmu="tcp/127.0.0.1:0")
    with pytest.raises(ValueError, match="--signal"):
        options.make(_context(CasePlant(full)))
    port = options.make(_context(CasePlant(full, upfc="7-8-1", signal="coi")))  # a UPFC bus
    assert port is not None
    assert [b.station for b in port.server.config.blocks] == ["BUS7"]
    assert "case kundur-full (UPFC on 7-8-1, signal coi)" in port.server.header



def test_a_controller_fed_over_the_pdc_sees_the_cases_declared_signal(tmp_path):
    """``run --case kundur-full --upfc 7-8-1 --signal angle:7-9 --pmu --pdc`` in lockstep,
    the law u = GAIN y: each sample's control is the plant's declared signal's deviation at
    that instant, to the stream's float32."""
    path = tmp_path / "fault.json"
    path.write_text(json.dumps({**FAULT, "duration_s": 2.0}))
    port = free_port()
    emulator, controller = child_flags(run_args(
        case="kundur-full", upfc="7-8-1", signal="angle:7-9", controller="pi",
        law=f"{FAULTY_LAW}:make", law_param=[f"k={GAIN}"], pmu=f"tcp/127.0.0.1:{port}",
        pdc=f"tcp/127.0.0.1:{port}", pdc_signal="angle:7-9", pdc_scale=1.0), None)
    out = tmp_path / "run"
    assert run_pair(str(path), 2.0, out, "lockstep", emulator, controller, quiet=True,
                    authentication="none") == 0
    trajectory = read_trajectory(out)
    plant = CasePlant(load_case("kundur-full"), upfc="7-8-1", signal="angle:7-9")
    y = trajectory.column("angle:7-9")[::20] - plant.operating_value
    u = trajectory.column("u_applied")[::20]
    assert np.ptp(y) > 0.05  # the fault swings the angle
    np.testing.assert_allclose(u / GAIN, y, atol=1e-6)
    stats = json.loads((out / "controller-stats.json").read_text())
    assert stats["pdc"]["stations"] == ["BUS7", "BUS9"]
    assert stats["pdc"]["data_frames"] == 100 and stats["pdc"]["rejected_total"] == 0
    emulator_stats = json.loads((out / "emulator-stats.json").read_text())
    assert emulator_stats["answers"]["unanswered"] == 0
    assert emulator_stats["pmu"]["samples_dropped"] == 0


EPOCH = 1_700_000_000
CAPTURED = [  # (case, UPFC, signal, its stations, their channels in order)
    ("kundur-full", "7-8-1", "angle:7-9", ["BUS7", "BUS9"],
     ["V7", "VUPFC", "IUPFC", "P", "MSE", "UADD", "V9"]),
    ("ieee68", "50-52-1", "angle:66-68", ["BUS66", "BUS68", "BUS50"],
     ["V66", "V68", "V50", "VUPFC", "IUPFC", "P", "MSE", "UADD"]),
]


def _capture(plant, frames: int) -> tuple[list[tuple[str, bytes]], list]:
    """The header, CFG-2, CFG-3 and ``frames`` data frames of the plant's PMU (its loop's
    side fed each sample as the lockstep loop feeds it), read by the client from the
    standard: (the conversation's segments, the client's frames)."""
    import c37118_client as std

    port = PmuOptions(pmu="tcp/127.0.0.1:0", pmu_idcode=IDCODE, pmu_epoch=EPOCH).make(
        _context(plant))
    assert port is not None
    port.open()
    segments: list[tuple[str, bytes]] = []
    received = []
    try:
        with std.Client("127.0.0.1", port.server.port, IDCODE, timeout=10.0) as client:
            for cmd in (std.CMD_HDR, std.CMD_CFG2, std.CMD_CFG3, std.CMD_ON):
                segments.append(("to_server", client.send(cmd)))
                if cmd != std.CMD_ON:
                    received.append(client.read_frame(10.0))
                    segments.append(("to_client", received[-1].raw))
            time.sleep(0.2)  # the ON before the samples
            for k in range(20 * frames):
                if k % 20 == 0:
                    measured = plant.measurement()
                    port.publish(k, k // 20, True, (*plant.controller_inputs(measured),
                                                    *measured), measured)
                plant.step()
            received += [client.read_frame(10.0) for _ in range(frames)]
    finally:
        port.close()
    segments += [("to_client", f.raw) for f in received[3:]]
    return segments, received


@pytest.mark.skipif(tshark_synphasor.skip_reason() is not None,
                    reason=str(tshark_synphasor.skip_reason()))
@pytest.mark.parametrize(("case", "upfc", "signal", "stations", "names"), CAPTURED)
def test_wiresharks_dissector_decodes_a_cases_stream(case, upfc, signal, stations, names):
    frames = 25
    scenario = FAULT if case == "kundur-full" else None
    loaded = load_case(case)
    plant = CasePlant(loaded, 1e-3, scenario and parse_case_scenario(scenario, loaded),
                      upfc=upfc, signal=signal)
    segments, received = _capture(plant, frames)
    dissected = tshark_synphasor.dissect(segments)
    assert [d["type"] for d in dissected] == ["command", "header", "command", "cfg2",
                                              "command", "cfg3", "command"] + ["data"] * frames
    assert all(d["checksum_ok"] and not d["malformed"] and not d["packet_experts"]
               for d in dissected)
    assert not [e for d in dissected for e in d["experts"] if e["severity"] in ("warn",
                                                                                "error")]
    header = next(d for d in dissected if d["type"] == "header")
    assert f"case {case} (UPFC on {upfc}, signal {signal})" in header["header_text"]
    for kind in ("cfg2", "cfg3"):
        cfg = next(d for d in dissected if d["type"] == kind)
        assert cfg["station_names"] == stations and cfg["channel_names"] == names
        assert [s["idcode"] for s in cfg["stations"]] == [IDCODE + 1 + i
                                                          for i in range(len(stations))]
    data = [d for d in dissected if d["type"] == "data"]
    for theirs, ours in zip(data, received[3:], strict=True):
        assert theirs["config_frame"] is not None
        assert [p["station"] for p in theirs["pmus"]] == stations
        for pmu, block in zip(theirs["pmus"], ours.body, strict=True):
            assert pmu["freq"] == pytest.approx(block["freq"], abs=1e-4)
            assert [p["magnitude"] for p in pmu["phasors"]] == pytest.approx(
                [m for m, _ in block["phasors"]], rel=1e-6, abs=1e-3)
            assert [a["value"] for a in pmu["analogs"]] == pytest.approx(block["analogs"],
                                                                          abs=1e-3)

"""tests/tshark_synphasor.py against frames built here by hand from IEEE C37.118.2-2011 (no
project code): Wireshark's synphasor dissector must decode them, frame types, CRCs, names and
values, through TCP reassembly (several frames per segment, frames split over segments)."""

import math
import struct
from pathlib import Path

import pytest
import tshark_synphasor as ts

IDCODE = 235
SOC = 1_700_000_000
TIME_BASE = 1_000_000


def crc_ccitt(data: bytes) -> int:
    """CRC-CCITT as C37.118 CHK: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
    return crc


def frame(
    ftype: int, body: bytes, soc: int = SOC, fracsec: int = 0, bad_crc: bool = False
) -> bytes:
    """SYNC (0xAA, type << 4 | version 2), FRAMESIZE, IDCODE, SOC, FRACSEC, body, CHK."""
    head = struct.pack(">BBHHII", 0xAA, ftype << 4 | 2, 14 + len(body) + 2, IDCODE, soc, fracsec)
    chk = crc_ccitt(head + body) ^ (0x5555 if bad_crc else 0)
    return head + body + struct.pack(">H", chk)


def command(cmd: int) -> bytes:
    return frame(4, struct.pack(">H", cmd))


def header(text: str) -> bytes:
    return frame(1, text.encode())


def cfg12(ftype: int) -> bytes:
    """CFG-1 (2) or CFG-2 (3): one PMU "TEST PMU", float polar, phasors VA and IA, analog P."""
    body = struct.pack(">IH", TIME_BASE, 1)  # TIME_BASE, NUM_PMU
    body += b"TEST PMU".ljust(16) + struct.pack(">HHHHH", IDCODE, 0x000F, 2, 1, 0)
    body += b"VA".ljust(16) + b"IA".ljust(16) + b"P".ljust(16)  # CHNAM
    body += struct.pack(">II", 915527, 1 << 24 | 45776)  # PHUNIT: volts, amperes
    body += struct.pack(">I", 1 << 24 | 1)  # ANUNIT: rms, factor 1
    body += struct.pack(">HH", 0, 0)  # FNOM (0: 60 Hz), CFGCNT
    body += struct.pack(">h", 50)  # DATA_RATE
    return frame(ftype, body)


CFG3_NAMES = ["VA_BUS1_POSITIVE_SEQ", "IA_LINE12", "P_LINE12_MW"]


def cfg3() -> bytes:
    """CFG-3: the same PMU, variable-length names, PHSCALE/ANSCALE, position, service class."""

    def name(text: str) -> bytes:
        return bytes([len(text)]) + text.encode()

    body = struct.pack(">HIH", 0, TIME_BASE, 1)  # CONT_IDX, TIME_BASE, NUM_PMU
    body += name("TEST PMU 3") + struct.pack(">H", IDCODE) + bytes(range(16))  # STN, ID, G_PMU_ID
    body += struct.pack(">HHHH", 0x000F, 2, 1, 0)  # FORMAT, PHNMR, ANNMR, DGNMR
    body += b"".join(name(n) for n in CFG3_NAMES)
    # PHSCALE: modification flags (2 bytes), phasor type (bit 3: current; component 1: positive
    # sequence), user byte, then scale factor and angle offset (floats)
    body += struct.pack(">HBBff", 0, 0x01, 0, 1.0, 0.0)
    body += struct.pack(">HBBff", 0, 0x09, 0, 2.0, 0.25)
    body += struct.pack(">ff", 1.0, 0.0)  # ANSCALE
    body += struct.pack(">fff", 45.5, -122.25, 10.0)  # PMU_LAT, PMU_LON, PMU_ELEV
    body += b"M" + struct.pack(">ii", 40000, 20000)  # SVC_CLASS, WINDOW, GRP_DLY
    body += struct.pack(">HH", 0, 3)  # FNOM, CFGCNT
    body += struct.pack(">h", 50)  # DATA_RATE
    return frame(5, body)


# (phasor (magnitude, angle rad) pairs, FREQ, DFREQ, analog, STAT, FRACSEC count)
D1 = ([(132790.56, math.radians(30.0)), (418.25, -0.2)], 60.01, 0.1, 123.5, 0x0000, 20000)
D2 = ([(132001.0, math.radians(-119.5)), (402.0, 2.5)], 59.98, -0.05, -12.25, 0x0000, 40000)
D3 = ([(1.0, 0.0), (0.5, 1.0)], 60.0, 0.0, 7.0, 0x0000, 60000)


def data(values: tuple, bad_crc: bool = False) -> bytes:
    phasors, freq, dfreq, analog, stat, fracsec = values
    body = struct.pack(">H", stat)
    body += b"".join(struct.pack(">ff", mag, ang) for mag, ang in phasors)
    body += struct.pack(">fff", freq, dfreq, analog)
    return frame(0, body, fracsec=fracsec, bad_crc=bad_crc)


def conversation() -> list[tuple[str, bytes]]:
    cfg2, d1, c3 = cfg12(3), data(D1), cfg3()
    return [
        ("to_server", command(3) + command(4) + command(5)),  # three frames, one segment
        ("to_client", data(D1)),  # before any configuration: tshark cannot decode it
        ("to_client", header("upfc-hil test PMU") + cfg12(2) + cfg2[:3]),  # split in FRAMESIZE
        ("to_client", cfg2[3:50]),
        ("to_client", cfg2[50:] + d1[:20]),
        ("to_server", command(2)),
        ("to_client", d1[20:] + data(D2) + data(D1, bad_crc=True)),
        ("to_server", command(6)),
        ("to_client", c3[:1]),
        ("to_client", c3[1:] + data(D3)),
        ("to_server", command(1)),
    ]


EXPECTED = [  # (type, direction) in the order the frames complete
    ("command", "to_server"), ("command", "to_server"), ("command", "to_server"),
    ("data", "to_client"), ("header", "to_client"), ("cfg1", "to_client"), ("cfg2", "to_client"),
    ("command", "to_server"), ("data", "to_client"), ("data", "to_client"), ("data", "to_client"),
    ("command", "to_server"), ("cfg3", "to_client"), ("data", "to_client"),
    ("command", "to_server"),
]


def f32(x: float) -> float:
    return struct.unpack(">f", struct.pack(">f", x))[0]


def test_crc_check_value():
    assert crc_ccitt(b"123456789") == 0x29B1


def test_write_pcap_stream_is_consistent(tmp_path: Path):
    """The capture itself, read back without tshark: IPv4 checksums and TCP sequence numbers."""
    segments = conversation()
    path = tmp_path / "c.pcap"
    ts.write_pcap(path, segments, port=4712)
    raw = path.read_bytes()
    magic, _major, _minor, _tz, _sig, _snap, link = struct.unpack("<IHHiIII", raw[:24])
    assert (magic, link) == (0xA1B2C3D4, 1)
    offset, packets = 24, []
    while offset < len(raw):
        _sec, _usec, caplen, length = struct.unpack("<IIII", raw[offset : offset + 16])
        assert caplen == length
        packets.append(raw[offset + 16 : offset + 16 + caplen])
        offset += 16 + caplen
    assert len(packets) == 3 + len(segments)
    next_seq: dict[int, int] = {}
    streams: dict[str, bytes] = {"to_server": b"", "to_client": b""}
    for pkt in packets:
        ip, tcp = pkt[14:34], pkt[34:54]
        assert ts._ip_checksum(ip) == 0 and struct.unpack(">H", ip[2:4])[0] == len(pkt) - 14
        sport, dport, seq, ack, _off, flags = struct.unpack(">HHIIBB", tcp[:14])
        payload = pkt[54:]
        if sport in next_seq:
            assert seq == next_seq[sport]
        if flags & 0x10:
            assert ack == next_seq[dport]
        next_seq[sport] = (seq + len(payload) + (1 if flags & 0x02 else 0)) % 2**32
        streams["to_server" if dport == 4712 else "to_client"] += payload
    for direction, stream in streams.items():
        assert stream == b"".join(p for d, p in segments if d == direction)


def test_skip_reason_without_tshark(monkeypatch: pytest.MonkeyPatch):
    ts.skip_reason.cache_clear()
    monkeypatch.setattr(ts, "TSHARK", None)
    try:
        assert "tshark not installed" in (ts.skip_reason() or "")
    finally:
        ts.skip_reason.cache_clear()


@pytest.fixture(scope="module")
def pdus() -> list[dict]:
    """The one tshark run of this module (after skip_reason's `tshark -G protocols`)."""
    reason = ts.skip_reason()
    if reason is not None:
        pytest.skip(reason)
    return ts.dissect(conversation())


def test_frames_types_and_checksums(pdus: list[dict]):
    assert [(p["type"], p["direction"]) for p in pdus] == EXPECTED
    assert all(p["idcode"] == IDCODE and p["version"] == 2 for p in pdus)
    assert all(p["soc"] == SOC for p in pdus)
    bad = [p for p in pdus if not p["checksum_ok"]]
    assert len(bad) == 1 and bad[0] is pdus[10]
    assert [p["command"] for p in pdus if p["type"] == "command"] == [3, 4, 5, 2, 6, 1]
    assert pdus[7]["command_name"] == "data transmission on"
    assert pdus[4]["header_text"] == "upfc-hil test PMU"
    for p in pdus:
        assert not p["malformed"] and not p["packet_experts"], p
        if p is not bad[0]:
            assert p["experts"] == [] and p["checksum_status"] == "good"


def test_bad_crc_is_reported(pdus: list[dict]):
    bad = pdus[10]
    assert bad["checksum_status"] == "bad" and bad["pmus"] == []
    assert [(e["severity"], e["group"]) for e in bad["experts"]] == [("error", "checksum")]
    good = crc_ccitt(data(D1)[:-2])
    assert f"should be 0x{good:04x}" in bad["experts"][0]["message"]
    assert bad["checksum"] == good ^ 0x5555


def test_config_frames(pdus: list[dict]):
    for p in pdus[5:7]:  # CFG-1, CFG-2
        assert (p["time_base"], p["num_pmu"], p["data_rate"]) == (TIME_BASE, 1, 50)
        assert p["station_names"] == ["TEST PMU"] and p["channel_names"] == ["VA", "IA", "P"]
        (st,) = p["stations"]
        assert st["idcode"] == IDCODE and st["fnom"] == 60 and st["cfgcnt"] == 0
        assert (st["freq_float"], st["analog_float"], st["phasor_float"], st["polar"]) == (
            True, True, True, True)
        assert st["phasor_units"] == ["V", "A"] and st["phasor_factors"] == [915527, 45776]
        assert st["analog_units"] == [{"kind": "rms of analog input", "factor": 1}]
    c3 = pdus[12]
    assert c3["cont_idx"] == 0 and c3["time_base"] == TIME_BASE and c3["data_rate"] == 50
    assert c3["station_names"] == ["TEST PMU 3"] and c3["channel_names"] == CFG3_NAMES
    (st,) = c3["stations"]
    assert st["gpmuid"] == bytes(range(16)).hex() and st["cfgcnt"] == 3
    assert st["phasor_units"] == ["V", "A"]
    scales = [(s["type"], s["component"], s["scale"], s["angle_offset"])
              for s in st["phasor_scale"]]
    assert scales == [("V", 1, 1.0, 0.0), ("A", 1, 2.0, 0.25)]
    assert st["analog_scale"] == [{"scale": 1.0, "offset": 0.0}]
    assert (st["latitude"], st["longitude"], st["elevation"]) == (45.5, -122.25, 10.0)
    assert (st["svc_class"], st["window"], st["group_delay"]) == ("Monitoring", 40000, 20000)


def assert_data(pdu: dict, values: tuple, station: str, names: list[str], config: dict) -> None:
    phasors, freq, dfreq, analog, stat, fracsec = values
    assert pdu["config_frame"] == config["frame"]
    assert pdu["fracsec"] == fracsec and pdu["fracsec_ms"] == pytest.approx(fracsec / 1000)
    (pmu,) = pdu["pmus"]
    assert pmu["station"] == station and pmu["stat"] == stat
    assert [ph["name"] for ph in pmu["phasors"]] + [a["name"] for a in pmu["analogs"]] == names
    for ph, (mag, ang) in zip(pmu["phasors"], phasors, strict=True):
        # tshark prints 3 decimals of the float32 values: magnitude, angle in degrees, and the
        # rectangular form
        mag, ang = f32(mag), f32(ang)
        assert ph["magnitude"] == pytest.approx(mag, abs=6e-4)
        assert ph["angle_deg"] == pytest.approx(math.degrees(ang), abs=6e-4)
        assert ph["real"] == pytest.approx(mag * math.cos(ang), abs=2e-3)
        assert ph["imag"] == pytest.approx(mag * math.sin(ang), abs=2e-3)
        assert bytes.fromhex(ph["raw"]) == struct.pack(">ff", mag, ang)
    assert [ph["unit"] for ph in pmu["phasors"]] == ["V", "A"]
    # float FREQ/DFREQ: tshark shows about 6 significant digits; the raw bytes are exact
    assert pmu["freq"] == pytest.approx(freq, rel=1e-6) and pmu["freq_deviation_mhz"] is None
    assert pmu["rocof"] == pytest.approx(dfreq, rel=1e-5)
    assert struct.unpack(">f", bytes.fromhex(pmu["freq_raw"]))[0] == f32(freq)
    assert struct.unpack(">f", bytes.fromhex(pmu["rocof_raw"]))[0] == f32(dfreq)
    assert pmu["analogs"][0]["value"] == pytest.approx(analog, abs=1e-3)
    assert pmu["digitals"] == []


def test_data_frames(pdus: list[dict]):
    before = pdus[3]  # a data frame ahead of any CFG-2/CFG-3: valid, but not decodable
    assert before["checksum_ok"] and before["config_frame"] is None and before["pmus"] == []
    cfg2, cfg3_ = pdus[6], pdus[12]
    assert_data(pdus[8], D1, "TEST PMU", ["VA", "IA", "P"], cfg2)
    assert_data(pdus[9], D2, "TEST PMU", ["VA", "IA", "P"], cfg2)
    assert_data(pdus[13], D3, "TEST PMU 3", CFG3_NAMES, cfg3_)
    # frames split over segments complete in the packet of their last byte (packet 3 + n for
    # segment n of conversation(), after the handshake)
    assert [p["frame"] - 3 for p in pdus] == [1, 1, 1, 2, 3, 3, 5, 6, 7, 7, 7, 8, 10, 10, 11]

"""The independent C37.118.2 test client (tests/c37118_client.py) against references that do
not come from the project's server: the CRC-CCITT check value and the stdlib's own CRC
(binascii.crc_hqx), frames assembled by hand here with struct from the standard's layout, and
the reference frames published by pyPMU (iicsys/pypmu, tests/validate_frames.py), which
reproduce the example frames of the standard's annex (IDCODE 7734, "Station A")."""

import binascii
import math
import socket
import struct
import threading

import pytest
from c37118_client import (
    CMD_CFG2,
    CMD_ON,
    Client,
    ConnectionClosedError,
    CrcError,
    FrameError,
    FrameTimeoutError,
    SyncError,
    command_frame,
    crc_ccitt,
    parse_frame,
    stat_bits,
    time_quality_bits,
    timestamp_us,
)

# pyPMU's published frames (version 1, i.e. C37.118-2005 framing, which 2011 keeps for CFG-2)
PUBLISHED_CFG2 = bytes.fromhex(
    "aa3101c61e36448527f056071098000f4240000153746174696f6e2041202020202020201e360004000400030001564120"
    "20202020202020202020202020564220202020202020202020202020205643202020202020202020202020202049312020"
    "202020202020202020202020414e414c4f4731202020202020202020414e414c4f4732202020202020202020414e414c4f"
    "4733202020202020202020425245414b4552203120535441545553425245414b4552203220535441545553425245414b45"
    "52203320535441545553425245414b4552203420535441545553425245414b4552203520535441545553425245414b4552"
    "203620535441545553425245414b4552203720535441545553425245414b4552203820535441545553425245414b455220"
    "3920535441545553425245414b4552204120535441545553425245414b4552204220535441545553425245414b45522043"
    "20535441545553425245414b4552204420535441545553425245414b4552204520535441545553425245414b4552204620"
    "535441545553425245414b4552204720535441545553000df847000df847000df8470100b2d00000000101000001020000"
    "010000ffff00000016001ed5d1"
)
PUBLISHED_DATA = bytes.fromhex(
    "aa0100341e3644853600000041b10000392b0000e36ace7ce36a31830444000009c4000042c80000447a0000461c4000"
    "3c12d43f"
)
PUBLISHED_HEADER = bytes.fromhex(
    "aa1100271e36448560300f0bbfd048656c6c6f2049276d20486561646572204672616d652e17cc"
)
PUBLISHED_COMMAND_ON = bytes.fromhex("aa4100121e36448560300f0bbfd00002ce00")

INF = float("inf")


def framed(type_code: int, payload: bytes, idcode: int, soc: int = 1_700_000_000,
           fracsec: int = 250_000, version: int = 2) -> bytes:
    """A frame built by hand from the common header layout, CHK from the stdlib's CRC."""
    head = struct.pack(">BBHHII", 0xAA, (type_code << 4) | version, 14 + len(payload) + 2,
                       idcode, soc, fracsec)
    body = head + payload
    return body + struct.pack(">H", binascii.crc_hqx(body, 0xFFFF))


def name16(text: str) -> bytes:
    return text.encode("ascii").ljust(16, b" ")


def name_prefixed(text: str) -> bytes:
    raw = text.encode("utf-8")
    return bytes([len(raw)]) + raw


def f32(x: float) -> float:
    return struct.unpack(">f", struct.pack(">f", x))[0]


# -- CRC and command frames ----------------------------------------------------------------------


def test_crc_check_value_and_stdlib_agree():
    assert crc_ccitt(b"123456789") == 0x29B1
    assert crc_ccitt(b"") == 0xFFFF
    for data in (bytes(range(256)), PUBLISHED_CFG2[:-2], b"\x00" * 7, b"\xff" * 33):
        assert crc_ccitt(data) == binascii.crc_hqx(data, 0xFFFF)
    for frame in (PUBLISHED_CFG2, PUBLISHED_DATA, PUBLISHED_HEADER, PUBLISHED_COMMAND_ON):
        assert crc_ccitt(frame[:-2]) == struct.unpack(">H", frame[-2:])[0]


def test_command_frame_byte_by_byte():
    # "turn on transmission" to IDCODE 7734, version 1, SOC 1149591600, time quality 0x0F,
    # fraction 770000: the layout of the standard's command frame, field by field
    soc, fraction = 1_149_591_600, 770_000
    expected = (
        bytes([0xAA, 0x41])  # SYNC: frame type 4 (command) << 4 | version 1
        + bytes([0x00, 0x12])  # FRAMESIZE 18
        + bytes([0x1E, 0x36])  # IDCODE 7734
        + soc.to_bytes(4, "big")  # SOC 0x44856030
        + bytes([0x0F]) + fraction.to_bytes(3, "big")  # FRACSEC: quality byte, 24-bit fraction
        + bytes([0x00, 0x02])  # CMD 2: turn on transmission of data frames
    )
    expected += crc_ccitt(expected).to_bytes(2, "big")
    frame = command_frame(7734, CMD_ON, soc=soc, fracsec=fraction, version=1, time_quality=0x0F)
    assert frame.hex() == expected.hex()
    assert frame == PUBLISHED_COMMAND_ON  # CHK 0xCE00 as pyPMU publishes it
    assert expected[:6] == bytes.fromhex("AA4100121E36")

    v2 = command_frame(7, CMD_CFG2)
    assert v2[:2] == b"\xaa\x42" and len(v2) == 18
    assert struct.unpack(">HHIIH", v2[2:16]) == (18, 7, 0, 0, CMD_CFG2)
    assert parse_frame(v2).body == {"cmd": CMD_CFG2, "extended": b""}
    with pytest.raises(ValueError):
        command_frame(7, CMD_ON, fracsec=1 << 24)


# -- the published frames through the client -----------------------------------------------------


def test_published_frames_through_client():
    a, b = socket.socketpair()
    try:
        client = Client.from_socket(b, idcode=7734, timeout=1.0)
        a.sendall(PUBLISHED_CFG2 + PUBLISHED_DATA + PUBLISHED_HEADER + PUBLISHED_COMMAND_ON)

        cfg = client.read_frame()
        assert (cfg.kind, cfg.version, cfg.idcode) == ("cfg2", 1, 7734)
        assert (cfg.soc, cfg.time_quality, cfg.fracsec) == (1_149_577_200, 0x56, 463_000)
        tq = time_quality_bits(cfg.time_quality)
        assert tq["leap_second_direction"] and tq["leap_second_pending"]
        assert not tq["leap_second_occurred"] and tq["code"] == 6
        c = cfg.body
        assert (c.time_base, c.num_pmu, c.data_rate, c.frames_per_second) == (1_000_000, 1, 30, 30)
        p = c.pmus[0]
        assert (p.stn, p.idcode, p.format, p.phnmr, p.annmr, p.dgnmr) == ("Station A", 7734, 4,
                                                                         4, 3, 1)
        assert (p.polar, p.phasor_float, p.analog_float, p.freq_float) == (False, False, True,
                                                                           False)
        assert p.phasor_names == ["VA", "VB", "VC", "I1"]
        assert p.analog_names == ["ANALOG1", "ANALOG2", "ANALOG3"]
        assert len(p.digital_names) == 16
        assert p.digital_names[0] == "BREAKER 1 STATUS"
        assert p.digital_names[15] == "BREAKER G STATUS"
        assert p.phunit == [915_527, 915_527, 915_527, 0x0100_0000 | 45_776]
        assert p.phasor_is_current == [False, False, False, True]
        assert p.anunit == [0x0000_0001, 0x0100_0001, 0x0200_0001]
        assert p.digunit == [(0x0000, 0xFFFF)]
        assert (p.fnom, p.cfgcnt) == (60, 22)
        assert client.config is c

        data = client.read_frame()
        assert data.kind == "data" and timestamp_us(data, c.time_base) == 1_149_580_800_016_817
        (block,) = data.body
        assert block["stat"] == 0 and stat_bits(block["stat"])["data_error"] == 0
        assert block["raw"]["phasors"] == [(14635, 0), (-7318, -12676), (-7318, 12675), (1092, 0)]
        assert block["phasors"][0] == pytest.approx(complex(14635 * 9.15527, 0))
        assert block["phasors"][1] == pytest.approx(complex(-7318 * 9.15527, -12676 * 9.15527))
        assert block["phasors"][3] == pytest.approx(complex(1092 * 0.45776, 0))
        assert block["freq"] == pytest.approx(62.5)  # 60 Hz + 2500 mHz
        assert block["dfreq"] == 0
        assert block["analogs"] == [100.0, 1000.0, 10000.0]
        assert block["digitals"] == [0x3C12]

        header = client.read_frame()
        assert header.kind == "header" and header.body == "Hello I'm Header Frame."
        assert (header.soc, header.time_quality, header.fracsec) == (1_149_591_600, 0x0F, 770_000)

        command = client.read_frame()
        assert command.kind == "command" and command.body["cmd"] == CMD_ON
        assert client.frames_read == 4
    finally:
        a.close()
        b.close()


# -- hand-built CFG-2 and data over a loopback server --------------------------------------------

IDCODE = 7
FORMAT_POLAR_FLOAT = 0x000F  # polar, float phasors, float analogs, float FREQ/DFREQ
SAMPLES = [  # (VA mag, VA angle, IA mag, IA angle, FREQ, DFREQ, analog)
    (230.5, -0.25, 12.75, 1.5, 49.875, -0.125, 123.5),
    (230.25, -0.5, 12.5, 1.25, 50.0, 0.0, -7.0),
    (229.75, 0.75, 13.0, -3.0, 50.125, 0.25, 0.0),
]


def hand_cfg2(data_rate: int = 50) -> bytes:
    payload = struct.pack(">IH", 1_000_000, 1)  # TIME_BASE (flags byte 0), NUM_PMU
    payload += name16("UPFC BUS 7")  # STN
    payload += struct.pack(">HHHHH", IDCODE, FORMAT_POLAR_FLOAT, 2, 1, 0)  # IDCODE..DGNMR
    payload += name16("VA") + name16("IA") + name16("P_UPFC")  # CHNAM
    payload += struct.pack(">II", 0x0000_0000, 0x0100_0000)  # PHUNIT: voltage, current
    payload += struct.pack(">I", 0x0000_0000)  # ANUNIT
    payload += struct.pack(">HH", 0x0001, 3)  # FNOM: 50 Hz; CFGCNT
    payload += struct.pack(">h", data_rate)
    return framed(3, payload, IDCODE, fracsec=0)


def hand_data(sample: tuple, stat: int = 0, soc: int = 1_700_000_000, fraction: int = 0) -> bytes:
    va_m, va_a, ia_m, ia_a, freq, dfreq, analog = sample
    payload = struct.pack(">H", stat) + struct.pack(">ffff", va_m, va_a, ia_m, ia_a)
    payload += struct.pack(">fff", freq, dfreq, analog)
    return framed(0, payload, IDCODE, soc=soc, fracsec=fraction)


def test_hand_built_cfg2_and_data_over_loopback():
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(2.0)
    port = listener.getsockname()[1]
    received: list[bytes] = []
    errors: list[BaseException] = []

    def serve() -> None:
        try:
            conn, _ = listener.accept()
            with conn:
                conn.settimeout(2.0)
                for reply in ([hand_cfg2()], [hand_data(s, fraction=20_000 * k)
                                              for k, s in enumerate(SAMPLES)]):
                    command = b""
                    for _ in range(18):  # a command frame is 18 bytes; bounded reads
                        if len(command) == 18:
                            break
                        chunk = conn.recv(18 - len(command))
                        if not chunk:
                            return
                        command += chunk
                    received.append(command)
                    conn.sendall(b"".join(reply))
        except BaseException as err:  # reported to the test thread
            errors.append(err)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        with Client("127.0.0.1", port, IDCODE, timeout=2.0) as client:
            client.send(CMD_CFG2)
            cfg = client.wait_for("cfg2", timeout=2.0, max_frames=5)
            p = cfg.body.pmus[0]
            assert (p.stn, p.phasor_names, p.analog_names) == ("UPFC BUS 7", ["VA", "IA"],
                                                              ["P_UPFC"])
            assert (p.polar, p.phasor_float, p.analog_float, p.freq_float) == (True,) * 4
            assert (p.fnom, p.cfgcnt, cfg.body.data_rate) == (50, 3, 50)
            assert p.phasor_is_current == [False, True]
            assert cfg.body.data_size() == 16 + 2 + 2 * 8 + 8 + 4

            client.send(CMD_ON)
            for k, sample in enumerate(SAMPLES):
                frame = client.read_frame(timeout=2.0)
                assert frame.kind == "data"
                assert timestamp_us(frame, 1_000_000) == 1_700_000_000_000_000 + 20_000 * k
                (block,) = frame.body
                va_m, va_a, ia_m, ia_a, freq, dfreq, analog = sample
                assert block["phasors"] == [(va_m, va_a), (ia_m, ia_a)]  # exact in float32
                assert (block["freq"], block["dfreq"], block["analogs"]) == (freq, dfreq,
                                                                            [analog])
                assert block["digitals"] == []
    finally:
        thread.join(timeout=2.0)
        listener.close()
    assert not errors, errors
    assert not thread.is_alive()
    assert len(received) == 2
    for sent, cmd in zip(received, (CMD_CFG2, CMD_ON), strict=True):
        parsed = parse_frame(sent)  # checks SYNC, FRAMESIZE and CHK of what the client sent
        assert (parsed.kind, parsed.version, parsed.idcode) == ("command", 2, IDCODE)
        assert parsed.body["cmd"] == cmd


# -- CFG-3 (2011 layout) and integer data --------------------------------------------------------


def hand_cfg3(cont_idx: int = 0, data_rate: int = -5) -> bytes:
    payload = struct.pack(">HIH", cont_idx, 1_000_000, 1)  # CONT_IDX, TIME_BASE, NUM_PMU
    payload += name_prefixed("Bus 7 PMU")  # STN, length-prefixed
    payload += struct.pack(">H", IDCODE) + bytes(range(16))  # IDCODE, G_PMU_ID
    payload += struct.pack(">HHHH", 0x0001, 1, 1, 1)  # FORMAT: polar, all 16-bit integer
    payload += name_prefixed("V1") + name_prefixed("Q_svc")
    payload += b"".join(name_prefixed(f"bit{k}" if k % 2 == 0 else "") for k in range(16))
    # PHSCALE: no modification, type 0x01 (voltage, positive sequence), user 0, Y, theta
    payload += struct.pack(">HBBff", 0x0000, 0x01, 0x00, 0.01, 0.0)
    payload += struct.pack(">ff", 0.5, -10.0)  # ANSCALE: M, B
    payload += struct.pack(">HH", 0x0000, 0x8001)  # DIGUNIT
    payload += struct.pack(">fff", INF, INF, INF)  # PMU_LAT, PMU_LON, PMU_ELEV: unspecified
    payload += b"M" + struct.pack(">ii", 100_000, 50_000)  # SVC_CLASS, WINDOW, GRP_DLY (us)
    payload += struct.pack(">HHh", 0x0001, 9, data_rate)  # FNOM 50 Hz, CFGCNT, DATA_RATE
    return framed(5, payload, IDCODE, fracsec=0)


def test_hand_built_cfg3_and_integer_data():
    cfg = parse_frame(hand_cfg3())
    assert cfg.kind == "cfg3"
    c = cfg.body
    assert (c.cont_idx, c.time_base, c.data_rate, c.frames_per_second) == (0, 1_000_000, -5, 0.2)
    p = c.pmus[0]
    assert (p.stn, p.idcode, p.g_pmu_id) == ("Bus 7 PMU", IDCODE, bytes(range(16)))
    assert (p.polar, p.phasor_float, p.analog_float, p.freq_float) == (True, False, False, False)
    assert p.phasor_names == ["V1"] and p.analog_names == ["Q_svc"]
    assert p.digital_names[:3] == ["bit0", "", "bit2"] and len(p.digital_names) == 16
    (scale,) = p.phscale
    assert (scale.modification_flags, scale.is_current, scale.component) == (0, False, 1)
    assert (scale.scale, scale.angle_offset) == (f32(0.01), 0.0)
    assert p.anscale == [(0.5, -10.0)] and p.digunit == [(0x0000, 0x8001)]
    assert (p.lat, p.lon, p.elev) == (INF, INF, INF) and not p.location_specified
    assert (p.svc_class, p.window, p.grp_dly, p.fnom, p.cfgcnt) == ("M", 100_000, 50_000, 50, 9)

    # integer polar phasor: unsigned magnitude x Y, angle in 1e-4 rad; FREQ in mHz off FNOM,
    # DFREQ x 100; analog M x + B
    payload = struct.pack(">HHhhhhH", 0x2000 | 0x0400, 50_000, -15_708, -25, 12, 300, 0x8001)
    data = parse_frame(framed(0, payload, IDCODE), c)
    (block,) = data.body
    assert block["raw"]["phasors"] == [(50_000, -15_708)]
    mag, ang = block["phasors"][0]
    assert mag == pytest.approx(500.0, rel=1e-6) and ang == pytest.approx(-1.5708)
    assert block["freq"] == pytest.approx(49.975) and block["dfreq"] == pytest.approx(0.12)
    assert block["analogs"] == [140.0] and block["digitals"] == [0x8001]
    bits = stat_bits(block["stat"])
    assert bits["pmu_sync"] and bits["config_change"] and not bits["trigger"]

    with pytest.raises(FrameError, match="CONT_IDX"):
        parse_frame(hand_cfg3(cont_idx=1))
    with pytest.raises(FrameError, match="bytes"):  # data frame of the wrong size for the config
        parse_frame(framed(0, payload + b"\0\0", IDCODE), c)


# -- what the client rejects ---------------------------------------------------------------------


def test_stat_bits_by_position():
    assert stat_bits(0) == {"data_error": 0, "pmu_sync": False, "sorting": False,
                            "trigger": False, "config_change": False, "data_modified": False,
                            "time_quality": 0, "unlocked_time": 0, "trigger_reason": 0}
    bits = stat_bits(0b10_1_1_1_1_1_101_10_0111)
    assert (bits["data_error"], bits["time_quality"], bits["unlocked_time"]) == (2, 5, 2)
    assert bits["trigger_reason"] == 7
    assert all(bits[k] for k in ("pmu_sync", "sorting", "trigger", "config_change",
                                 "data_modified"))


def test_rejects_bad_crc_sync_eof_timeout_and_data_without_config():
    a, b = socket.socketpair()
    try:
        client = Client.from_socket(b, idcode=7734, timeout=1.0)
        with pytest.raises(FrameTimeoutError):
            client.read_frame(timeout=0.05)

        a.sendall(PUBLISHED_DATA)  # no configuration yet
        with pytest.raises(FrameError, match="configuration"):
            client.read_frame()

        bad = bytearray(PUBLISHED_HEADER)
        bad[20] ^= 0x01
        a.sendall(bytes(bad) + PUBLISHED_HEADER)
        with pytest.raises(CrcError):
            client.read_frame()
        assert client.read_frame().body == "Hello I'm Header Frame."  # still aligned

        a.sendall(b"\x55" + PUBLISHED_HEADER[1:])
        with pytest.raises(SyncError):
            client.read_frame()
    finally:
        a.close()
        b.close()

    a, b = socket.socketpair()
    client = Client.from_socket(b, idcode=7734, timeout=1.0)
    try:
        a.sendall(PUBLISHED_CFG2[:100])
        a.close()
        with pytest.raises(ConnectionClosedError):
            client.read_frame()
    finally:
        client.close()


def test_parse_frame_rejects_wrong_sizes():
    with pytest.raises(FrameError, match="FRAMESIZE"):
        parse_frame(PUBLISHED_HEADER + b"\0")
    with pytest.raises(FrameError, match="shorter"):
        parse_frame(PUBLISHED_HEADER[:10])
    # a CFG-2 whose body is one byte short of its own field layout (CHK made valid)
    short = framed(3, hand_cfg2()[14:-3], IDCODE)
    with pytest.raises(FrameError, match="body ends"):
        parse_frame(short)
    assert math.isclose(parse_frame(hand_cfg2(data_rate=-2)).body.frames_per_second, 0.5)

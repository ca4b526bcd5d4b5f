"""An independent check of IEEE C37.118.2-2011 traffic: Wireshark's synphasor dissector, via tshark.

`dissect(segments)` takes the payloads of one TCP conversation between a C37.118 client and a
server, in order, as ("to_server" | "to_client", bytes) pairs, writes them to a classic pcap file
(Ethernet + IPv4 + TCP on 127.0.0.1, after a three-way handshake, sequence and ack numbers that
follow the stream; written with struct, see `write_pcap`), runs

    tshark -n -r FILE -d tcp.port==PORT,synphasor -T pdml -o tcp.desegment_tcp_streams:TRUE ...

and returns one dict per C37.118 frame (PDU) that the dissector found, in stream order. TCP
reassembly is tshark's own: a segment may hold several frames back to back, and a frame may be
split over segments (even inside its 4-byte SYNC+FRAMESIZE prefix). A frame whose last bytes never
arrive yields no dict, so compare the count with what you sent.

PDML is used rather than `-T json`/`-T ek` because the dissector puts the measured values (phasor
magnitude and angle, analog values), the station headings and the "no configuration frame found"
note into display text only; PDML keeps that text (`showname`), JSON drops it.

Written against tshark 4.0.17 (Debian 12). The dissector has no preferences: it always verifies
CHK (CRC-CCITT) and reports it in `synphasor.checksum.status`; a bad CRC also raises the expert
error "Bad checksum [should be 0x....]" and the frame body is then not dissected. It decodes data
frames only with the most recent CFG-2 or CFG-3 frame (not CFG-1) seen earlier in the same
conversation, and only when the data frame's size matches that configuration; otherwise the data
frame gets `config_frame` None and no `pmus`, without any expert info.

Keys of every returned dict (all keys are always present; None or empty when they do not apply):

common
    frame           int, number of the pcap packet in which the PDU completed (1-based)
    direction       "to_server" | "to_client" (from that packet's TCP ports)
    type            "data" | "header" | "cfg1" | "cfg2" | "cfg3" | "command" | "unknown", or
                    "malformed" for a PDU that made the dissector throw before it added anything
    frame_type      int, the type bits of SYNC (0..7); None for "malformed"
    version         int, the version bits of SYNC (2 for C37.118.2-2011)
    framesize       int, FRAMESIZE
    idcode          int, IDCODE of the common header
    soc             int, SOC as UTC epoch seconds (parsed from tshark's date text)
    fracsec         int, the 24-bit fraction-of-second count
    fracsec_ms      float | None, tshark's milliseconds (only once it knows TIME_BASE)
    time_quality    int, the message time-quality code (low nibble of the FRACSEC flag byte)
    checksum        int, the CHK field
    checksum_status "good" | "bad" | "unverified" | "not present" | "illegal"
    checksum_ok     bool, checksum_status == "good"
    summary         str, the dissector's one-line heading, e.g. "..., Data Frame [correct]"
    experts         list of {"field", "severity", "group", "message"} for every expert info
                    tshark attached to the frame (severity/group lower-case: "error", "warn",
                    "note", "chat"; "checksum", "malformed", "response", ...)
    malformed       bool, tshark reported "[Malformed Packet]" for this frame
    packet_experts  list of the same dicts, from the other protocols (IP, TCP) of the packet;
                    empty unless the capture itself is off
command frames
    command         int, CMD (1 off, 2 on, 3 send HDR, 4 CFG-1, 5 CFG-2, 6 CFG-3, 8 extended)
    command_name    str, tshark's name for it
header frames
    header_text     str, the header frame's data, decoded as UTF-8
config frames (CFG-1, CFG-2, CFG-3)
    time_base       int, TIME_BASE (the 24-bit resolution, flag byte excluded)
    num_pmu         int
    data_rate       int, DATA_RATE (negative: seconds per frame)
    cont_idx        int | None, CONT_IDX (CFG-3 only)
    stations        list of dicts, one per PMU block:
        name            str, STN (trailing spaces/NULs stripped)
        idcode          int
        freq_float, analog_float, phasor_float, polar    bool, the FORMAT bits
        phasor_names, analog_names, digital_names        list[str] (stripped)
        phasor_units    list["V" | "A"]
        phasor_factors  list[int], PHUNIT conversion factor (CFG-1/2; 10^-5 units)
        analog_units    list[{"kind": str, "factor": int}] (CFG-1/2 ANUNIT)
        digital_masks   list[{"normal": int, "valid": int}] (DIGUNIT)
        fnom            int, 50 or 60
        cfgcnt          int
        (CFG-3 only, else None/empty:)
        gpmuid          str, G_PMU_ID as hex
        phasor_scale    list[{"modification": int, "type": "V" | "A", "component": int,
                             "user_flags": int, "scale": float, "angle_offset": float}]
        analog_scale    list[{"scale": float, "offset": float}]
        latitude, longitude, elevation   float
        svc_class       str, tshark's text ("Monitoring" / "Protection")
        window, group_delay              int (microseconds)
    station_names   list[str], the stations' names
    channel_names   list[str], all channel names: per station phasors, analogs, digital labels
data frames
    config_frame    int | None, the pcap packet of the configuration used; None: not decoded
    pmus            list of dicts, one per PMU block:
        station         str
        stat            int, the STAT word
        phasors         list[{"name", "magnitude", "angle_deg", "real", "imag", "unit", "raw"}]
                        (tshark's text: 3 decimals, angle in degrees, scaled by PHUNIT/PHSCALE
                        for integer phasors; "raw" is the field's bytes as hex)
        freq            float, Hz (float FREQ: tshark's value, about 6 significant digits;
                        integer FREQ: tshark's "actual frequency", 3 decimals)
        freq_deviation_mhz int | None, the integer FREQ field (None for float format)
        rocof           float, Hz/s (integer DFREQ already divided by 100 by tshark)
        freq_raw, rocof_raw  str, the fields' bytes as hex (for exact float comparisons)
        analogs         list[{"name", "value", "raw"}] (value: tshark's text, 3 decimals for
                        floats, the raw integer for integer analogs)
        digitals        list[int]
"""

from __future__ import annotations

import calendar
import functools
import os
import re
import shutil
import struct
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

TSHARK = shutil.which("tshark")

FRAME_TYPES = {0: "data", 1: "header", 2: "cfg1", 3: "cfg2", 4: "command", 5: "cfg3"}
CHECKSUM_STATUS = {0: "bad", 1: "good", 2: "unverified", 3: "not present", 4: "illegal"}
CLIENT_PORT = 50000
_MONTHS = {m: i for i, m in enumerate(calendar.month_abbr) if m}
_NUM = r"[-+]?(?:\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|nan|inf)"
_PHASOR_RE = re.compile(
    rf'Phasor #\d+: "(?P<name>.*)",\s*(?P<mag>{_NUM})(?P<unit>[VA])\s*\u2220\s*(?P<ang>{_NUM})'
    rf"\u00b0\s*alt\s*(?P<re>{_NUM})\+j\s*(?P<im>{_NUM})",
    re.IGNORECASE,
)
_ANALOG_RE = re.compile(rf'Analog value #\d+: "(?P<name>.*)",\s*(?P<val>{_NUM})', re.IGNORECASE)
_SOC_RE = re.compile(r"(\w{3})\s+(\d+), (\d{4}) (\d+):(\d+):(\d+)")


@functools.lru_cache(maxsize=1)
def skip_reason() -> str | None:
    """None when tshark runs and has the synphasor dissector, else why not (for pytest skips)."""
    if TSHARK is None:
        return "tshark not installed (apt-get install tshark)"
    try:
        out = subprocess.run(
            [TSHARK, "-G", "protocols"], capture_output=True, text=True, timeout=30, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"tshark does not run: {exc}"
    if out.returncode != 0:
        return f"tshark -G protocols failed ({out.returncode}): {out.stderr.strip()[:200]}"
    if not re.search(r"\tsynphasor$", out.stdout, re.MULTILINE):
        return "this tshark has no synphasor (IEEE C37.118) dissector"
    return None


# ---------------------------------------------------------------------------- pcap writing


def _ip_checksum(header: bytes) -> int:
    total = sum(struct.unpack(f">{len(header) // 2}H", header))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def write_pcap(path: str | Path, segments: list[tuple[str, bytes]], port: int = 4712) -> None:
    """Write `segments` as one TCP conversation 127.0.0.1:CLIENT_PORT <-> 127.0.0.1:`port`.

    Classic pcap, Ethernet link type; SYN, SYN-ACK, ACK, then one PSH-ACK packet per segment
    (payloads over 65000 bytes are cut into several packets). IPv4 checksums are right; TCP
    checksums are 0 (tshark does not verify them by default, and `dissect` tells it not to).
    """
    if not 0 < port < 65536:
        raise ValueError(f"port out of range: {port}")
    cport = CLIENT_PORT if port != CLIENT_PORT else CLIENT_PORT + 1
    seq = {True: 0x1000_0000, False: 0x5000_0000}  # next sequence number, by "from client"
    records = [struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 262144, 1)]
    count = 0

    def packet(from_client: bool, flags: int, payload: bytes = b"") -> None:
        nonlocal count
        src, dst = (cport, port) if from_client else (port, cport)
        ack = seq[not from_client] if flags & 0x10 else 0
        tcp = struct.pack(
            ">HHIIBBHHH", src, dst, seq[from_client], ack, 5 << 4, flags, 65535, 0, 0
        )
        ip = bytearray(
            struct.pack(
                ">BBHHHBBH4s4s", 0x45, 0, 20 + len(tcp) + len(payload), (count + 1) & 0xFFFF,
                0x4000, 64, 6, 0, b"\x7f\x00\x00\x01", b"\x7f\x00\x00\x01",
            )
        )
        ip[10:12] = struct.pack(">H", _ip_checksum(bytes(ip)))
        frame = b"\x00\x00\x00\x00\x00\x02" + b"\x00\x00\x00\x00\x00\x01" + b"\x08\x00"
        frame += bytes(ip) + tcp + payload
        usec = count * 100
        records.append(
            struct.pack("<IIII", 1_700_000_000 + usec // 1_000_000, usec % 1_000_000,
                        len(frame), len(frame))
            + frame
        )
        count += 1
        seq[from_client] = (seq[from_client] + len(payload) + (1 if flags & 0x02 else 0)) % 2**32

    packet(True, 0x02)  # SYN
    packet(False, 0x12)  # SYN, ACK
    packet(True, 0x10)  # ACK
    for direction, payload in segments:
        if direction not in ("to_server", "to_client"):
            raise ValueError(f"direction must be 'to_server' or 'to_client', not {direction!r}")
        for start in range(0, len(payload), 65000):
            packet(direction == "to_server", 0x18, bytes(payload[start : start + 65000]))
    Path(path).write_bytes(b"".join(records))


# ---------------------------------------------------------------------------- PDML reading


def _int(text: str) -> int:
    text = text.strip()
    return int(text, 16) if text.lower().startswith("0x") else int(text)


def _name(text: str) -> str:
    return text.rstrip(" \x00")


def _quoted(text: str) -> str:
    match = re.search(r'"(.*)"', text)
    return _name(match.group(1)) if match else ""


def _walk(elem: ET.Element):
    for child in elem:
        yield child
        yield from _walk(child)


def _find(elem: ET.Element, name: str) -> ET.Element | None:
    return next((e for e in _walk(elem) if e.get("name") == name), None)


def _findall(elem: ET.Element, name: str) -> list[ET.Element]:
    return [e for e in _walk(elem) if e.get("name") == name]


def _show(elem: ET.Element, name: str) -> str | None:
    found = _find(elem, name)
    return None if found is None else found.get("show")


def _showname(elem: ET.Element, name: str) -> str:
    found = _find(elem, name)  # (an Element with no children is falsy: compare with None)
    return "" if found is None else found.get("showname") or ""


def _text_items(elem: ET.Element, prefix: str) -> list[ET.Element]:
    """Children that are text-only tree items whose text starts with `prefix`."""
    return [c for c in elem if not c.get("name") and (c.get("show") or "").startswith(prefix)]


def _heading_hex(elem: ET.Element, prefix: str) -> int | None:
    """The number after `prefix` in the first text-only item below `elem` that starts with it."""
    for e in _walk(elem):
        text = e.get("show") or ""
        if not e.get("name") and text.startswith(prefix):
            return _int(text[len(prefix):])
    return None


def _experts(elem: ET.Element) -> list[dict[str, str]]:
    found = []
    for e in _findall(elem, "_ws.expert"):
        first = next(iter(e), None)
        severity = _showname(e, "_ws.expert.severity")
        group = _showname(e, "_ws.expert.group")
        found.append({
            "field": first.get("name", "") if first is not None else "",
            "severity": severity.split(": ", 1)[-1].lower(),
            "group": group.split(": ", 1)[-1].lower(),
            "message": _show(e, "_ws.expert.message") or "",
        })
    return found


def _soc(text: str | None) -> int | None:
    match = _SOC_RE.search(text or "")
    if not match or match.group(1) not in _MONTHS:
        return None
    mon, day, year, hh, mm, ss = match.groups()
    return calendar.timegm((int(year), _MONTHS[mon], int(day), int(hh), int(mm), int(ss)))


def _blank(frame: int, direction: str) -> dict[str, Any]:
    return {
        "frame": frame, "direction": direction, "type": "unknown", "frame_type": None,
        "version": None, "framesize": None, "idcode": None, "soc": None, "fracsec": None,
        "fracsec_ms": None, "time_quality": None, "checksum": None, "checksum_status": None,
        "checksum_ok": False, "summary": "", "experts": [], "malformed": False,
        "packet_experts": [], "command": None, "command_name": None, "header_text": None,
        "time_base": None, "num_pmu": None, "data_rate": None, "cont_idx": None,
        "stations": [], "station_names": [], "channel_names": [], "config_frame": None,
        "pmus": [],
    }


def _names(group: ET.Element) -> list[str]:
    names = []
    for child in group:
        if child.get("name") == "synphasor.channel_name":
            names.append(_name(child.get("show") or ""))
        else:  # CFG-3: a heading item holding chnam_len and chnam
            chnam = _show(child, "synphasor.conf.chnam")
            names.append(_name(chnam if chnam is not None else _quoted(child.get("show") or "")))
    return names


def _station(block: ET.Element) -> dict[str, Any]:
    def flag(name: str) -> bool:
        return _show(block, name) == "1"

    st: dict[str, Any] = {
        "name": _name(_show(block, "synphasor.station_name") or _quoted(block.get("show") or "")),
        "idcode": _int(_show(block, "synphasor.idcode_data_source") or "-1"),
        "freq_float": flag("synphasor.conf.dfreq_format"),
        "analog_float": flag("synphasor.conf.analog_format"),
        "phasor_float": flag("synphasor.conf.phasor_format"),
        "polar": flag("synphasor.conf.phasor_notation"),
        "phasor_names": [], "analog_names": [], "digital_names": [],
        "phasor_units": [], "phasor_factors": [], "analog_units": [], "digital_masks": [],
        "fnom": None, "cfgcnt": None, "gpmuid": None, "phasor_scale": [], "analog_scale": [],
        "latitude": None, "longitude": None, "elevation": None, "svc_class": None,
        "window": None, "group_delay": None,
    }
    for key, prefix in (("phasor_names", "Phasor names"), ("analog_names", "Analog values ("),
                        ("digital_names", "Digital status labels")):
        for group in _text_items(block, prefix):
            st[key] += _names(group)
    for e in _findall(block, "synphasor.conversion_factor"):  # CFG-1/2 PHUNIT
        sn = e.get("showname") or ""
        factor = re.search(r"factor: (\d+)", sn)
        st["phasor_factors"].append(int(factor.group(1)) if factor else None)
        st["phasor_units"].append("A" if "Ampere" in sn else "V")
    for e in _findall(block, "synphasor.factor_for_analog_value"):  # CFG-1/2 ANUNIT
        unit = re.search(r": (.*), value: ", e.get("showname") or "")
        st["analog_units"].append(
            {"kind": unit.group(1) if unit else "", "factor": _int(e.get("show") or "0")}
        )
    normals = _findall(block, "synphasor.status_word_mask.normal_state")
    valids = _findall(block, "synphasor.status_word_mask.valid_bits")
    for normal, valid in zip(normals, valids, strict=False):
        st["digital_masks"].append(
            {"normal": _int(normal.get("show") or "0"), "valid": _int(valid.get("show") or "0")}
        )
    for group in _text_items(block, "Phasor scaling"):  # CFG-3 PHSCALE
        for ph in group:
            kind = _show(ph, "synphasor.conf.phasor_type")
            st["phasor_scale"].append({
                "modification": _heading_hex(ph, "Modification Flags: "),
                "type": "A" if kind == "1" else "V",
                "component": _int(_show(ph, "synphasor.conf.phasor_component") or "0"),
                "user_flags": _heading_hex(ph, "User designated flags: "),
                "scale": float(_show(ph, "synphasor.conf.phasor_scale_factor") or "nan"),
                "angle_offset": float(_show(ph, "synphasor.conf.phasor_angle_offset") or "nan"),
            })
            st["phasor_units"].append("A" if kind == "1" else "V")
    for scale, offset in zip(_findall(block, "synphasor.conf.analog_scale_factor"),
                             _findall(block, "synphasor.conf.analog_offset"), strict=False):
        st["analog_scale"].append({
            "scale": float(scale.get("show") or "nan"),
            "offset": float(offset.get("show") or "nan"),
        })
    gpmuid = _find(block, "synphasor.gpmuid")
    if gpmuid is not None:
        st["gpmuid"] = gpmuid.get("value")
    for key, field, conv in (
        ("latitude", "synphasor.conf.pmu_latitude", float),
        ("longitude", "synphasor.conf.pmu_longitude", float),
        ("elevation", "synphasor.conf.pmu_elevation", float),
        ("svc_class", "synphasor.conf.svc_class", str),
        ("window", "synphasor.conf.window", _int),
        ("group_delay", "synphasor.conf.grp_dly", _int),
        ("cfgcnt", "synphasor.conf.cfgcnt", _int),
    ):
        text = _show(block, field)
        if text is not None:
            st[key] = conv(text)
    fnom = _find(block, "synphasor.conf.fnom")
    if fnom is not None:
        hz = re.search(r"(\d+)\s*Hz", fnom.get("showname") or "")
        st["fnom"] = int(hz.group(1)) if hz else None
    return st


def _pmu(block: ET.Element) -> dict[str, Any]:
    flags = next(iter(_text_items(block, "Flags")), None)
    pmu: dict[str, Any] = {
        "station": _quoted(block.get("show") or ""),
        "stat": _int("0x" + flags.get("value", "")) if flags is not None and flags.get("value")
        else None,
        "phasors": [], "freq": None, "freq_deviation_mhz": None, "rocof": None,
        "freq_raw": None, "rocof_raw": None, "analogs": [], "digitals": [],
    }
    for e in _findall(block, "synphasor.phasor"):
        m = _PHASOR_RE.search(e.get("showname") or "")
        ph: dict[str, Any] = {"name": _name(e.get("show") or ""), "magnitude": None,
                              "angle_deg": None, "real": None, "imag": None, "unit": None,
                              "raw": e.get("value")}
        if m:
            ph.update(magnitude=float(m["mag"]), angle_deg=float(m["ang"]), real=float(m["re"]),
                      imag=float(m["im"]), unit=m["unit"].upper())
        pmu["phasors"].append(ph)
    freq = _find(block, "synphasor.actual_frequency_value")
    if freq is not None:
        pmu["freq"], pmu["freq_raw"] = float(freq.get("show") or "nan"), freq.get("value")
    dev = _find(block, "synphasor.frequency_deviation_from_nominal")
    if dev is not None:
        pmu["freq_deviation_mhz"], pmu["freq_raw"] = _int(dev.get("show") or "0"), dev.get("value")
        actual = re.search(rf"actual frequency: ({_NUM})", dev.get("showname") or "", re.I)
        pmu["freq"] = float(actual.group(1)) if actual else None
    rocof = _find(block, "synphasor.rate_change_frequency")
    if rocof is not None:
        pmu["rocof"], pmu["rocof_raw"] = float(rocof.get("show") or "nan"), rocof.get("value")
    for e in _findall(block, "synphasor.analog_value"):
        m = _ANALOG_RE.search(e.get("showname") or "")
        pmu["analogs"].append({"name": _name(e.get("show") or ""),
                               "value": float(m["val"]) if m else None, "raw": e.get("value")})
    pmu["digitals"] = [_int(e.get("show") or "0")
                       for e in _findall(block, "synphasor.digital_status_word")]
    return pmu


def _pdu(proto: ET.Element, frame: int, direction: str) -> dict[str, Any]:
    pdu = _blank(frame, direction)
    pdu["summary"] = proto.get("showname") or ""
    pdu["experts"] = _experts(proto)
    ftype = _show(proto, "synphasor.frtype")
    if ftype is not None:
        pdu["frame_type"] = _int(ftype)
        pdu["type"] = FRAME_TYPES.get(pdu["frame_type"], "unknown")
    for key, field in (("version", "synphasor.version"), ("framesize", "synphasor.frsize"),
                       ("idcode", "synphasor.idcode_stream_source"),
                       ("fracsec", "synphasor.fracsec_raw"),
                       ("time_quality", "synphasor.timeqal.timequalindic"),
                       ("checksum", "synphasor.checksum")):
        text = _show(proto, field)
        if text is not None:
            pdu[key] = _int(text)
    pdu["soc"] = _soc(_show(proto, "synphasor.soc"))
    ms = _show(proto, "synphasor.fracsec_ms")
    pdu["fracsec_ms"] = float(ms) if ms is not None else None
    status = _show(proto, "synphasor.checksum.status")
    if status is not None:
        pdu["checksum_status"] = CHECKSUM_STATUS.get(_int(status), status)
    pdu["checksum_ok"] = pdu["checksum_status"] == "good"

    body = _find(proto, "synphasor.data")
    if body is None:
        return pdu
    if pdu["type"] == "header" and pdu["checksum_ok"]:
        pdu["header_text"] = bytes.fromhex(body.get("value") or "").decode("utf-8", "replace")
    command = _find(body, "synphasor.command")
    if command is not None:
        pdu["command"] = _int(command.get("show") or "0")
        name = re.search(r"Command: (.*) \(0x", command.get("showname") or "")
        pdu["command_name"] = name.group(1) if name else None
    if pdu["type"] in ("cfg1", "cfg2", "cfg3"):
        for key, field in (("time_base", "synphasor.conf.timebase"),
                           ("num_pmu", "synphasor.conf.numpmu"),
                           ("data_rate", "synphasor.rate_of_transmission"),
                           ("cont_idx", "synphasor.conf.contindx")):
            text = _show(body, field)
            if text is not None:
                pdu[key] = _int(text)
        pdu["stations"] = [_station(b) for b in _text_items(body, "Station #")]
        pdu["station_names"] = [s["name"] for s in pdu["stations"]]
        pdu["channel_names"] = [n for s in pdu["stations"]
                                for n in s["phasor_names"] + s["analog_names"] + s["digital_names"]]
    if pdu["type"] == "data":
        conf = _show(body, "synphasor.data.conf_frame")
        pdu["config_frame"] = _int(conf) if conf is not None else None
        pdu["pmus"] = [_pmu(b) for b in _text_items(body, "Station: ")]
    return pdu


def parse_pdml(pdml: str, port: int = 4712) -> list[dict[str, Any]]:
    """The PDU dicts (see the module docstring) from tshark's PDML output."""
    root = ET.fromstring(pdml)
    pdus: list[dict[str, Any]] = []
    for packet in root.iter("packet"):
        frame = _int(_show(packet, "frame.number") or "0")
        protos = list(packet.findall("proto"))
        tcp = next((p for p in protos if p.get("name") == "tcp"), None)
        direction = "to_client"
        pdu_sizes = 0
        if tcp is not None:
            direction = "to_server" if _show(tcp, "tcp.dstport") == str(port) else "to_client"
            pdu_sizes = len([e for e in tcp if e.get("name") == "tcp.pdu.size"])
        others = [e for p in protos if p.get("name") not in ("synphasor", "_ws.malformed")
                  for e in _experts(p)]
        found: list[dict[str, Any]] = []
        missing = pdu_sizes - sum(p.get("name") == "synphasor" for p in protos)
        for proto in protos:
            if proto.get("name") == "synphasor":
                found.append(_pdu(proto, frame, direction))
            elif proto.get("name") == "_ws.malformed":
                if missing > 0 or not found:  # the dissector threw before adding its tree
                    missing -= 1
                    found.append(_blank(frame, direction) | {"type": "malformed"})
                found[-1]["malformed"] = True
                found[-1]["experts"] += _experts(proto)
                found[-1]["summary"] = found[-1]["summary"] or (proto.get("showname") or "")
        for pdu in found:
            pdu["packet_experts"] = list(others)
        pdus += found
    return pdus


def dissect(
    segments: list[tuple[str, bytes]], port: int = 4712, timeout: float = 60.0
) -> list[dict[str, Any]]:
    """Run tshark's synphasor dissector over one TCP conversation; one dict per C37.118 frame.

    `segments`: ("to_server" | "to_client", payload) in stream order; `port`: the server's TCP
    port. Raises RuntimeError when tshark is missing or fails.
    """
    reason = skip_reason()
    if reason is not None or TSHARK is None:
        raise RuntimeError(reason or "tshark not installed")
    with tempfile.TemporaryDirectory(prefix="tshark_synphasor_") as tmp:
        pcap = Path(tmp) / "conversation.pcap"
        write_pcap(pcap, segments, port)
        # a private, empty configuration directory: no personal preferences or disabled
        # protocols of whoever runs the tests
        env = dict(os.environ, WIRESHARK_CONFIG_DIR=tmp, LC_ALL="C.UTF-8")
        cmd = [
            TSHARK, "-n", "-r", str(pcap), "-d", f"tcp.port=={port},synphasor", "-T", "pdml",
            "-o", "tcp.desegment_tcp_streams:TRUE", "-o", "tcp.analyze_sequence_numbers:TRUE",
            "-o", "tcp.check_checksum:FALSE", "-o", "ip.check_checksum:TRUE",
        ]
        out = subprocess.run(cmd, capture_output=True, timeout=timeout, env=env, check=False)
    if out.returncode != 0:
        raise RuntimeError(
            f"tshark failed ({out.returncode}): {out.stderr.decode(errors='replace')[-2000:]}"
        )
    return parse_pdml(out.stdout.decode("utf-8", errors="replace"), port)

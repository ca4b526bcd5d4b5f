"""What the C37.118 PMU costs the paced loop: the emulator's step compute time with the stream
at 50 frames/s to three clients against the same run without it, in alternating real-time
runs of one sitting (so both see the same machine), beside the platform floor measured then.

The clients run in this process (one thread each), as a PDC would: CFG-2, turn on, read every
data frame; their frame counts and inter-arrival times give the real-time frame rate.
"""

import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from bridge.c37118 import CMD_CFG2, CMD_ON, MIN_FRAME, TYPE_DATA, encode_command
from tools.bench.floor import FLOOR_LATE_US, platform_floor

CLIENTS = 3
RATE = 50
TARGET_RATIO = 1.1
"""The issue's bound on p50 and p99 of the step compute time, with the PMU over without."""
RT_FLAGS = ["--rt-priority", "80", "--mlock"]


def _client(port: int, until: float, result: dict) -> None:
    """One PDC-like reader until the stream closes or ``until`` (monotonic s): it asks for
    CFG-2, turns the stream on and cuts what arrives into frames by FRAMESIZE (no CRC or
    parse: the clients are the bench's equipment, their CPU not the PMU's cost)."""
    sock = None
    while sock is None and time.monotonic() < until:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=0.5)
        except OSError:
            time.sleep(0.05)
    if sock is None:
        result["error"] = "never connected"
        return
    arrivals: list[int] = []
    buffer = bytearray()
    with sock:
        sock.sendall(encode_command(1, CMD_CFG2) + encode_command(1, CMD_ON))
        sock.settimeout(0.5)
        while time.monotonic() < until:
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            if not data:
                break
            now = time.monotonic_ns()
            buffer += data
            while len(buffer) >= 4 and len(buffer) >= (size := int.from_bytes(buffer[2:4])):
                if size < MIN_FRAME:
                    result["error"] = f"FRAMESIZE {size}"
                    return
                if buffer[1] >> 4 & 0x7 == TYPE_DATA:
                    arrivals.append(now)
                del buffer[:size]
    gaps_ms = np.diff(np.array(arrivals)) / 1e6 if len(arrivals) > 1 else np.zeros(1)
    span = (arrivals[-1] - arrivals[0]) / 1e9 if len(arrivals) > 1 else 0.0
    result.update({"data_frames": len(arrivals),
                   "frames_per_s": (len(arrivals) - 1) / span if span else 0.0,
                   "gap_ms": {"p50": float(np.percentile(gaps_ms, 50)),
                              "p99": float(np.percentile(gaps_ms, 99)),
                              "max": float(gaps_ms.max())}})


def _run(case: str, seconds: float, out: Path) -> dict:
    from tools.drivers.pair import free_port, load_stats, run_pair

    pmu: list[str] = []
    clients: list[dict] = []
    threads = []
    if case == "pmu":
        port = free_port()
        pmu = ["--pmu", f"tcp/127.0.0.1:{port}", "--pmu-rate", str(RATE)]
        until = time.monotonic() + seconds + 60
        for _ in range(CLIENTS):
            clients.append({})
            threads.append(threading.Thread(target=_client, args=(port, until, clients[-1]),
                                            daemon=True))
            threads[-1].start()
    code = run_pair("I-A", seconds, out, extra_emulator=[*RT_FLAGS, "--cpu", "0", *pmu],
                    extra_controller=[*RT_FLAGS, "--cpu", "1"], quiet=True)
    for thread in threads:
        thread.join(10)
    stats = load_stats(out)
    emulator = stats.get("emulator")
    if emulator is None:
        return {"case": case, "exit_code": code, "error": "no emulator stats"}
    compute = emulator["timing"]["compute"]
    return {"case": case, "exit_code": code, "steps": emulator["steps"],
            "compute_us": {k: compute[k] for k in ("p50_us", "p99_us", "p99.9_us", "max_us")},
            "overruns": emulator["deadline"]["misses"],
            "reanchors": emulator["overrun_policy"]["reanchors"],
            "pmu": None if emulator["pmu"] is None else {
                k: emulator["pmu"][k] for k in ("frames_sent", "clients_accepted",
                                                "samples_dropped", "lagging", "error")},
            "clients": clients}


def pmu_bench(seconds: float = 30.0, rounds: int = 4) -> dict:
    """``rounds`` pairs of runs, the order alternating (without, with; with, without; ...).
    The ratios are of the medians over each case's runs; ``plain_spread`` (the largest over
    the smallest p50 and p99 among the runs without the PMU) is what the same setting varies
    by from run to run on this machine, the ratio's noise."""
    floor = platform_floor(seconds)
    late = f"late_over_{FLOOR_LATE_US:g}_us"
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for case in (("plain", "pmu") if r % 2 == 0 else ("pmu", "plain")):
                runs.append(_run(case, seconds, Path(tmp) / f"{r}-{case}"))
    ok = [run for run in runs if "error" not in run]

    def median(case: str, key: str) -> float:
        return float(np.median([run["compute_us"][key] for run in ok if run["case"] == case]))

    result: dict[str, Any] = {
        "seconds": seconds, "rounds": rounds, "clients": CLIENTS, "rate": RATE,
        "platform_floor": {"seconds": floor["seconds"], late: floor[late],
                           "wake_late_us": floor["wake_late_us"]},
        "runs": runs}
    if {run["case"] for run in ok} != {"plain", "pmu"}:
        result["targets"] = {"error": "a case has no successful run"}
        return result
    frame_rates = [c.get("frames_per_s", 0.0) for run in ok if run["case"] == "pmu"
                   for c in run["clients"]]
    ratios = {key: median("pmu", key) / median("plain", key) for key in ("p50_us", "p99_us")}
    plain = [run["compute_us"] for run in ok if run["case"] == "plain"]
    result["targets"] = {
        "compute_p50_ratio": ratios["p50_us"], "compute_p99_ratio": ratios["p99_us"],
        "within_1_1": all(v <= TARGET_RATIO for v in ratios.values()),
        "plain_spread": {key: max(c[key] for c in plain) / min(c[key] for c in plain)
                         for key in ("p50_us", "p99_us")},
        "overruns_per_run": {case: [run["overruns"] for run in ok if run["case"] == case]
                             for case in ("plain", "pmu")},
        "platform_floor_late_per_run": floor[late] * seconds / floor["seconds"],
        "client_frames_per_s": {"min": min(frame_rates), "max": max(frame_rates)}}
    return result


"""The HIL link over a lossy network: emulator and controller in two network namespaces.

Each test builds its own namespace pair (``tools.harness.netns``), starts the emulator in one
and the controller in the other with ``ip netns exec``, injects loss with a random DROP rule on the
receiving side, and reads both stats files. An event logger beside the emulator (on the
emulator namespace's loopback, which no rule touches) times the watchdog events.
"""

import itertools
import json
import subprocess
import sys
import time
import uuid
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from bridge.wire import EVENT_WATCHDOG_CLEAR, EVENT_WATCHDOG_TRIP
from tools.drivers.pair import child_commands, stop_process
from tools.harness import netns

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def _needs_namespaces() -> None:
    """Skip, with the reason, where namespaces, veth or a DROP rule cannot be made (probed
    when a test here runs, not when the suite is collected)."""
    ok, why = netns.available()
    if not ok:
        pytest.skip(why)

ROOT = Path(__file__).resolve().parents[1]
PORT = 7447
LOGGER_PORT = 7448
"""The emulator also listens on its namespace's loopback here, for the event logger."""
START_TIMEOUT_S = 60.0
GRACE_S = 15.0
WATCH_AFTER_S = 1.0
"""How long the sends are watched after a burst: the first retransmission after a 0.5 s
blackout comes 0.1-0.2 s after it (retransmission timeouts 0.2 s, then 0.4 s)."""
LOSSLESS_END_S = 2.0
"""The steady loss ends this long (wall time) before the run does: the stop event and the
streams' last frames then arrive (a lost stop event leaves the controller waiting 20 s for
an emulator to come back), and no frame at a stream's end is lost unseen."""

@dataclass
class NetRun:
    """What one run in the namespace pair left: exit codes, stats, events, rule times."""

    codes: dict[str, int]
    emulator: dict
    controller: dict
    events: list[tuple[int, int, int, float, float]]
    """(code, send_ns, received_ns, plant_time, value), monotonic ns (one clock on a host)."""
    burst_ns: tuple[int, int, int, int] | None
    """Monotonic ns: burst rule being added, added, being removed, removed."""
    dropped: dict[str, int]
    """Packets the DROP rules dropped, by receiver ("emulator", "controller") and "burst"."""
    udp: dict[str, dict[str, int]]
    """Each namespace's UDP counters at the end (RcvbufErrors: full socket buffers)."""
    veth: dict[str, dict[str, int]]
    """Each side's veth counters at the end (drops the kernel made between the two)."""
    trajectory: np.ndarray
    wall_s: float
    logs: dict[str, str] = field(default_factory=dict)
    send_queues: list[netns.SendQueue] = field(default_factory=list)
    """The emulator's TCP send queue, read around the burst (``watch``)."""

    def event_times(self, code: int) -> list[int]:
        """The emulator's send times (monotonic ns) of its events with this code."""
        return [e[1] for e in self.events if e[0] == code]


def _wait_started(out: Path, procs: list[subprocess.Popen], timeout: float) -> None:
    """Until the emulator's paced loop has written its first stats file (its step 0)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (out / "emulator-stats.json").exists():
            return
        if any(p.poll() is not None for p in procs):
            raise AssertionError("a process ended before the run started")
        time.sleep(0.05)
    raise AssertionError(f"the run did not start within {timeout:g} s")


def _blackout(ns: str, at: float, length: float, watch_port: int | None
              ) -> tuple[tuple[int, int, int, int], int, list[netns.SendQueue]]:
    """100 % loss on ``ns``'s INPUT from monotonic time ``at`` for ``length`` s. Returns the
    monotonic ns of its rule being added, added, being removed and stopped; the packets it
    dropped; with ``watch_port``, the TCP send queues on that port from just before the rule
    until ``WATCH_AFTER_S`` after it."""
    time.sleep(max(0.0, at - time.monotonic()))
    with ExitStack() as watching:
        queues = (watching.enter_context(netns.watch_send_queues(ns, watch_port))
                  if watch_port is not None else [])
        adding = time.monotonic_ns()
        with netns.drop_rule(ns, 1.0) as rule:
            added = time.monotonic_ns()
            time.sleep(length)
            removing = time.monotonic_ns()
        if watch_port is not None:
            time.sleep(WATCH_AFTER_S)
    assert rule.stopped_ns is not None, "set when the rule is removed"
    return (adding, added, removing, rule.stopped_ns), rule.dropped(), queues


def run_in_namespaces(out: Path, transport: str, duration: float, loss: float = 0.0,
                      burst: tuple[float, float] | None = None,
                      scenario: str = "I-A", watch: bool = False) -> NetRun:
    """One real-time run with the emulator in namespace A and the controller in B.

    ``loss``: drop probability on both receivers' INPUT (both directions) from the first
    step on (not during the handshake and declarations: over UDP a lost declaration would
    silently cut a key off) until ``LOSSLESS_END_S`` before the end. ``burst = (start,
    length)``: 100 % loss on the emulator's INPUT (the controls) from ``start`` s after the
    first step, for ``length`` s. ``watch`` (TCP): the emulator's send queue is read from the
    burst's start until ``WATCH_AFTER_S`` after it. Rule counts are read once the rules are
    gone (final).
    """
    if watch and transport != "tcp":
        raise ValueError("only a TCP socket has a send queue to watch")
    out.mkdir(parents=True, exist_ok=True)
    run_id = uuid.uuid4().hex[:12]
    prefix = f"upfc-hil/{run_id}"
    started = time.monotonic()
    with netns.veth_pair("upfc") as (ns_a, ns_b, addr_a, _addr_b):
        endpoint = f"{transport}/{addr_a}:{PORT}"
        # the fixed add-on: a new control value every period, which the accounting below
        # reads (the self-tuning one holds its probe 100 ms while it commissions itself)
        emulator_cmd, controller_cmd = child_commands(
            scenario, duration, out, "realtime", run_id, PORT,
            ["--listen", f"tcp/127.0.0.1:{LOGGER_PORT}"], ["--addon", "pi+st-fixed"])
        emulator_cmd[emulator_cmd.index("--listen") + 1] = endpoint
        controller_cmd[controller_cmd.index("--connect") + 1] = endpoint
        logger_cmd = [sys.executable, "-m", "tools.harness.event_logger", prefix,
                      f"tcp/127.0.0.1:{LOGGER_PORT}", str(START_TIMEOUT_S + duration)]
        logs = {role: (out / f"{role}.log").open("w") for role in ("emulator", "controller")}
        procs: dict[str, subprocess.Popen] = {}
        burst_ns = None
        dropped: dict[str, int] = {}
        queues: list[netns.SendQueue] = []
        try:
            procs["emulator"] = subprocess.Popen(netns.in_ns(ns_a, *emulator_cmd), cwd=ROOT,
                                                 stdout=logs["emulator"],
                                                 stderr=subprocess.STDOUT)
            procs["logger"] = subprocess.Popen(netns.in_ns(ns_a, *logger_cmd), cwd=ROOT,
                                               stdout=subprocess.PIPE, text=True)
            ready = procs["logger"].stdout.readline().strip()  # bounded: the logger's limit
            assert ready == "ready", "the event logger never saw the emulator"
            procs["controller"] = subprocess.Popen(netns.in_ns(ns_b, *controller_cmd),
                                                   cwd=ROOT, stdout=logs["controller"],
                                                   stderr=subprocess.STDOUT)
            paced = [procs["emulator"], procs["controller"]]
            _wait_started(out, paced, START_TIMEOUT_S)
            t0 = time.monotonic()
            with ExitStack() as rules:
                steady = {role: rules.enter_context(netns.drop_rule(ns, loss))
                          for role, ns in (("emulator", ns_a), ("controller", ns_b)) if loss}
                if burst is not None:
                    burst_ns, dropped["burst"], queues = _blackout(
                        ns_a, t0 + burst[0], burst[1], PORT if watch else None)
                if steady:
                    time.sleep(max(0.0, t0 + duration - LOSSLESS_END_S - time.monotonic()))
            dropped.update({role: rule.dropped() for role, rule in steady.items()})
            # the emulator ends by itself after `duration` of plant time; bounded waits
            procs["emulator"].wait(duration + START_TIMEOUT_S)
            procs["controller"].wait(GRACE_S)  # it stops on the emulator's stop event
            udp = {"emulator": netns.udp_counters(ns_a), "controller": netns.udp_counters(ns_b)}
            veth = {"emulator": netns.veth_counters(ns_a),
                    "controller": netns.veth_counters(ns_b)}
            events_json, _ = procs["logger"].communicate(timeout=GRACE_S)
        finally:
            for proc in procs.values():
                stop_process(proc, GRACE_S)
            for log in logs.values():
                log.close()
    events = [tuple(e) for e in json.loads(events_json.strip().splitlines()[-1])]
    return NetRun(
        codes={role: p.returncode for role, p in procs.items()},
        emulator=json.loads((out / "emulator-stats.json").read_text()),
        controller=json.loads((out / "controller-stats.json").read_text()),
        events=events, burst_ns=burst_ns, dropped=dropped, udp=udp, veth=veth,
        trajectory=np.load(out / "emulator-trajectory.npy"),
        wall_s=time.monotonic() - started,
        logs={role: (out / f"{role}.log").read_text() for role in ("emulator", "controller")},
        send_queues=queues)


def control_holds_ms(run: NetRun, after_s: float = 2.0) -> np.ndarray:
    """Plant time (ms, one per step) between successive new controls, from ``after_s`` on.

    From the trajectory's applied input: a new control changes it (a watchdog trip sets 0,
    which is not a control); holds at the saturation limit are left out (consecutive
    saturated controls are equal) and so is the fault transient before ``after_s``."""
    t, u = run.trajectory[:, 0], run.trajectory[:, 1]
    limit = np.abs(u).max()
    change = np.flatnonzero(np.diff(u) != 0) + 1
    new = change[(u[change] != 0) & (t[change] >= after_s)]
    holds = np.diff(new).astype(float) * run.emulator["dt_s"] * 1e3
    return holds[np.abs(u[new[:-1]]) < limit]


def summary(run: NetRun) -> dict:
    """The figures the report quotes: accounting, stalls, latency tails."""
    e, c = run.emulator, run.controller
    holds = np.r_[0.0, control_holds_ms(run)]

    def tail(series: dict) -> dict:
        return {k[:-3]: round(series[k] / 1e3, 2) for k in ("p50_us", "p99_us", "max_us")}

    return {
        "wall_s": round(run.wall_s, 1), "codes": run.codes, "dropped": run.dropped,
        "rcvbuf_errors": {role: run.udp[role]["RcvbufErrors"] for role in run.udp},
        "sndbuf_errors": {role: run.udp[role]["SndbufErrors"] for role in run.udp},
        "veth": {role: {k: v for k, v in run.veth[role].items() if v or "packets" in k}
                 for role in run.veth},
        "meas": {"published": e["measurements_published"], "accepted": c["frames"]["accepted"],
                 "gaps": c["frames"]["gaps"], "rejected": c["frames"]["rejected_total"]},
        "ctrl": {"published": c["controls_published"], "accepted": e["frames"]["accepted"],
                 "gaps": e["frames"]["gaps"], "rejected": e["frames"]["rejected_total"],
                 "applied": e["controls_applied"]},
        "stale": {"emulator_periods": e["frames"]["stale"],
                  "controller_cycles": c["frames"]["stale"]},
        "watchdog_trips": e["watchdog"]["trips"],
        "overruns": e["deadline"]["misses"], "steps_skipped": e["overrun_policy"]["steps_skipped"],
        "control_hold_ms": {"max": float(holds.max()), "over_60": int((holds > 60).sum()),
                            "over_30": int((holds > 30).sum())},
        "loop_latency_ms": tail(e["timing"]["loop_latency"]),
        "control_age_ms": tail(e["timing"]["control_age"]),
        "measurement_age_ms": tail(c["timing"]["measurement_age"]),
    }


def report(name: str, run: NetRun, out: Path) -> dict:
    """Print the figures (``pytest -s`` shows them) and keep them in the run folder."""
    figures = summary(run)
    (out / "netns-summary.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(f"\n{name}: {json.dumps(figures)}")
    return figures


def assert_completed(run: NetRun, duration: float) -> None:
    """Both processes ended cleanly after the whole run, and the controller did run."""
    assert run.codes == {"emulator": 0, "logger": 0, "controller": 0}, run.logs
    assert run.emulator["steps"] == round(duration / 1e-3)
    assert run.emulator["stopped_by"] == "end"
    assert run.controller["stopped_by"] == "end"
    assert run.emulator["measurements_published"] == run.emulator["steps"]
    assert run.controller["controls_published"] > 0.5 * duration / 0.02, "the controller " \
        "hardly ran (it phases its grid on a sample measurement: an overloaded machine?)"


TAIL = 3
"""Frames at either end of a stream that no later frame reveals as lost, allowed: controls
answering the emulator's last measurements after it stopped (1-2 here), a stream's last
frame dropped (1 % each), measurements sent before the controller's subscription arrived
(0 measured: it is declared before the emulator sees the controller)."""


def assert_accounted(run: NetRun) -> None:
    """published = accepted + gaps (+ rejected) + at most TAIL unseen at the ends."""
    e, c = run.emulator, run.controller
    assert e["frames"]["rejected_total"] == 0
    assert c["frames"]["rejected_total"] == 0
    unseen_meas = e["measurements_published"] - c["frames"]["accepted"] - c["frames"]["gaps"]
    unseen_ctrl = c["controls_published"] - e["frames"]["accepted"] - e["frames"]["gaps"]
    assert 0 <= unseen_meas <= TAIL
    assert 0 <= unseen_ctrl <= TAIL


def binomial_band(n: int, p: float, sigmas: float = 5.0) -> tuple[float, float]:
    """Where a count of Binomial(n, p) losses lies but for ~1e-6 of runs."""
    sd = (n * p * (1 - p)) ** 0.5
    return n * p - sigmas * sd, n * p + sigmas * sd


LOSS = 0.01
DURATION_S = 12.0


def test_namespace_pair_and_rules_are_removed_even_on_failure() -> None:
    """A failure inside leaves no namespace, veth or rule behind, and the host's own
    interfaces are never touched (the veth is made inside the first namespace)."""
    before = subprocess.run(["ip", "-o", "link", "show", "type", "veth"], capture_output=True,
                            text=True, check=True).stdout
    names = []
    with pytest.raises(RuntimeError, match="on purpose"), \
            netns.veth_pair("upfc-t") as (ns_a, ns_b, addr_a, addr_b):
        names = [ns_a, ns_b]
        assert addr_a != addr_b
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True,
                                check=True).stdout
        assert ns_a in listed and ns_b in listed
        with netns.drop_rule(ns_b, 1.0) as rule:
            assert rule.dropped() == 0
            raise RuntimeError("on purpose")
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True,
                            check=True).stdout
    assert not any(name in listed for name in names)
    after = subprocess.run(["ip", "-o", "link", "show", "type", "veth"], capture_output=True,
                           text=True, check=True).stdout
    assert after == before  # the host's interfaces never saw the pair


def kernel_losses(run: NetRun, role: str, rule: str | None = None) -> int:
    """Datagrams the kernel lost on their way to ``role``'s process: dropped by our rule
    (``rule``: which counter, default the role's steady one), by the veth pair, or by a
    full socket buffer."""
    sender = "emulator" if role == "controller" else "controller"
    return (run.dropped.get(rule or role, 0) + run.udp[role]["RcvbufErrors"]
            + run.veth[role]["rx_dropped"] + run.veth[sender]["tx_dropped"])


def test_udp_link_at_1pct_loss_every_lost_frame_is_counted(tmp_path: Path) -> None:
    """Over UDP a lost datagram is a lost frame: every one shows up as a sequence gap, and
    the gaps add up to what the kernel dropped (our rule, and full socket buffers when a
    process falls behind on this shared machine)."""
    run = run_in_namespaces(tmp_path, "udp", DURATION_S, loss=LOSS)
    figures = report("udp 1 %", run, tmp_path)
    assert_completed(run, DURATION_S)
    assert_accounted(run)
    # the rule did inject ~1 %: a count of Binomial(packets, p), packets ~ frames sent while
    # it was in place (about DURATION_S - LOSSLESS_END_S of the run)
    share = (DURATION_S - LOSSLESS_END_S) / DURATION_S
    for role, sent in (("controller", figures["meas"]["published"]),
                       ("emulator", figures["ctrl"]["published"])):
        low, high = binomial_band(round(sent * share), LOSS)
        assert max(low, 0) <= run.dropped[role] <= high + 2, role
    # each message is a datagram of its own on the low-latency transport: every measurement
    # went on the wire (the rest, 40-50 here: handshake, declarations, events, keep-alives)
    assert run.veth["emulator"]["tx_packets"] >= figures["meas"]["published"]
    # gaps = kernel losses, less the few non-frame datagrams (keep-alives, declarations,
    # events) among them; nothing is lost unseen elsewhere (a sender-side drop would make
    # the gaps exceed the kernel's count)
    meas_extra = kernel_losses(run, "controller") - figures["meas"]["gaps"]
    ctrl_extra = kernel_losses(run, "emulator") - figures["ctrl"]["gaps"]
    assert 0 <= meas_extra <= TAIL, figures
    assert 0 <= ctrl_extra <= TAIL, figures


def test_tcp_link_at_1pct_loss_retransmits_instead(tmp_path: Path) -> None:
    """Over TCP nothing is lost (the kernel retransmits): the same loss costs time instead,
    counted as stale periods, held controls and watchdog trips, not as gaps."""
    run = run_in_namespaces(tmp_path, "tcp", DURATION_S, loss=LOSS)
    figures = report("tcp 1 %", run, tmp_path)
    assert_completed(run, DURATION_S)
    assert_accounted(run)
    assert figures["meas"]["gaps"] == 0
    assert figures["ctrl"]["gaps"] == 0
    assert run.dropped["controller"] > 0 and run.dropped["emulator"] > 0


BURST_AT_S, BURST_S = 5.0, 0.5


def test_watchdog_trips_in_a_loss_burst_and_control_resumes(tmp_path: Path) -> None:
    """100 % loss of the controls for 0.5 s (UDP, so the measurements keep flowing and the
    controller keeps answering): the add-on input goes to 0 after 3 periods, once in the
    burst, and the add-on resumes with the first control after it."""
    run = run_in_namespaces(tmp_path, "udp", DURATION_S, burst=(BURST_AT_S, BURST_S))
    figures = report("udp burst", run, tmp_path)
    assert_completed(run, DURATION_S)
    assert_accounted(run)
    adding, added, removing, removed = run.burst_ns
    trips = run.event_times(EVENT_WATCHDOG_TRIP)
    clears = run.event_times(EVENT_WATCHDOG_CLEAR)
    # every trip is cleared; trips besides the burst's are a controller preempted for 60 ms
    # on this shared machine (seen in 1 of 9 runs)
    assert run.emulator["watchdog"]["trips"] == len(trips) == len(clears)
    # the last control before the burst came at most one period (20 ms) before it; the trip
    # is due 60 ms after that control; 90 ms of slack for a loaded 2-core machine
    in_burst = [t for t in trips if adding + 35e6 <= t <= added + 60e6 + 20e6 + 90e6]
    assert len(in_burst) == 1, (trips, run.burst_ns)
    # the first control after the burst is due within one period of the rule's removal;
    # nothing cleared the trip while the rule was in place
    later = [c for c in clears if c > in_burst[0]]
    assert later, "the trip in the burst never cleared"
    clear = later[0]
    print(f"udp burst: trip {(in_burst[0] - added) / 1e6:.1f} ms after the rule was in "
          f"(adding took {(added - adding) / 1e6:.1f} ms), clear "
          f"{(clear - removing) / 1e6:.1f} ms after its removal began (which took "
          f"{(removed - removing) / 1e6:.1f} ms); trips {len(trips)}")
    assert removing <= clear <= removed + 20e6 + 90e6
    # the controls the rule dropped are the gaps; measurements were lost only to a full
    # socket buffer, if the controller fell behind
    assert 0 <= kernel_losses(run, "emulator", "burst") - figures["ctrl"]["gaps"] <= TAIL
    assert 0 <= kernel_losses(run, "controller") - figures["meas"]["gaps"] <= TAIL
    # it dropped the controls of its whole life (50 Hz, and a keep-alive or two): in place
    # at least from `added` to `removing`, at most from `adding` to `removed` (adding and
    # removing it took 10 ms each when idle, up to 1.8 and 2.5 s with a CPU hog per core)
    life_ms = ((removing - added) / 1e6, (removed - adding) / 1e6)
    assert life_ms[0] / 20 - 3 <= run.dropped["burst"] <= life_ms[1] / 20 + 3, life_ms
    # the trajectory: u was the add-on's until the trip, exactly 0 until the clear, then the
    # add-on's again (new values in most periods of the 2 s after the clear: >= 50 %, as
    # a loaded machine can stall the controller for a few periods)
    t, u = run.trajectory[:, 0], run.trajectory[:, 1]
    trip_t, clear_t = (next(e[3] for e in run.events if e[1] == when)
                       for when in (in_burst[0], clear))
    k_trip, k_clear = np.searchsorted(t, trip_t - 1e-9), np.searchsorted(t, clear_t - 1e-9)
    assert u[k_trip - 1] != 0
    assert np.all(u[k_trip:k_clear] == 0)
    after = u[k_clear : k_clear + 2000]
    assert np.count_nonzero(np.diff(after)) >= 0.5 * 2000 / 20


def test_tcp_blackout_blocks_no_put(tmp_path: Path) -> None:
    """The 0.5 s blackout over TCP: the emulator's socket gets no acknowledgement, so its
    send queue grows until the first retransmission after the blackout is acknowledged. The
    low-latency transport writes the socket inside put(), which waits only while the queue
    fills the socket's buffer: autotuned (69 kB) it was full 65-85 ms in and put() then held
    the paced loop for 0.57-0.62 s. With the sessions' send buffer the queue never fills, so
    no put waits on the link at all. Checked on the kernel's accounting, not on a clock:
    this VM stalls a put for more than a step by itself (0.3-6 times a second outside any
    blackout, for up to 8 ms), and a step for up to 93 ms with a CPU hog on each core."""
    from bridge.session import SEND_BUFFER_BYTES

    wmem_max = int(Path("/proc/sys/net/core/wmem_max").read_text())
    if wmem_max < SEND_BUFFER_BYTES:  # the kernel grants at most twice wmem_max
        pytest.skip(f"net.core.wmem_max is {wmem_max}: the links' send buffer is capped below "
                    f"a blackout's worth (sysctl -w net.core.wmem_max={SEND_BUFFER_BYTES})")
    run = run_in_namespaces(tmp_path, "tcp", DURATION_S, burst=(BURST_AT_S, BURST_S),
                            watch=True)
    figures = report("tcp blackout", run, tmp_path)
    assert_completed(run, DURATION_S)
    assert_accounted(run)
    assert figures["meas"]["gaps"] == 0 and figures["ctrl"]["gaps"] == 0  # TCP loses none
    _adding, added, _removing, stopped = run.burst_ns
    queues = run.send_queues
    fullest = max(queues, key=lambda q: q.queued)
    # the readings span the whole outage: one before the rule, and one after the first
    # acknowledgement that followed it emptied the queue
    assert queues[0].at_ns < added
    assert any(q.at_ns > stopped and q.queued < fullest.queued / 2 for q in queues)
    # nothing leaves the queue while nothing is acknowledged: it only grows, at most at the
    # fastest rate seen between two readings, so between readings it filled no further
    # than that rate times the longest gap
    pairs = list(itertools.pairwise(queues))
    rate = max((b.queued - a.queued) / (b.at_ns - a.at_ns) for a, b in pairs)
    unseen = rate * max(b.at_ns - a.at_ns for a, b in pairs)
    longest_step_ms = run.emulator["timing"]["compute"]["max_us"] / 1e3
    print(f"tcp blackout: send queue at most {fullest.queued} of {fullest.buffer} B "
          f"{(fullest.at_ns - added) / 1e6:.0f} ms after the rule (+ up to {unseen:.0f} B "
          f"unseen); longest step {longest_step_ms:.2f} ms")
    assert fullest.queued + unseen < fullest.buffer

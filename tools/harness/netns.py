"""Two network namespaces joined by a veth pair, and packet loss injected between them.

For tests of the HIL link over a lossy network (the emulator in one namespace, the controller
in the other). This kernel has no netem qdisc, so loss is an iptables (or nftables) DROP rule
with a random statistic match, on the receiver's INPUT chain (a drop on OUTPUT makes UDP
``sendto`` fail instead of losing the datagram on the wire). Delay is not offered.

Only what this module created is touched: the namespaces are named after the prefix, this
process's PID and a counter; the veth is created inside the first namespace with its peer
moved straight into the second (it never appears among the host's interfaces); rules live in
those namespaces' own tables and go with them. Everything is removed in ``finally``. For TCP
links, the send queues of a namespace's sockets can be read (``watch_send_queues``).
"""

import itertools
import json
import os
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

TIMEOUT_S = 10.0
_COUNTER = itertools.count()
_RULE_COUNTER = itertools.count()


def _run(*cmd: str, check: bool = True, stdin: str | None = None) -> subprocess.CompletedProcess:
    """One bounded command; a failure raises with its stderr (not a bare exit code)."""
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S, input=stdin)
    if check and done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: exit {done.returncode}: {done.stderr.strip()}")
    return done


def in_ns(ns: str, *cmd: str) -> list[str]:
    """``cmd`` run inside namespace ``ns`` (``ip netns exec`` execs it: the PID is the
    command's own, so it can be stopped by that PID)."""
    return ["ip", "netns", "exec", ns, *cmd]


def _firewall() -> str | None:
    """``iptables`` or ``nft``, whichever is installed (iptables first)."""
    for tool in ("iptables", "nft"):
        if shutil.which(tool):
            return tool
    return None


_available: tuple[bool, str] | None = None


def available() -> tuple[bool, str]:
    """(True, "") when namespaces, veth pairs and a random DROP rule can be made here, else
    (False, why); probed once per process by building and removing a pair with a rule."""
    global _available
    if _available is not None:
        return _available
    if os.geteuid() != 0:
        _available = (False, "network namespaces need root")
    elif shutil.which("ip") is None:
        _available = (False, "no `ip` command (iproute2)")
    elif _firewall() is None:
        _available = (False, "neither iptables nor nft is installed (apt-get install iptables)")
    else:
        try:
            with veth_pair("probe") as (_, ns_b, _, _), drop_rule(ns_b, 0.5):
                pass
            _available = (True, "")
        except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
            _available = (False, f"cannot build a namespace pair with a drop rule: {exc}")
    return _available


@contextmanager
def veth_pair(prefix: str = "upfc") -> Iterator[tuple[str, str, str, str]]:
    """Namespaces ``ns_a``, ``ns_b`` joined by a veth, ``addr_a``/``addr_b`` on a /30, lo up.

    Yields ``(ns_a, ns_b, addr_a, addr_b)``; both namespaces (and with them the veth and any
    rule in them) are deleted on the way out, whatever happened."""
    n = next(_COUNTER)
    pid = os.getpid()
    ns_a, ns_b = f"{prefix}-{pid}-{n}a", f"{prefix}-{pid}-{n}b"
    # 10.X.Y.1 and .2: unique per process and pair (namespaces do not see each other's
    # addresses anyway; this only makes logs and a leftover pair easy to attribute)
    subnet = f"10.{200 + pid % 50}.{n % 256}"
    addr_a, addr_b = f"{subnet}.1", f"{subnet}.2"
    created = []
    try:
        for ns in (ns_a, ns_b):
            _run("ip", "netns", "add", ns)
            created.append(ns)
        _run("ip", "-n", ns_a, "link", "add", "veth-a", "type", "veth", "peer", "name",
             "veth-b", "netns", ns_b)
        for ns, dev, addr in ((ns_a, "veth-a", addr_a), (ns_b, "veth-b", addr_b)):
            _run("ip", "-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
            _run("ip", "-n", ns, "link", "set", "lo", "up")
            _run("ip", "-n", ns, "link", "set", dev, "up")
        yield ns_a, ns_b, addr_a, addr_b
    finally:
        for ns in created:
            _run("ip", "netns", "del", ns, check=False)


def _veth_of(ns: str) -> str:
    """The namespace's veth (the one interface besides lo)."""
    done = _run("ip", "-n", ns, "-o", "link", "show", "type", "veth")
    names = [line.split(":")[1].strip().split("@")[0] for line in done.stdout.splitlines()]
    if len(names) != 1:
        raise RuntimeError(f"namespace {ns} holds {len(names)} veth interfaces, expected 1")
    return names[0]


def udp_counters(ns: str) -> dict[str, int]:
    """The namespace's UDP counters (``/proc/net/snmp``, kept per namespace): RcvbufErrors
    counts datagrams a full socket buffer dropped, i.e. losses no firewall rule made."""
    done = _run(*in_ns(ns, "cat", "/proc/net/snmp"))
    rows = [line.split()[1:] for line in done.stdout.splitlines() if line.startswith("Udp:")]
    if len(rows) < 2:
        raise RuntimeError(f"no Udp counters in {ns}'s /proc/net/snmp")
    return dict(zip(rows[0], map(int, rows[1]), strict=True))


def veth_counters(ns: str) -> dict[str, int]:
    """The namespace's veth counters: packets and drops each way (a drop here is one the
    kernel made between the two namespaces, not our rule's)."""
    done = _run("ip", "-n", ns, "-s", "-j", "link", "show", "dev", _veth_of(ns))
    stats = json.loads(done.stdout)[0]["stats64"]
    return {f"{way}_{key}": stats[way][key] for way in ("rx", "tx")
            for key in ("packets", "dropped", "errors")}


class DropRule:
    """A rule made by ``drop_rule``: where it lives, and its packet counter."""

    def __init__(self, ns: str, tool: str, tag: str) -> None:
        self.ns = ns
        self.tool = tool
        self.tag = tag
        self.final: int | None = None
        """The count once the rule can no longer match (set on removal)."""
        self.stopped_ns: int | None = None
        """Monotonic ns when it stopped matching (on removal)."""

    def dropped(self) -> int:
        """Packets this rule has dropped (the kernel's own count: ground truth for what was
        lost on the wire): so far while it is in place, all of them once it is removed. Read
        in place, the count misses what the rule drops until its removal takes effect (a
        command or two later: at 1 kHz and 1 % loss, one frame in ~1 of 9 runs)."""
        if self.final is not None:
            return self.final
        if self.tool == "iptables":
            # the chain's one rule: header lines first, the packet count in its first column
            done = _run(*in_ns(self.ns, "iptables", "-w", "5", "-L", self.tag, "-n", "-v",
                               "-x"))
            rows = [line.split() for line in done.stdout.splitlines()[2:] if line.strip()]
        else:
            done = _run(*in_ns(self.ns, "nft", "list", "counter", "inet", self.tag, "lost"))
            rows = [line.split()[1:] for line in done.stdout.splitlines()
                    if line.split()[:1] == ["packets"]]
        if len(rows) != 1:
            raise RuntimeError(f"rule {self.tag} not found in namespace {self.ns}")
        return int(rows[0][0])


@contextmanager
def drop_rule(ns: str, probability: float, direction: str = "INPUT") -> Iterator[DropRule]:
    """Drop each packet crossing the namespace's veth with ``probability`` while inside.

    ``direction`` INPUT (received: loss on the wire as the receiver sees it) or OUTPUT.
    Yields the rule (``.dropped()``). Its counter outlives what sends packets to it
    (iptables: a chain of its own, jumped to first from the built-in one; nft: a named
    counter in a table of its own), so that on the way out the jump (nft: the rule) goes
    first, the final count is read once nothing can reach the counter, then the rest goes."""
    if not 0.0 <= probability <= 1.0:
        raise ValueError(f"probability must be within [0, 1], got {probability}")
    if direction not in ("INPUT", "OUTPUT"):
        raise ValueError(f"direction must be INPUT or OUTPUT, got {direction!r}")
    dev = _veth_of(ns)
    tool = _firewall()
    if tool is None:
        raise RuntimeError("neither iptables nor nft is installed")
    # an iptables chain name has at most 28 characters
    tag = f"upfc_loss_{os.getpid()}_{next(_RULE_COUNTER)}"
    rule = DropRule(ns, tool, tag)
    if tool == "iptables":
        ipt = in_ns(ns, "iptables", "-w", "5")
        hook = [direction, "-i" if direction == "INPUT" else "-o", dev, "-j", tag]
        _run(*ipt, "-N", tag)
        try:
            _run(*ipt, "-A", tag, "-m", "statistic", "--mode", "random", "--probability",
                 f"{probability:.6f}", "-j", "DROP")
            _run(*ipt, "-I", *hook)
            try:
                yield rule
            finally:
                _run(*ipt, "-D", *hook)
                rule.stopped_ns = time.monotonic_ns()
                rule.final = rule.dropped()
        finally:
            _run(*ipt, "-F", tag, check=False)
            _run(*ipt, "-X", tag, check=False)
        return
    # a table of our own, in this namespace only: deleting it removes the rule
    nft_hook = "input" if direction == "INPUT" else "output"
    match = "iifname" if direction == "INPUT" else "oifname"
    # the expression iptables-nft makes of the statistic match: 31 random bits below p 2^31
    threshold = round(probability * 2**31)
    cond = "" if threshold >= 2**31 else f"meta random & {2**31 - 1} < {threshold} "
    ruleset = (f"table inet {tag} {{\n counter lost {{ }}\n chain c {{\n"
               f"  type filter hook {nft_hook} priority -10;\n"
               f"  {match} \"{dev}\" {cond}counter name \"lost\" drop\n }}\n}}\n")
    _run(*in_ns(ns, "nft", "-f", "-"), stdin=ruleset)
    try:
        try:
            yield rule
        finally:
            _run(*in_ns(ns, "nft", "flush", "chain", "inet", tag, "c"))
            rule.stopped_ns = time.monotonic_ns()
            rule.final = rule.dropped()
    finally:
        _run(*in_ns(ns, "nft", "delete", "table", "inet", tag), check=False)


@dataclass(frozen=True)
class SendQueue:
    """A TCP socket's send side at one instant (``ss -m``): a write waits (a non-blocking
    one fails with EAGAIN) only once ``queued`` has reached ``buffer`` (or the host is out of
    TCP memory)."""

    at_ns: int
    """Monotonic ns, just before the reading."""
    queued: int
    """Bytes written and not yet acknowledged, with their overhead (sk_wmem_queued)."""
    buffer: int
    """The socket's send buffer (sk_sndbuf)."""


def send_queues(ns: str, port: int) -> list[SendQueue]:
    """The send side of each established TCP socket on local ``port`` in namespace ``ns``."""
    now = time.monotonic_ns()
    done = _run(*in_ns(ns, "ss", "-tmnH", "state", "established", f"( sport = :{port} )"))
    found = []
    for skmem in re.findall(r"skmem:\(([^)]*)\)", done.stdout):
        fields = dict(re.findall(r"([a-z]+)(\d+)", skmem))
        found.append(SendQueue(now, int(fields["w"]), int(fields["tb"])))
    return found


@contextmanager
def watch_send_queues(ns: str, port: int, period_s: float = 0.05,
                      limit_s: float = 60.0) -> Iterator[list[SendQueue]]:
    """Read ``send_queues`` once, then every ``period_s`` on a thread while inside (for
    ``limit_s`` at most); yields the list the readings are appended to."""
    readings = send_queues(ns, port)
    stop = threading.Event()

    def watch() -> None:
        for _ in range(round(limit_s / period_s)):
            if stop.wait(period_s):
                return
            readings.extend(send_queues(ns, port))

    thread = threading.Thread(target=watch, name="send-queues", daemon=True)
    thread.start()
    try:
        yield readings
    finally:
        stop.set()
        thread.join(TIMEOUT_S)

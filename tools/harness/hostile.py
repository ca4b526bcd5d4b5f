"""Hostile traffic on a run's keys: every kind of frame the wire contract must reject.

``upfc-hil hostile`` joins a running session (as a third peer) and publishes frames on
``<prefix>/meas`` and ``<prefix>/ctrl`` that a genuine peer would never send: random bytes,
truncated frames, another schema version, the other key's kind, NaN/inf and out-of-range
values, replays and re-numbered copies of the genuine frames it overhears, and controls
answering measurements never sent. Each must be rejected by the receiving process and counted
by reason, leaving the run exactly as it would have been without them (tests/test_reliability).
What it cannot forge is a well-formed frame with a fresh sequence number: telling that from the
genuine peer's is authentication's job (``bridge.security``), not the decoder's.
"""

import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import zenoh

from bridge.session import SessionOptions, open_session
from bridge.wire import (
    HEADER,
    KIND_CTRL,
    KIND_MEAS,
    Keys,
    encode_ctrl,
    encode_meas,
    parse,
)

CATEGORIES = {
    KIND_MEAS: ("random", "truncated", "version", "kind", "nonfinite", "huge", "replay",
                "renumbered"),
    KIND_CTRL: ("random", "truncated", "version", "kind", "nonfinite", "huge", "replay",
                "renumbered", "unknown_answer"),
}
"""What is sent on each key, in turn. ``replay`` and ``renumbered`` need an overheard frame;
until one is heard they are skipped (and not counted)."""


@dataclass
class Overheard:
    """The newest genuine frame on each key, as bytes (set on Zenoh's threads)."""

    meas: bytes | None = None
    ctrl: bytes | None = None

    def of(self, kind: int) -> bytes | None:
        return self.meas if kind == KIND_MEAS else self.ctrl


def _with_seq(data: bytes, seq: int) -> bytes:
    magic, version, kind, _, plant_time, send_ns = HEADER.unpack_from(data)
    return HEADER.pack(magic, version, kind, seq, plant_time, send_ns) + data[HEADER.size:]


def forge(category: str, kind: int, heard: Overheard, rng: np.random.Generator) -> bytes | None:
    """One hostile frame for the key of ``kind`` (None: nothing overheard to forge from)."""
    genuine = heard.of(kind)
    other = KIND_CTRL if kind == KIND_MEAS else KIND_MEAS
    sample = (encode_meas(7, 1.0, 0, [0.1, 0.0, 0.0], 2) if kind == KIND_MEAS
              else encode_ctrl(7, 1.0, 0, 7, 0.1, 0.9, 1))
    if category == "random":
        return rng.bytes(int(rng.integers(0, 120)))
    if category == "truncated":
        return sample[: int(rng.integers(0, len(sample)))]
    if category == "version":
        magic, version, k, seq, t, ns = HEADER.unpack_from(sample)
        return HEADER.pack(magic, version + 1 + int(rng.integers(0, 200)), k, seq, t, ns) + \
            sample[HEADER.size:]
    if category == "kind":
        return (encode_ctrl(7, 1.0, 0, 7, 0.1, 0.9, 1) if other == KIND_CTRL
                else encode_meas(7, 1.0, 0, [0.1], 2))
    bad = float(rng.choice([np.nan, np.inf, -np.inf]))
    if category == "nonfinite":
        return (encode_meas(10**9, 1.0, 0, [bad, 0.0, 0.0], 2) if kind == KIND_MEAS
                else encode_ctrl(10**9, 1.0, 0, 0, bad, 0.9, 1))
    if category == "huge":
        huge = float(rng.choice([1e12, -1e300]))
        return (encode_meas(10**9, 1.0, 0, [huge, 0.0, 0.0], 2) if kind == KIND_MEAS
                else encode_ctrl(10**9, 1.0, 0, 0, huge, 0.9, 1))
    if category == "unknown_answer":
        return encode_ctrl(10**9 + int(rng.integers(0, 10**6)), 1.0, 0, 10**12, 0.1, 0.9, 1)
    if genuine is None:
        return None
    if category == "replay":
        return genuine
    if category == "renumbered":  # an old sequence number: out of order
        seq = HEADER.unpack_from(genuine)[3]
        return _with_seq(genuine, max(0, seq - 1 - int(rng.integers(1, 50))))
    raise ValueError(f"unknown category {category!r}")


def plan(n: int) -> Iterator[tuple[int, str]]:
    """(key kind, category) for n frames, alternating keys and cycling the categories."""
    for i in range(n):
        kind = KIND_MEAS if i % 2 == 0 else KIND_CTRL
        cats = CATEGORIES[kind]
        yield kind, cats[(i // 2) % len(cats)]


def attack(prefix: str, session: SessionOptions, n: int, seed: int = 1,
           wait_s: float = 30.0) -> dict:
    """Wait for the run's first genuine frames on both keys, then publish ``n`` hostile frames;
    returns how many of each category went to each key."""
    keys = Keys(prefix)
    heard = Overheard()
    started = threading.Event()
    rng = np.random.default_rng(seed)
    sent = {KIND_MEAS: dict.fromkeys(CATEGORIES[KIND_MEAS], 0),
            KIND_CTRL: dict.fromkeys(CATEGORIES[KIND_CTRL], 0)}

    def overhear(kind: int):
        def on_sample(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            try:
                parse(data, kind)
            except (ValueError, struct.error):
                return
            if kind == KIND_MEAS:
                heard.meas = data
            else:
                heard.ctrl = data
            if heard.meas is not None and heard.ctrl is not None:
                started.set()
        return on_sample

    with open_session(session) as s:
        remote = zenoh.Locality.REMOTE  # the genuine peers' frames, not our own
        subscribers = [s.declare_subscriber(keys.meas, overhear(KIND_MEAS), allowed_origin=remote),
                       s.declare_subscriber(keys.ctrl, overhear(KIND_CTRL), allowed_origin=remote)]
        block = zenoh.CongestionControl.BLOCK  # every frame must arrive, to be counted
        publishers = {KIND_MEAS: s.declare_publisher(keys.meas, congestion_control=block),
                      KIND_CTRL: s.declare_publisher(keys.ctrl, congestion_control=block)}
        if not started.wait(wait_s):
            raise TimeoutError(f"no genuine frame on {prefix} within {wait_s:g} s")
        began = time.monotonic()
        for kind, category in plan(n):
            frame = forge(category, kind, heard, rng)
            if frame is None:
                continue
            publishers[kind].put(frame)
            sent[kind][category] += 1
        elapsed = time.monotonic() - began
        for sub in subscribers:
            sub.undeclare()
    return {"meas": sent[KIND_MEAS], "ctrl": sent[KIND_CTRL],
            "total": sum(sum(v.values()) for v in sent.values()), "seconds": elapsed}

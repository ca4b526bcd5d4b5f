"""The wire contract: round trips, and bad frames rejected and counted, never a crash."""

import math
import struct
import sys
import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.wire import (
    HEADER,
    KIND_CTRL,
    KIND_EVENT,
    KIND_MEAS,
    LAYOUT_TWO_AREA,
    MAGIC,
    REJECT_REASONS,
    FrameDecoder,
    encode_ctrl,
    encode_event,
    encode_meas,
    parse,
)

finite = st.floats(-1e6, 1e6, allow_nan=False)
seq = st.integers(0, 2**63)


@settings(max_examples=200, deadline=None)
@given(seq, finite, st.integers(0, 2**63), st.lists(finite, max_size=64))
def test_measurement_round_trip(n, t, sent, values):
    frame = parse(encode_meas(n, t, sent, values, LAYOUT_TWO_AREA), KIND_MEAS)
    assert (frame.seq, frame.plant_time, frame.send_ns) == (n, t, sent)
    assert frame.values == tuple(values) and frame.layout == LAYOUT_TWO_AREA


@settings(max_examples=200, deadline=None)
@given(seq, finite, seq, finite, finite, st.integers(0, 2**32 - 1))
def test_control_round_trip(n, t, answers, u, alpha, status):
    frame = parse(encode_ctrl(n, t, 5, answers, u, alpha, status), KIND_CTRL)
    assert (frame.answers, frame.u, frame.alpha, frame.status) == (answers, u, alpha, status)


def test_event_round_trip():
    frame = parse(encode_event(3, 1.5, 7, 4, 2.5), KIND_EVENT)
    assert (frame.seq, frame.code, frame.value) == (3, 4, 2.5)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=700), st.sampled_from([KIND_MEAS, KIND_CTRL, KIND_EVENT]))
def test_random_bytes_never_crash_and_are_counted(data, kind):
    decoder = FrameDecoder(kind)
    frame = decoder.decode(data)
    counters = decoder.counters()
    assert (frame is None) == (counters["rejected_total"] == 1)
    assert set(counters["rejected"]) == set(REJECT_REASONS)


@settings(max_examples=200, deadline=None)
@given(st.lists(finite, min_size=1, max_size=20), st.integers(1, 40), st.binary(max_size=16))
def test_truncated_or_padded_frames_are_size_rejections(values, cut, pad):
    good = encode_meas(1, 0.0, 0, values, LAYOUT_TWO_AREA)
    decoder = FrameDecoder(KIND_MEAS)
    assert decoder.decode(good[: max(0, len(good) - cut)]) is None
    if pad:
        assert decoder.decode(good + pad) is None
    assert decoder.rejected["size"] == 1 + bool(pad)


@pytest.mark.parametrize("bad, reason", [(math.nan, "nonfinite"), (math.inf, "nonfinite"),
                                         (-math.inf, "nonfinite"), (1e12, "range")])
def test_non_finite_and_huge_values(bad, reason):
    decoder = FrameDecoder(KIND_MEAS)
    assert decoder.decode(encode_meas(0, 0.0, 0, [0.1, bad], 2)) is None
    ctrl = FrameDecoder(KIND_CTRL)
    assert ctrl.decode(encode_ctrl(0, 0.0, 0, 0, bad, 0.5, 1)) is None
    assert decoder.rejected[reason] == 1 and ctrl.rejected[reason] == 1


def test_header_checks_and_sequence_order():
    decoder = FrameDecoder(KIND_MEAS)
    good = encode_meas(5, 0.0, 0, [1.0], 1)
    wrong_version = HEADER.pack(MAGIC, 2, KIND_MEAS, 6, 0.0, 0) + good[HEADER.size :]
    wrong_magic = b"ABCD" + good[4:]
    assert decoder.decode(wrong_version) is None
    assert decoder.decode(wrong_magic) is None
    assert decoder.decode(encode_ctrl(7, 0.0, 0, 1, 0.0, 1.0, 1)) is None  # a control here
    assert decoder.decode(good) is not None
    assert decoder.decode(good) is None  # a duplicate
    assert decoder.decode(encode_meas(3, 0.0, 0, [1.0], 1)) is None  # out of order
    assert decoder.decode(encode_meas(9, 0.0, 0, [1.0], 1)) is not None
    c = decoder.counters()
    assert c["rejected"]["version"] == 1 and c["rejected"]["magic"] == 1
    assert c["rejected"]["kind"] == 1
    assert c["rejected"]["duplicate"] == 1 and c["rejected"]["out_of_order"] == 1
    assert c["accepted"] == 2 and c["gaps"] == 3
    decoder.restart()
    assert decoder.decode(encode_meas(0, 0.0, 0, [1.0], 1)) is not None


def test_too_many_values_refused_at_encoding():
    with pytest.raises(ValueError, match="at most 64"):
        encode_meas(0, 0.0, 0, [0.0] * 65, 1)
    with pytest.raises(struct.error):
        encode_ctrl(-1, 0.0, 0, 0, 0.0, 0.0, 0)


def test_two_threads_decoding_one_stream_count_every_frame_and_accept_each_seq_once():
    """Zenoh runs a session's callbacks on one thread per link: with a peer's link and a
    router's, one stream is decoded on two threads at once. A frame that arrives on both links
    is accepted once and every rejection is counted. The caller's check (a Python call between
    the sequence check and its update, as the emulator's) and a tiny switch interval let the
    threads interleave inside ``decode``."""
    decoder = FrameDecoder(KIND_CTRL)
    frames = [encode_ctrl(seq, 0.02 * seq, 0, seq, 0.1, 0.9, 1) for seq in range(2000)]
    garbage = b"\x00" * 7
    accepted = []

    def feed() -> None:
        for frame in frames:
            decoder.decode(garbage)
            if decoder.decode(frame, check=lambda _frame: None) is not None:
                accepted.append(frame)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=feed) for _ in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=60)
    finally:
        sys.setswitchinterval(interval)
    counters = decoder.counters()
    assert len(accepted) == counters["accepted"] == len(set(accepted)) == len(frames)
    assert counters["rejected"]["size"] == 2 * len(frames)
    assert counters["rejected_total"] == 2 * len(frames) + len(frames)

"""ProgressWriter: the once-a-second writes, one slice at a time."""

import pytest

from bridge.runtime import ProgressWriter
from bridge.stats import OutputError


class _Recording:
    def __init__(self, entities):
        self.rows = dict.fromkeys(entities, 1)
        self.sent = []

    def buffered(self):
        return [e for e, n in self.rows.items() if n]

    def flush(self, entity):
        self.sent.append(entity)
        self.rows[entity] = 0


def test_slices_are_one_entity_each_then_the_stats_file():
    recording = _Recording(["plant/output", "timing/emulator"])
    stats = []
    writer = ProgressWriter(recording, lambda: stats.append("stats"))
    assert not writer.pending
    writer.request()
    writer.write_one()
    assert recording.sent == ["plant/output"] and not stats
    writer.request()  # a round under way is not queued again
    writer.write_one()
    writer.write_one()
    assert recording.sent == ["plant/output", "timing/emulator"] and stats == ["stats"]
    assert not writer.pending


def test_a_full_disk_propagates_from_the_slice_that_met_it():
    def full():
        raise OutputError("cannot write stats: No space left on device")

    writer = ProgressWriter(_Recording([]), full)
    writer.request()
    with pytest.raises(OutputError):
        writer.write_all()

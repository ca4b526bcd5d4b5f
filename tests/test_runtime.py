"""The paced-process lifecycle: ProgressWriter (the once-a-second writes, one slice at a time),
the watchdog, the stale-period and overrun counts, stats and recording at the end, and the
recordings' entity table behind the blueprint and the legends."""

import dataclasses
import json

import pytest

from bridge.delay import DelayOptions
from bridge.entities import BATCH, CONTROLLER, EMULATOR, ENTITIES, Entity, legends, register
from bridge.runtime import (
    PacedProcess,
    ProcessOptions,
    ProgressWriter,
    StalePeriods,
    Watchdog,
)
from bridge.session import SessionOptions
from bridge.stats import OutputError, Timings
from bridge.telemetry import default_blueprint
from controller.process import ControllerOptions
from emulator.process import EmulatorOptions, Overruns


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


# --- the paced-process lifecycle -----------------------------------------------------------

TS = 0.02
MS = 1_000_000


def test_the_watchdog_trips_once_after_its_periods_and_the_next_control_clears_it():
    watchdog = Watchdog(3, TS)
    assert not watchdog.expired(10**12)  # not armed before the first control
    assert not watchdog.feed(0)
    assert not watchdog.expired(60 * MS)  # 3 periods exactly: not yet
    assert watchdog.expired(60 * MS + 1)
    assert watchdog.tripped and watchdog.trips == 1
    assert not watchdog.expired(200 * MS)  # tripped: counted once
    assert watchdog.feed(210 * MS)  # clears the trip
    assert not watchdog.tripped and not watchdog.feed(220 * MS)
    assert watchdog.expired(281 * MS) and watchdog.trips == 2


def test_stale_periods_count_the_controller_periods_without_a_fresh_control():
    stale = StalePeriods(every=20)
    assert not any(stale.ended(k) for k in range(20))
    assert stale.ended(20) and stale.count == 1  # nothing came in the first period
    stale.fresh()
    assert not stale.ended(39)
    assert stale.ended(40) and stale.count == 1
    assert stale.ended(60) and stale.count == 2  # freshness does not carry over


def test_overruns_catch_up_to_the_limit_then_reanchor():
    overruns = Overruns(max_catchup=5, dt=1e-3)
    assert overruns.skip(done_ns=4 * MS + 1, deadline_ns=0) == 0  # 5 steps due: catch up
    # 8 steps due (deadlines 0 ... 7 ms): the grid moves on to 8 ms, after the step's end
    assert overruns.skip(done_ns=7 * MS + 5, deadline_ns=0) == 8
    assert (overruns.reanchors, overruns.skipped) == (1, 8)


def test_a_plant_that_waits_for_its_answers_never_catches_up():
    overruns = Overruns(max_catchup=0, dt=0.02)
    assert overruns.skip(done_ns=1, deadline_ns=0) == 1  # just late: the next instant
    assert (overruns.reanchors, overruns.skipped) == (1, 1)


class _Toy(PacedProcess):
    role = "toy"

    def _session(self, session) -> None:
        raise AssertionError("no session in this test")

    def summary(self, timing: bool = True) -> dict:
        return {"role": self.role, "timing": self.timing.summary() if timing else {},
                "realtime_warnings": self.warnings}


def test_finish_writes_the_stats_and_recording_and_keeps_warnings_off_the_options(tmp_path):
    options = ProcessOptions(out=tmp_path / "run", prefix="upfc-hil/toy", run_id="toy",
                             session=SessionOptions())
    process = _Toy(options, Timings(8, ("wake_jitter",)))
    process.open_outputs()
    process.timing["wake_jitter"].add(3.0)
    process.warnings.append("SCHED_FIFO refused")
    process.finish()
    stats = json.loads((tmp_path / "run" / "toy-stats.json").read_text())
    assert stats["timing"]["wake_jitter"]["count"] == 1
    assert stats["realtime_warnings"] == ["SCHED_FIFO refused"]
    assert (tmp_path / "run" / "toy.rrd").stat().st_size > 0
    assert "warnings" not in {f.name for f in dataclasses.fields(ProcessOptions)}


def test_the_options_share_the_process_fields_named_as_the_flags():
    shared = {f.name for f in dataclasses.fields(ProcessOptions)}
    assert {"out", "prefix", "run_id", "session", "mode", "wait_peer", "rt_priority", "cpu",
            "mlock", "viewer"} <= shared
    for options in (EmulatorOptions, ControllerOptions):
        assert issubclass(options, ProcessOptions)
    assert {"controller", "delays"} <= {f.name for f in dataclasses.fields(EmulatorOptions)}
    assert {"delay", "delay_jitter", "meas_delay", "meas_delay_jitter"} <= {
        f.name for f in dataclasses.fields(DelayOptions)}


# --- the recordings' entity table ----------------------------------------------------------

def _views() -> dict[str, tuple[str, str]]:
    """origin -> (view class, title) of the default blueprint."""
    views = {}
    for row in default_blueprint().root_container.contents:
        for view in row.contents:
            views[str(view.origin).strip("/")] = (type(view).__name__, str(view.name))
    return views


def test_every_entity_has_one_view_with_its_title():
    views = _views()
    assert set(views) == set(ENTITIES)
    for path, entity in ENTITIES.items():
        kind = "TextLogView" if entity.text else "TimeSeriesView"
        assert views[path] == (kind, entity.title)
    for path in ("plant/speeds", "controller/u", "controller/status", "timing/emulator"):
        assert path in views


def test_one_legend_per_concept_in_every_recording():
    emulator, batch = legends(EMULATOR), legends(BATCH)
    assert emulator["plant/m_se"] == batch["plant/m_se"] == ["m_se", "u applied"]
    assert emulator["plant/output"] == batch["plant/output"]
    assert legends(EMULATOR, siso=True)["plant/output"] == ["y", "y_ref"]
    assert "timing/emulator" not in legends(CONTROLLER)
    assert "controller/theta" not in legends(CONTROLLER)  # named at run time


def test_a_registered_entity_gets_a_view_and_its_legend():
    entity = Entity("controller/law", "A later law's diagnostics", (CONTROLLER,), ("gain",))
    register(entity)
    try:
        assert _views()["controller/law"] == ("TimeSeriesView", entity.title)
        assert legends(CONTROLLER)["controller/law"] == ["gain"]
    finally:
        ENTITIES.pop("controller/law")

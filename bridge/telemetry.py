"""Rerun telemetry: one application id, a recording id per run, columns sent in batches.

Each process saves its own ``.rrd``; the viewer opens the files of a run as one recording
(same application and recording id). A paced loop only appends to buffers (``add``); the
buffers go out as ``send_columns`` when ``flush`` is called, a few times a second, and on
``close``, which also finalises the file so that ``rerun rrd verify`` passes.

Opening and closing wait on Rerun's file writer, in native code: after the writer stopped on a
full disk, ``save`` was seen to wait for it for good (a controller asleep 20 minutes, deaf to
SIGTERM). Both are bounded calls (``bridge.bounded``): a writer that does not answer is an
OutputError, as a failed write is.
"""

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from bridge.bounded import NoAnswerError, call_bounded
from bridge.entities import ENTITIES
from bridge.stats import OutputError

APPLICATION_ID = "upfc-hil"
PLANT_TIME = "plant_time"
WALL_TIME = "wall_time"
VIEWS_PER_ROW = 2


def default_blueprint() -> rrb.Blueprint:
    """One view per entity of the table (``bridge.entities``), in its order, VIEWS_PER_ROW to a
    row: a time series of each scalar entity, the text log of each process's events."""
    views = [rrb.TextLogView(origin=f"/{e.path}", name=e.title) if e.text
             else rrb.TimeSeriesView(origin=f"/{e.path}", name=e.title)
             for e in ENTITIES.values()]
    rows = [rrb.Horizontal(*views[i : i + VIEWS_PER_ROW])
            for i in range(0, len(views), VIEWS_PER_ROW)]
    return rrb.Blueprint(rrb.Vertical(*rows), collapse_panels=True)


CLOSE_TIMEOUT_S = 5.0
"""Longest wait for the sinks at open, and for each of flushing and disconnecting them at close
(a live viewer that went away, a file writer stopped by a full disk, must not hang a run)."""


class Telemetry:
    """A process's recording: buffered rows per entity, sent as columns."""

    def __init__(self, path: Path, recording_id: str,
                 names: Mapping[str, Sequence[str]] | None = None,
                 viewer: str | None = None) -> None:
        """``viewer``: also stream to a live Rerun viewer at this gRPC URL (e.g.
        rerun+http://127.0.0.1:9876/proxy); the file is written either way, and a viewer that
        is not there costs nothing but the data it misses."""
        self.path = Path(path)
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        blueprint = default_blueprint()
        if viewer is None:
            self._bounded("open", lambda: self.stream.save(self.path, default_blueprint=blueprint))
        else:
            self._bounded("open", lambda: self.stream.set_sinks(
                rr.FileSink(self.path), rr.GrpcSink(viewer), default_blueprint=blueprint))
        self._rows: dict[str, tuple[list, list, list]] = {}
        self._closed = False
        for entity, labels in (names or {}).items():
            self.label(entity, labels)

    def label(self, entity: str, labels: Sequence[str]) -> None:
        """Name the lines of ``entity`` in the viewer's legend (also once the run has begun:
        lines known only then, such as the identified parameters)."""
        self.stream.log(entity, rr.SeriesLines(names=list(labels)), static=True)

    def add(self, entity: str, plant_s: float, wall_s: float, values) -> None:
        """Buffer one row (a scalar or a few scalars) of ``entity``."""
        buffer = self._rows.get(entity)
        if buffer is None:
            buffer = self._rows[entity] = ([], [], [])
        buffer[0].append(plant_s)
        buffer[1].append(wall_s)
        buffer[2].append(values)

    def note(self, entity: str, plant_s: float, wall_s: float, text: str) -> None:
        """Log one rare event as text at once (a watchdog trip, a peer restarting)."""
        self.stream.set_time(PLANT_TIME, duration=plant_s)
        self.stream.set_time(WALL_TIME, duration=wall_s)
        self.stream.log(entity, rr.TextLog(text))

    def send(self, entity: str, plant_s: np.ndarray, values: np.ndarray,
             wall_s: np.ndarray | None = None) -> None:
        """Send whole columns at once (batch runs)."""
        values = np.asarray(values, dtype=np.float64)
        plant_s = np.asarray(plant_s, dtype=np.float64)
        if values.shape[0] != plant_s.shape[0]:
            raise ValueError(f"{entity}: {values.shape[0]} rows for {plant_s.shape[0]} times")
        indexes = [rr.TimeColumn(PLANT_TIME, duration=plant_s)]
        if wall_s is not None:
            indexes.append(rr.TimeColumn(WALL_TIME, duration=np.asarray(wall_s, dtype=float)))
        self.stream.send_columns(entity, indexes=indexes,
                                 columns=rr.Scalars.columns(scalars=values))

    def buffered(self) -> list[str]:
        """The entities with rows waiting to be sent."""
        return [entity for entity, rows in self._rows.items() if rows[0]]

    def flush(self, entity: str | None = None) -> None:
        """Send what is buffered, of one ``entity`` or of all (a paced loop sends one entity
        per step, in its slack: each ``send_columns`` holds the GIL for 0.2-0.4 ms); a
        recording that can no longer be written is an OutputError (Rerun's file writer stops
        on a full disk)."""
        for name in [entity] if entity is not None else self.buffered():
            rows = self._rows.pop(name, None)
            if rows is None or not rows[0]:
                continue
            plant_s, wall_s, values = rows
            try:
                self.send(name, np.array(plant_s), np.array(values, dtype=np.float64),
                          np.array(wall_s))
            except RuntimeError as exc:
                raise OutputError(f"cannot write the recording {self.path}: {exc}") from exc

    def close(self) -> None:
        """Send what is buffered and finalise the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.flush()
        finally:
            self._bounded("finish", self._finish, 2 * CLOSE_TIMEOUT_S)

    def _finish(self) -> None:
        try:
            self.stream.flush(timeout_sec=CLOSE_TIMEOUT_S)
        finally:
            self.stream.disconnect()

    def _bounded(self, what: str, call: Callable[[], None],
                 timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """``call`` (which waits on Rerun's sinks) within ``timeout_s``; its failure, or no
        answer, is an OutputError: "cannot ``what`` the recording"."""
        try:
            call_bounded(call, timeout_s)
        except NoAnswerError as exc:
            raise OutputError(f"cannot {what} the recording {self.path}: Rerun's file writer "
                              f"gave {exc} (a full disk?)") from None
        except RuntimeError as exc:
            raise OutputError(f"cannot {what} the recording {self.path}: {exc}") from exc

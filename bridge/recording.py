"""Rerun recordings written as columns (never per sample: SPEC of the telemetry design).

Every process of a run saves its own ``.rrd`` with the same application and recording id, so
the viewer opens them as one recording.
"""

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr

APPLICATION_ID = "upfc-hil"


def save_columns(path: Path, recording_id: str, timeline: str, seconds: np.ndarray,
                 series: Mapping[str, np.ndarray],
                 names: Mapping[str, list[str]] | None = None) -> Path:
    """Write each series (n samples, or n x k for k scalars per entity) against one timeline.

    ``names`` labels the k lines of an entity in the viewer's legend. The file is flushed and
    finalised before returning, so it verifies with ``rerun rrd verify``.
    """
    seconds = np.asarray(seconds, dtype=np.float64)
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    stream.save(path)
    try:
        for entity, labels in (names or {}).items():
            stream.log(entity, rr.SeriesLines(names=labels), static=True)
        for entity, values in series.items():
            values = np.asarray(values, dtype=np.float64)
            if values.shape[0] != seconds.shape[0]:
                raise ValueError(f"{entity}: {values.shape[0]} rows for {seconds.shape[0]} times")
            stream.send_columns(entity, indexes=[rr.TimeColumn(timeline, duration=seconds)],
                                columns=rr.Scalars.columns(scalars=values))
        stream.flush()
    finally:
        stream.disconnect()
    return path

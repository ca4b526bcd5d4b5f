"""A whole run's columns as one Rerun recording (batch runs and studies)."""

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from bridge.telemetry import Telemetry


def save_columns(path: Path, recording_id: str, seconds: np.ndarray,
                 series: Mapping[str, np.ndarray],
                 names: Mapping[str, list[str]] | None = None,
                 notes: Iterable[tuple[float, str, str]] = ()) -> Path:
    """Write each series (n samples, or n x k for k scalars per entity) on plant time, and
    ``notes`` (plant time, entity, text) as text log rows.

    ``names`` labels the k lines of an entity in the viewer's legend. The file is flushed and
    finalised before returning, so it verifies with ``rerun rrd verify``.
    """
    telemetry = Telemetry(path, recording_id, names)
    try:
        for entity, values in series.items():
            telemetry.send(entity, seconds, values)
        for plant_s, entity, text in notes:
            telemetry.note(entity, plant_s, plant_s, text)
    finally:
        telemetry.close()
    return path

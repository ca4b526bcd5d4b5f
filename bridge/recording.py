"""A whole run's columns as one Rerun recording (batch runs and studies)."""

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bridge.telemetry import Telemetry


def save_columns(path: Path, recording_id: str, seconds: np.ndarray,
                 series: Mapping[str, np.ndarray],
                 names: Mapping[str, list[str]] | None = None) -> Path:
    """Write each series (n samples, or n x k for k scalars per entity) on plant time.

    ``names`` labels the k lines of an entity in the viewer's legend. The file is flushed and
    finalised before returning, so it verifies with ``rerun rrd verify``.
    """
    telemetry = Telemetry(path, recording_id, names)
    try:
        for entity, values in series.items():
            telemetry.send(entity, seconds, values)
    finally:
        telemetry.close()
    return path

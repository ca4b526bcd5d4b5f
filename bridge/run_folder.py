"""A run folder: every file a real-time or lockstep run leaves, by name, and how each is
read back. The processes write through here and the tools read through here, so a file's
name and layout live in one place.

The trajectory is ``emulator-trajectory.npy`` as it always was (one row per plant step:
plant time, the input applied, then the plant's measurement vector), so ``np.load`` reads
it as before; its column names travel beside it in ``emulator-trajectory.json``, and
``read_trajectory`` gives the columns by name. A folder written before the names travelled
has no such file: its columns are named by the plant layout the row width implies.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bridge.stats import OutputError, write_json

ROLES = ("emulator", "controller")
RUN_SUMMARY = "run-summary.json"
TRAJECTORY = "emulator-trajectory.npy"
TRAJECTORY_COLUMNS = "emulator-trajectory.json"
TRAJECTORY_LEAD = ("t", "u_applied")
"""The trajectory's first two columns; the plant's measurement names follow."""
_LEGACY_MEASUREMENTS = {
    1: ("y",),  # the ARMA plant
    2: ("y", "y_ref"),  # the SISO rig
    17: ("p78", "q78", "p_line", "q_line", "v7", "m_se", "delta_se", "m_sh", "delta_sh",
         "p_se", "p_sh", "u", "v_dc", "omega_G1", "omega_G2", "omega_G3", "omega_G4"),
}
"""Measurement names by count, for folders written before the names travelled (the SISO
rig and the two-area plant then)."""


def stats_path(folder: Path, role: str) -> Path:
    return folder / f"{role}-stats.json"


def recording_path(folder: Path, role: str) -> Path:
    return folder / f"{role}.rrd"


def log_path(folder: Path, role: str) -> Path:
    """A supervised child's output when the supervisor runs quiet."""
    return folder / f"{role}.log"


def load_stats(folder: Path, run_id: str | None = None) -> dict[str, dict]:
    """The folder's stats files by role; given ``run_id``, only that run's (a file an
    earlier run left in the same folder is not this run's). A file being rewritten or
    unreadable is left out."""
    stats = {}
    for role in ROLES:
        try:
            found = json.loads(stats_path(folder, role).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(found, dict) and (run_id is None or found.get("run_id") == run_id):
            stats[role] = found
    return stats


def load_run_summary(folder: Path) -> dict | None:
    """The folder's ``run-summary.json`` (the supervisor's verdict), or None."""
    try:
        recorded = json.loads((folder / RUN_SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    return recorded if isinstance(recorded, dict) else None


def write_run_summary(folder: Path, content: dict) -> None:
    write_json(folder / RUN_SUMMARY, content)


@dataclass(frozen=True)
class Trajectory:
    """The emulator's trajectory with its columns by name."""

    data: np.ndarray
    columns: tuple[str, ...]

    def column(self, name: str) -> np.ndarray:
        """A column by name; KeyError naming the columns there are."""
        if name not in self.columns:
            raise KeyError(f"no column {name!r} in the trajectory: it has "
                           f"{', '.join(self.columns)}")
        return self.data[:, self.columns.index(name)]


def trajectory_columns(measurement_names: tuple[str, ...]) -> tuple[str, ...]:
    return (*TRAJECTORY_LEAD, *measurement_names)


def write_trajectory(folder: Path, rows: np.ndarray, columns: tuple[str, ...]) -> None:
    """The rows as ``emulator-trajectory.npy`` and their names beside it; OutputError when
    the disk refuses."""
    if rows.ndim != 2 or rows.shape[1] != len(columns):
        raise ValueError(f"{rows.shape} rows for {len(columns)} column names")
    write_json(folder / TRAJECTORY_COLUMNS, {"columns": list(columns)})
    try:
        np.save(folder / TRAJECTORY, rows)
    except OSError as exc:
        raise OutputError(f"cannot write the trajectory: {exc.strerror or exc}") from exc


def read_trajectory(folder: Path) -> Trajectory:
    """The folder's trajectory by name. FileNotFoundError without one; ValueError when its
    names do not fit its rows, or an older folder's width is not one the names are known
    for."""
    data = np.load(folder / TRAJECTORY)
    if data.ndim != 2:
        raise ValueError(f"{folder / TRAJECTORY}: not a table of rows ({data.shape})")
    try:
        columns = tuple(json.loads((folder / TRAJECTORY_COLUMNS).read_text())["columns"])
    except FileNotFoundError:
        legacy = _LEGACY_MEASUREMENTS.get(data.shape[1] - len(TRAJECTORY_LEAD))
        if legacy is None:
            raise ValueError(f"{folder / TRAJECTORY}: {data.shape[1]} columns and no "
                             f"{TRAJECTORY_COLUMNS} naming them") from None
        columns = trajectory_columns(legacy)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{folder / TRAJECTORY_COLUMNS}: cannot read the column names "
                         f"({exc})") from None
    if len(columns) != data.shape[1]:
        raise ValueError(f"{folder / TRAJECTORY_COLUMNS} names {len(columns)} columns, the "
                         f"trajectory has {data.shape[1]}")
    return Trajectory(data, columns)

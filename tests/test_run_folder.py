"""The run folder's files by name (bridge.run_folder): the trajectory with its column names
beside it, an older folder's trajectory named by its width, and what does not fit refused."""

import json

import numpy as np
import pytest

from bridge.run_folder import (
    TRAJECTORY,
    TRAJECTORY_COLUMNS,
    load_stats,
    read_trajectory,
    stats_path,
    trajectory_columns,
    write_trajectory,
)
from emulator.siso_rig import SisoRig
from emulator.two_area import TwoAreaPlant


def test_the_trajectory_reads_back_by_name_and_as_plain_numpy(tmp_path):
    columns = trajectory_columns(("y", "y_ref"))
    rows = np.arange(12.0).reshape(3, 4)
    write_trajectory(tmp_path, rows, columns)
    np.testing.assert_array_equal(np.load(tmp_path / TRAJECTORY), rows)  # as before
    named = read_trajectory(tmp_path)
    assert named.columns == ("t", "u_applied", "y", "y_ref")
    np.testing.assert_array_equal(named.column("y_ref"), rows[:, 3])
    with pytest.raises(KeyError, match=r"no column .p78.*t, u_applied, y, y_ref"):
        named.column("p78")
    with pytest.raises(ValueError, match="3 column names"):
        write_trajectory(tmp_path, rows, columns[:3])


def test_an_older_folder_is_named_by_the_plant_its_width_implies(tmp_path):
    """Folders written before the names travelled: the two-area plant's and the SISO rig's
    measurement names as the plants name them now."""
    for names in (TwoAreaPlant().measurement_names, SisoRig.measurement_names):
        np.save(tmp_path / TRAJECTORY, np.zeros((2, 2 + len(names))))
        assert read_trajectory(tmp_path).columns == trajectory_columns(tuple(names))
    np.save(tmp_path / TRAJECTORY, np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"7 columns and no emulator-trajectory\.json"):
        read_trajectory(tmp_path)
    (tmp_path / TRAJECTORY_COLUMNS).write_text(json.dumps({"columns": ["t", "u_applied"]}))
    with pytest.raises(ValueError, match="names 2 columns, the trajectory has 7"):
        read_trajectory(tmp_path)
    (tmp_path / TRAJECTORY_COLUMNS).write_text("{broken")
    with pytest.raises(ValueError, match="cannot read the column names"):
        read_trajectory(tmp_path)


def test_stats_by_role_keep_only_the_run_asked_for(tmp_path):
    stats_path(tmp_path, "emulator").write_text(json.dumps({"run_id": "a"}))
    stats_path(tmp_path, "controller").write_text(json.dumps({"run_id": "b"}))
    assert set(load_stats(tmp_path)) == {"emulator", "controller"}
    assert set(load_stats(tmp_path, "a")) == {"emulator"}
    stats_path(tmp_path, "controller").write_text("{half written")
    assert set(load_stats(tmp_path)) == {"emulator"}

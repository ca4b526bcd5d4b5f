"""``upfc-hil view``: finding a run's recordings, and a headless screenshot of them that shows
the project's blueprint, checked panel by panel and against the viewer's welcome screen."""

import argparse
import io
from pathlib import Path

import numpy as np
import pytest
import rerun.blueprint as rrb
from PIL import Image

from bridge.telemetry import Telemetry, default_blueprint
from bridge.wire import steps_per_sample
from emulator.scenarios import load_scenario
from tools.cli.view import add_arguments, run
from tools.drivers.batch import simulate
from tools.recordings.view import (
    ViewError,
    find_recordings,
    headless_viewer,
    open_viewer,
    screenshot,
    screenshot_available,
)

WIDTH, HEIGHT = 1920, 1080
TOP_BAR, TIME_PANEL = 0.05, 0.04
"""Fractions of the height left out: the top bar (orange warnings) and the time panel."""
LINE_FRACTION = 1.5e-3
"""A panel with a larger fraction of line pixels has plotted lines: one flat line across a
panel measured 3e-3, a legend alone 4e-4 (a recording still loading), an empty panel 0."""
ENTITIES = {
    "emulator": {"plant/output": ["P78 (MW)", "UPFC line P (MW)"],
                 "plant/m_se": ["m_se", "u applied"], "plant/voltages": ["V7", "V_dc"]},
    "controller": {"controller/alpha": ["alpha"]},
}
"""What the test pair holds, per file (a batch run has no identified parameters or timing)."""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A real-time run's pair, emulator.rrd and controller.rrd under one recording id, written
    by the processes' Telemetry from a batch run of I-A with pi+st (3 s: the fault at 1 s and
    its clearing). No Zenoh, so nothing else on the machine can disturb it."""
    out = tmp_path_factory.mktemp("pair")
    result = simulate(load_scenario("I-A"), "pi+st", duration=3.0)
    col = result.column
    values = {"plant/output": np.column_stack([col("p78_mw"), col("p_line_mw")]),
              "plant/m_se": np.column_stack([col("m_se"), col("delta_m_se")]),
              "plant/voltages": np.column_stack([col("v7_pu"), col("v_dc_pu")]),
              "controller/alpha": col("alpha")}
    for role, names in ENTITIES.items():
        step = steps_per_sample(result.dt) if role == "controller" else 1
        t = col("t")[::step]
        telemetry = Telemetry(out / f"{role}.rrd", "view-test", names)
        for entity in names:
            telemetry.send(entity, t, values[entity][::step], wall_s=t + 0.5)
        telemetry.close()
    return out


def _plot_area(png: bytes | Path) -> np.ndarray:
    """HSV pixels between the top bar and the time panel."""
    hsv = np.asarray(Image.open(io.BytesIO(png) if isinstance(png, bytes) else png)
                     .convert("RGB").convert("HSV"), dtype=np.int32)
    height = hsv.shape[0]
    return hsv[round(TOP_BAR * height): round((1 - TIME_PANEL) * height)]


def _lines(hsv: np.ndarray) -> np.ndarray:
    """Plotted-line pixels: saturated and not dark (the theme's greys and white text are
    neither)."""
    return (hsv[..., 1] > 115) & (hsv[..., 2] > 90)


def _layout() -> list[list[rrb.View]]:
    """The default blueprint's views as rows of equal panels (its layout today)."""
    root = default_blueprint().root_container
    assert isinstance(root, rrb.Vertical), "the check expects a vertical stack of rows"
    rows = [list(row.contents) for row in root.contents]
    assert all(isinstance(row, rrb.Horizontal) for row in root.contents)
    assert len({len(row) for row in rows}) == 1, "the check expects equal rows"
    return rows


def lined_panels(png: bytes | Path) -> np.ndarray:
    """Which panels of the blueprint's layout show plotted lines."""
    lines = _lines(_plot_area(png))
    rows = _layout()
    return np.array([[cell.mean() > LINE_FRACTION
                      for cell in np.array_split(band, len(rows[0]), axis=1)]
                     for band in np.array_split(lines, len(rows), axis=0)])


def looks_like_blueprint(png: bytes | Path, entities: set[str]) -> bool:
    """Lines in exactly the time-series panels of the blueprint whose origin holds data, in
    at least three hues: not a blank picture, not the welcome screen (one blue button), not a
    recording still loading (legends without lines), not another layout. Text-log panels are
    left out: their highlighted column headers are coloured like lines."""
    hsv = _plot_area(png)
    hues = np.bincount(hsv[..., 0][_lines(hsv)] * 12 // 256, minlength=12)
    layout = _layout()
    series = np.array([[isinstance(view, rrb.TimeSeriesView) for view in row] for row in layout])
    origins = [[str(view.origin).strip("/") for view in row] for row in layout]
    expected = np.array([[any(e == o or e.startswith(f"{o}/") for e in entities) for o in row]
                         for row in origins])
    return bool(np.array_equal(lined_panels(png)[series], expected[series])
                and (hues > 200).sum() >= 3)


def _entities() -> set[str]:
    return {entity for names in ENTITIES.values() for entity in names}


def test_find_recordings_takes_the_rrd_files_directly_in_the_folder(tmp_path):
    for name in ("controller.rrd", "emulator.rrd", "run.csv"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "study" / "case").mkdir(parents=True)
    (tmp_path / "study" / "case" / "run.rrd").write_bytes(b"")
    assert find_recordings(tmp_path) == [tmp_path / "controller.rrd", tmp_path / "emulator.rrd"]


def test_missing_folder_is_an_error(tmp_path):
    with pytest.raises(ViewError, match="no run folder"):
        find_recordings(tmp_path / "nowhere")


def test_folder_without_recordings_is_an_error(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "run.rrd").write_bytes(b"")
    with pytest.raises(ViewError, match=r"no \.rrd recording"):
        find_recordings(tmp_path)
    with pytest.raises(ViewError, match=r"no \.rrd recording"):
        screenshot(tmp_path, tmp_path / "x.png")


def test_command_line_arguments(tmp_path):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args([str(tmp_path), "--screenshot", "a.png", "--timeout", "5"])
    assert (args.run_dir, args.screenshot, args.timeout, args.web) == (
        tmp_path, Path("a.png"), 5.0, False)
    for bad in (["--screenshot", "a.png", "--web"], ["--timeout", "0"]):
        with pytest.raises(SystemExit):
            parser.parse_args([str(tmp_path), *bad])
    with pytest.raises(ViewError, match="no run folder"):
        run(parser.parse_args([str(tmp_path / "nowhere"), "--screenshot", "a.png"]))


def test_without_a_display_the_viewer_points_to_screenshot(run_dir, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewError, match="--screenshot"):
        open_viewer(run_dir)


def test_headless_viewer_without_a_vulkan_driver_says_what_to_install(monkeypatch):
    monkeypatch.setenv("WGPU_BACKEND", "vulkan")
    monkeypatch.setenv("VK_ICD_FILENAMES", "/nonexistent/icd.json")
    monkeypatch.setenv("VK_DRIVER_FILES", "/nonexistent/icd.json")
    with pytest.raises(ViewError, match="install mesa-vulkan-drivers"), headless_viewer():
        pass


def test_blank_picture_is_not_the_blueprint():
    buffer = io.BytesIO()
    Image.new("RGB", (WIDTH, HEIGHT), (13, 16, 17)).save(buffer, format="PNG")
    assert not looks_like_blueprint(buffer.getvalue(), _entities())


def test_screenshot_shows_the_blueprint_not_the_welcome_screen(run_dir, tmp_path):
    available, reason = screenshot_available()
    if not available:
        pytest.skip(f"headless Rerun screenshots need a Vulkan driver: {reason}")
    png = screenshot(run_dir, tmp_path / "shots" / "view.png", width=WIDTH, height=HEIGHT,
                     timeout_s=60)
    with headless_viewer(WIDTH, HEIGHT) as client:
        welcome = client.take_screenshot()
    assert Image.open(png).size == (WIDTH, HEIGHT)
    assert looks_like_blueprint(png, _entities()), lined_panels(png)
    assert not looks_like_blueprint(welcome, _entities())


@pytest.mark.slow
def test_a_run_streams_live_to_a_viewer_and_still_writes_its_files(tmp_path):
    """``upfc-hil run --viewer URL``: both processes stream to a (headless) viewer on loopback
    while writing their own .rrd files."""
    import subprocess
    import sys
    import time

    from tools.drivers.pair import free_port

    available, reason = screenshot_available()
    if not available:
        pytest.skip(reason)
    port = free_port()
    with headless_viewer(port=port) as client:
        done = subprocess.run([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                               "--duration", "3", "--mode", "lockstep", "--out", str(tmp_path),
                               "--viewer", f"rerun+http://127.0.0.1:{port}/proxy"],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        deadline = time.monotonic() + 30
        while True:
            recordings = [r for r in client.get_state().recordings if "upfc-hil" in r.store_id]
            ends = {t.name: t.end for r in recordings for t in r.timelines}
            if ends.get("plant_time", 0) >= 2.9e9 or time.monotonic() > deadline:
                break
            time.sleep(0.2)
    assert len(recordings) == 1  # both processes' streams are one recording
    assert ends["plant_time"] >= 2.9e9  # nanoseconds: the whole 3 s arrived
    assert find_recordings(tmp_path) == [tmp_path / "controller.rrd", tmp_path / "emulator.rrd"]

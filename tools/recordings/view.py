"""``upfc-hil view DIR``: a run folder's recordings in the Rerun viewer, or a screenshot of them.

A real-time run leaves ``emulator.rrd`` and ``controller.rrd`` with one recording id, which the
viewer shows as one recording; a batch run leaves ``run.rrd``. Every file carries the project's
blueprint (``bridge.telemetry.default_blueprint``, embedded by ``Telemetry``): Rerun 0.41 loads
local ``.rrd`` files through its Viewer catalog, under a generated application id, and there
only a file's embedded default blueprint applies, not one sent or opened afterwards (``.rbl``).
So the viewer is given the files alone, and the screenshot waits until it shows that
blueprint's views.

Every viewer started here binds 127.0.0.1: Rerun's default bind is 0.0.0.0.
"""

import contextlib
import ctypes.util
import os
import re
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np
import rerun.blueprint as rrb
import rerun_cli
from rerun.experimental import ViewerClient, ViewerState

from bridge.telemetry import PLANT_TIME, default_blueprint
from tools.drivers.pair import free_port

LOOPBACK = "127.0.0.1"
STABLE_SHOTS = 3
"""Identical screenshots in a row that count as a finished render (data arrives in chunks)."""
SHOT_INTERVAL_S = 0.2
VULKAN_ICD_DIRS = (Path("/usr/share/vulkan/icd.d"), Path("/etc/vulkan/icd.d"),
                   Path("/usr/local/share/vulkan/icd.d"))
INSTALL_HINT = "install mesa-vulkan-drivers (apt-get install mesa-vulkan-drivers)"


class ViewError(ValueError):
    """A run folder or a viewer that cannot be shown, in words for the command line."""


def find_recordings(run_dir: Path) -> list[Path]:
    """The ``*.rrd`` directly in ``run_dir`` (subfolders are other runs), sorted."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ViewError(f"no run folder {run_dir}")
    files = sorted(p for p in run_dir.glob("*.rrd") if p.is_file())
    if not files:
        raise ViewError(f"no .rrd recording in {run_dir}")
    return files


def rerun_binary() -> Path:
    """The viewer binary itself, not the ``.venv/bin/rerun`` shim that runs it as a child: the
    PID we stop must be the viewer's."""
    path = Path(rerun_cli.__file__).with_name("rerun")
    if not os.access(path, os.X_OK):
        raise ViewError(f"the Rerun viewer binary is missing: {path} (reinstall rerun-sdk)")
    return path


def blueprint_views() -> set[tuple[str, str]]:
    """(name, origin) of every view in the project's default blueprint."""
    views: set[tuple[str, str]] = set()
    pending: list[rrb.Container | rrb.View] = [default_blueprint().root_container]
    while pending:
        item = pending.pop()
        if isinstance(item, rrb.View):
            views.add((str(item.name), str(item.origin)))
        else:
            pending.extend(item.contents)
    return views


def open_viewer(run_dir: Path, *, web: bool = False) -> int:
    """Show the recordings in the native viewer (or the web viewer) until it is closed."""
    files = find_recordings(run_dir)
    command = [str(rerun_binary()), "--bind", LOOPBACK]
    if web:
        command.append("--web-viewer")
    code = subprocess.run([*command, *map(str, files)], check=False).returncode
    if code != 0 and not web and not (os.environ.get("DISPLAY")
                                      or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewError("the Rerun viewer needs a display (neither DISPLAY nor WAYLAND_DISPLAY "
                        "is set): use --screenshot FILE.png, or --web for the web viewer on "
                        f"http://{LOOPBACK}:9090")
    if code != 0:
        raise ViewError(f"the Rerun viewer exited with code {code}")
    return 0


def spawn_viewer(port: int | None = None) -> str:
    """Start a native viewer on loopback for a live run, left running for the user to close;
    returns the gRPC URL the processes stream to."""
    port = free_port() if port is None else port
    proc = subprocess.Popen([str(rerun_binary()), "--bind", LOOPBACK, "--port", str(port)],
                            stdin=subprocess.DEVNULL, start_new_session=True)
    url = f"rerun+http://{LOOPBACK}:{port}/proxy"
    deadline = time.monotonic() + 10.0
    while proc.poll() is None and time.monotonic() < deadline:
        try:
            ViewerClient.connect(url)
            break
        except (OSError, RuntimeError):
            time.sleep(0.1)
    if proc.poll() is not None:
        raise ViewError(f"the Rerun viewer exited with code {proc.returncode}"
                        + ("" if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
                           else " (no display here: record, then upfc-hil view DIR "
                                "--screenshot FILE.png)"))
    print(f"live viewer: PID {proc.pid}, {url}")
    return url


def screenshot_available() -> tuple[bool, str]:
    """Whether the headless viewer can be expected to start here, and why not.

    A static look (binary, Vulkan loader, a Vulkan driver), so that a failing screenshot is a
    failure, not a reason to skip."""
    try:
        rerun_binary()
    except ViewError as exc:
        return False, str(exc)
    if ctypes.util.find_library("vulkan") is None:
        return False, f"no Vulkan loader (libvulkan.so.1): {INSTALL_HINT}"
    drivers = os.environ.get("VK_DRIVER_FILES") or os.environ.get("VK_ICD_FILENAMES")
    if not drivers and not any(d.is_dir() and any(d.glob("*.json")) for d in VULKAN_ICD_DIRS):
        return False, f"no Vulkan driver in {', '.join(map(str, VULKAN_ICD_DIRS))}: {INSTALL_HINT}"
    return True, ""


def _log_tail(log: IO[bytes], lines: int = 3) -> str:
    log.flush()
    log.seek(0)
    text = re.sub(r"\x1b\[[0-9;]*m", "", log.read().decode(errors="replace"))
    return " | ".join(line.strip() for line in text.strip().splitlines()[-lines:])


def _exited(proc: subprocess.Popen, log: IO[bytes]) -> ViewError:
    log.seek(0)
    if b"No graphics adapter" in log.read():
        return ViewError(f"the headless Rerun viewer found no graphics adapter: {INSTALL_HINT}")
    return ViewError(f"the headless Rerun viewer exited with code {proc.returncode}: "
                     f"{_log_tail(log)}")


@contextlib.contextmanager
def headless_viewer(width: int = 1920, height: int = 1080, timeout_s: float = 30.0,
                    port: int | None = None) -> Iterator[ViewerClient]:
    """A headless viewer of our own on a loopback port (a free one by default), connected and
    answering; stopped by its PID on the way out, whatever happened."""
    port = free_port() if port is None else port
    env = {**os.environ}
    env.setdefault("WGPU_BACKEND", "vulkan")
    command = [str(rerun_binary()), "--headless", "--bind", LOOPBACK, "--port", str(port),
               "--window-size", f"{width}x{height}"]
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + timeout_s
            while True:
                if proc.poll() is not None:
                    raise _exited(proc, log)
                try:
                    client = ViewerClient.connect(f"rerun+http://{LOOPBACK}:{port}/proxy")
                    client.get_state()
                    break
                except (OSError, RuntimeError):
                    if time.monotonic() > deadline:
                        raise ViewError(f"the headless Rerun viewer did not answer within "
                                        f"{timeout_s:g} s: {_log_tail(log)}") from None
                    time.sleep(0.05)
            try:
                yield client
            except (OSError, RuntimeError) as exc:
                if proc.poll() is not None:
                    raise _exited(proc, log) from exc
                raise
        finally:
            proc.terminate()
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _shows_blueprint(state: ViewerState, store_ids: set[str], views: set[tuple[str, str]]) -> bool:
    """The recording is active, has arrived, and the blueprint's views are all on screen."""
    shown = {(v.name, v.origin) for v in state.views if v.visible}
    recordings = [r for r in state.recordings if r.store_id in store_ids]
    return (state.active_recording in store_ids and not state.loading and views <= shown
            and bool(recordings) and all(t.end is not None for r in recordings
                                         for t in r.timelines))


def screenshot(run_dir: Path, png_path: Path, *, width: int = 1920, height: int = 1080,
               timeout_s: float = 60.0) -> Path:
    """Render the run's recordings with the project's blueprint in a headless viewer and save
    the picture, on plant time, the whole run in view (of several recordings, the last opened).

    Bounded by ``timeout_s`` (plus at most one viewer call, which Rerun bounds at 15 s)."""
    files = find_recordings(run_dir)
    png_path = Path(png_path)
    deadline = time.monotonic() + timeout_s
    views = blueprint_views()
    with headless_viewer(width, height, timeout_s) as client:
        store_ids = set(client.open([str(p.resolve()) for p in files]).store_ids)
        while not _shows_blueprint(state := client.get_state(), store_ids, views):
            if time.monotonic() > deadline:
                shown = sorted(v.name for v in state.views)
                raise ViewError(f"the viewer did not show the recordings of {run_dir} with the "
                                f"project's blueprint within {timeout_s:g} s (views: {shown})")
            time.sleep(SHOT_INTERVAL_S)
        recording = next(r for r in state.recordings if r.store_id == state.active_recording)
        ends = {t.name: t.end for t in recording.timelines}
        if PLANT_TIME in ends:
            client.set_time(PLANT_TIME, duration=np.timedelta64(ends[PLANT_TIME], "ns"),
                            play_state="paused")
        previous, same = b"", 0
        while same < STABLE_SHOTS - 1:
            if time.monotonic() > deadline:
                raise ViewError(f"the viewer's picture did not settle within {timeout_s:g} s")
            time.sleep(SHOT_INTERVAL_S)
            picture = client.take_screenshot()
            same = same + 1 if picture == previous else 0
            previous = picture
    png_path.parent.mkdir(parents=True, exist_ok=True)
    png_path.write_bytes(previous)
    return png_path

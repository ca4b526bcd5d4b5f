"""This machine's platform floor: what ``make bench`` measured a bare paced loop to get here,
kept for the run verdicts (``bridge.summary``) to judge a run's overruns against.

``record_floor`` stores ``tools.bench.floor.platform_floor()``'s dict, with when and on which
host, in a per-user, per-machine file: ``$XDG_CACHE_HOME/upfc-hil/platform-floor-<host>.json``
(``~/.cache`` without ``XDG_CACHE_HOME``), or the file ``UPFC_HIL_FLOOR_FILE`` names (tests
point it at a temporary folder, never at the real cache). ``last_floor`` reads it back, or
None when there is none, it cannot be read, or another host recorded it (a shared home).
"""

import json
import os
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from bridge.stats import OutputError, write_json

FLOOR_FILE_ENV = "UPFC_HIL_FLOOR_FILE"
FLOOR_LATE_US = 500.0
"""A bare loop's wake-up this late would have cost a 1 ms plant step its deadline."""
FLOOR_LATE_KEY = f"late_over_{FLOOR_LATE_US:g}_us"
"""The floor's count of wake-ups later than ``FLOOR_LATE_US`` (derived: a new threshold
renames the count, and a floor recorded under the old one reads as having none)."""

FLOOR_MEASURED_BY_KEY = "measured_by"
"""Set on a short floor a run measured for itself (``first_floor``): the verdict says so."""


def floor_path() -> Path:
    """Where this machine's floor is kept."""
    override = os.environ.get(FLOOR_FILE_ENV)
    if override:
        return Path(override)
    cache = os.environ.get("XDG_CACHE_HOME")
    # the XDG spec: a relative XDG_CACHE_HOME is invalid and is ignored
    root = Path(cache) if cache and Path(cache).is_absolute() else Path.home() / ".cache"
    return root / "upfc-hil" / f"platform-floor-{socket.gethostname()}.json"


def record_floor(floor: dict) -> Path:
    """Keep ``floor`` (a ``platform_floor()`` dict) as this machine's; returns the file.
    OutputError when it cannot be written."""
    path = floor_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make {path.parent}: {exc.strerror or exc}") from exc
    write_json(path, {**floor, "hostname": socket.gethostname(),
                      "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    return path


def last_floor() -> dict | None:
    """This machine's recorded floor, or None (none, unreadable, or another host's)."""
    try:
        floor = json.loads(floor_path().read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(floor, dict) or floor.get("hostname") != socket.gethostname():
        return None
    return floor


def late_per_minute(floor: dict) -> float | None:
    """The floor's late wake-ups per minute, or None for a floor without them."""
    late, seconds = floor.get(FLOOR_LATE_KEY), floor.get("seconds")
    if not (isinstance(late, int | float) and isinstance(seconds, int | float) and seconds > 0):
        return None
    return late * 60.0 / seconds


def first_floor(seconds: float, measure: Callable[[float], dict], say: Callable[[str], None]
                ) -> dict | None:
    """This machine's recorded floor; where there is none, one measured for ``seconds`` by
    ``measure`` (``tools.bench.floor.platform_floor``) and recorded, so that the first run
    on a machine judges its own timing. None when ``seconds`` is 0 and none is recorded, or
    the measurement failed (said: the run goes on); a floor that cannot be recorded is said
    (``say``) and still returned."""
    floor = last_floor()
    if floor is not None or seconds <= 0:
        return floor
    say(f"no platform floor recorded on this machine: measuring one for {seconds:g} s "
        f"before the run (make bench records a longer one)")
    try:
        measured = measure(seconds)
    except (OSError, ValueError, subprocess.SubprocessError) as exc:
        say(f"the floor could not be measured ({exc}): the run's timing is not judged")
        return None
    floor = {**measured, FLOOR_MEASURED_BY_KEY: "this machine's first run measured"}
    try:
        record_floor(floor)
    except OutputError as exc:
        say(f"{exc}: the floor holds for this run only")
    return {**floor, "hostname": socket.gethostname()}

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
import time
from pathlib import Path

from bridge.stats import OutputError, write_json

FLOOR_FILE_ENV = "UPFC_HIL_FLOOR_FILE"
FLOOR_LATE_KEY = "late_over_500_us"
"""The floor's count of late wake-ups (``tools.bench.floor.FLOOR_LATE_US``)."""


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

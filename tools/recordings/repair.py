"""``upfc-hil repair DIR``: make the recordings of a killed process whole again.

A process stopped by SIGINT, SIGTERM or a crash it survives closes its recording properly. One
killed outright (SIGKILL, power loss) leaves an ``.rrd`` holding everything up to its last
flush (once per plant second) but no footer, and ``rerun rrd verify`` refuses it ("Missing RRD
footer"). Rerun re-encodes such a file completely with ``rerun rrd optimize``; repair does
that, verifies the result, and keeps the original beside it (``.rrd.unrepaired``): nothing is
overwritten before a good copy exists.
"""

import subprocess
from pathlib import Path

from tools.recordings.view import find_recordings, rerun_binary


class RepairError(ValueError):
    """A recording that could not be repaired; the message says which and why."""


def verifies(path: Path) -> bool:
    """Whether ``rerun rrd verify`` accepts the file."""
    done = subprocess.run([str(rerun_binary()), "rrd", "verify", str(path)],
                          capture_output=True, text=True, timeout=300)
    return done.returncode == 0


def repair(run_dir: Path) -> dict[str, str]:
    """Repair every recording in ``run_dir`` that does not verify; what happened to each."""
    outcome = {}
    for path in find_recordings(Path(run_dir)):
        if verifies(path):
            outcome[path.name] = "verified"
            continue
        fixed = path.with_name(path.name + ".repairing")
        done = subprocess.run([str(rerun_binary()), "rrd", "optimize", str(path), "-o",
                               str(fixed)], capture_output=True, text=True, timeout=600)
        if done.returncode != 0 or not verifies(fixed):
            fixed.unlink(missing_ok=True)
            tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
            raise RepairError(f"{path}: rerun could not re-encode it ({tail[0]})")
        path.rename(path.with_name(path.name + ".unrepaired"))
        fixed.rename(path)
        outcome[path.name] = f"repaired (original kept as {path.name}.unrepaired)"
    return outcome

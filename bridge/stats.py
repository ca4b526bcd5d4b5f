"""Deadline and timing statistics: preallocated series, percentiles, histograms, JSON.

A paced loop only appends floats to preallocated arrays (``Series.add``); percentiles and
histograms are computed once, at the end. ``write_json`` is atomic (write, then rename), so a
process stopped at any moment leaves either the previous file or a complete new one.
"""

import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

PERCENTILES = (50, 90, 99, 99.9)
HISTOGRAM_EDGES_US = (0, 10, 20, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000,
                      50_000, 100_000, 1_000_000)


class Series:
    """A bounded sample of one timing quantity in microseconds (the last ``capacity`` kept)."""

    def __init__(self, capacity: int) -> None:
        # written through now: np.zeros' pages would be faulted in one by one as a long run
        # fills them (a soak's resident memory then grew by the series, not by a leak)
        self._data = np.full(capacity, 0.0)
        self.count = 0

    def add(self, value_us: float) -> None:
        self._data[self.count % self._data.size] = value_us
        self.count += 1

    def values(self) -> np.ndarray:
        return self._data[: min(self.count, self._data.size)]

    def summary(self) -> dict:
        v = self.values()
        if v.size == 0:
            return {"count": 0}
        out: dict[str, object] = {"count": self.count, "mean_us": float(v.mean()),
                                  "max_us": float(v.max())}
        for p in PERCENTILES:
            out[f"p{p:g}_us"] = float(np.percentile(v, p))
        hist, _ = np.histogram(np.clip(v, 0, HISTOGRAM_EDGES_US[-1] - 1), HISTOGRAM_EDGES_US)
        out["histogram_us"] = {"edges": list(HISTOGRAM_EDGES_US), "counts": hist.tolist()}
        return out


class Timings(dict[str, Series]):
    """A process's timing series, keyed by their names in the stats file."""

    def __init__(self, capacity: int, names: Iterable[str]) -> None:
        super().__init__((name, Series(capacity)) for name in names)

    def summary(self) -> dict:
        return {name: series.summary() for name, series in self.items()}


class MissCounter:
    """Deadline outcomes: count, misses, miss rate, longest run of consecutive misses."""

    def __init__(self) -> None:
        self.cycles = 0
        self.misses = 0
        self.run = 0
        self.longest_run = 0

    def add(self, missed: bool) -> None:
        self.cycles += 1
        if missed:
            self.misses += 1
            self.run += 1
            self.longest_run = max(self.longest_run, self.run)
        else:
            self.run = 0

    def summary(self) -> dict:
        return {"cycles": self.cycles, "misses": self.misses,
                "miss_rate": self.misses / self.cycles if self.cycles else 0.0,
                "longest_miss_run": self.longest_run}


class OutputError(RuntimeError):
    """The run folder cannot be written (a full disk, most likely): the run stops, keeping
    what was written before."""


def write_json(path: Path, content: dict) -> None:
    """Atomically: the previous file stays whole if this write fails."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(json.dumps(content, indent=2) + "\n")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc


"""A sweep's heat maps: one figure per setting over the spec's two axes (the median over every
other axis of the cases in each cell), and the difference between two settings (the median of
their paired, same-case differences). A numeric axis with more than MAX_LEVELS values (an
lhs sample) is binned into MAX_LEVELS equal bins."""

import itertools
import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from tools.analysis.figures import pyplot
from tools.studies.sweep_spec import NUMERIC_AXES, SweepSpec, case_key

MAX_LEVELS = 8
SCALE = {"damping_ratio": (100.0, "damping ratio (%)"), "freq_hz": (1.0, "frequency (Hz)"),
         "p78_rms_mw": (1.0, "P78 RMS (MW)"), "rms_ratio": (1.0, "P78 RMS ratio"),
         "saturated_share": (1.0, "saturated share")}


def _levels(values: list[Any], axis: str) -> tuple[list[str], Any]:
    """Tick labels and a function from a value to its level's index."""
    distinct = sorted(set(values), key=lambda v: (v is None, v))
    if axis in NUMERIC_AXES and len(distinct) > MAX_LEVELS:
        edges = np.linspace(min(distinct), max(distinct), MAX_LEVELS + 1)
        labels = [f"{(a + b) / 2:.4g}" for a, b in itertools.pairwise(edges)]
        return labels, lambda v: min(int(np.searchsorted(edges, v, side="right")) - 1,
                                     MAX_LEVELS - 1)
    labels = ["off" if v is None else f"{v:g}" if isinstance(v, float) else str(v)
              for v in distinct]
    return labels, distinct.index


def _grid(cells: dict[tuple[int, int], list[float]], nx: int, ny: int) -> np.ndarray:
    grid = np.full((ny, nx), np.nan)
    for (i, j), values in cells.items():
        finite = [v for v in values if v is not None and math.isfinite(v)]
        if finite:
            grid[j, i] = statistics.median(finite)
    return grid


def _draw(grid: np.ndarray, xs: list[str], ys: list[str], spec: SweepSpec, title: str,
          label: str, path: Path, diverging: bool = False) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(1.2 * len(xs) + 3, 0.8 * len(ys) + 2))
    span = np.nanmax(np.abs(grid)) if np.isfinite(grid).any() else 1.0
    image = ax.imshow(grid, origin="lower", aspect="auto",
                      cmap="RdBu" if diverging else "viridis",
                      **({"vmin": -span, "vmax": span} if diverging else {}))
    for (j, i), v in np.ndenumerate(grid):
        ax.text(i, j, "n/a" if np.isnan(v) else f"{v:.3g}", ha="center", va="center",
                fontsize=8, color="black" if diverging else "white")
    ax.set_xticks(range(len(xs)), xs)
    ax.set_yticks(range(len(ys)), ys)
    ax.set_xlabel(spec.figures["x"])
    ax.set_ylabel(spec.figures["y"])
    ax.set_title(title)
    fig.colorbar(image, ax=ax, label=label)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(rows: list[dict], spec: SweepSpec, folder: Path) -> dict[str, Path]:
    """The heat maps of ``rows``; a cell without a finite value (its points failed, or no
    mode was estimated) reads "n/a"."""
    x, y, value = spec.figures["x"], spec.figures["y"], spec.figures["value"]
    if x is None or y is None:
        return {}
    scale, label = SCALE[value]
    xs, x_of = _levels([r[x] for r in rows], x)
    ys, y_of = _levels([r[y] for r in rows], y)
    written: dict[str, Path] = {}
    by_setting: dict[str, dict[str, float | None]] = {}
    for setting in spec.settings:
        cells: dict[tuple[int, int], list[float]] = {}
        for r in rows:
            if r["setting"] != setting:
                continue
            v = r.get(value) if r["status"] == "ok" else None
            v = None if v is None else scale * v
            by_setting.setdefault(setting, {})[case_key(r)] = v
            cells.setdefault((x_of(r[x]), y_of(r[y])), []).append(v)  # type: ignore[arg-type]
        if cells:
            written[f"heatmap-{setting}"] = _draw(
                _grid(cells, len(xs), len(ys)), xs, ys, spec,
                f"{setting}\n{label}, median over the other axes", label,
                folder / f"heatmap-{value}-{setting}.png")
    if spec.figures["difference"]:
        a, b = spec.figures["difference"]
        cells = {}
        for r in rows:
            if r["setting"] != a:
                continue
            va = by_setting.get(a, {}).get(case_key(r))
            vb = by_setting.get(b, {}).get(case_key(r))
            diff = None if va is None or vb is None else va - vb
            cells.setdefault((x_of(r[x]), y_of(r[y])), []).append(diff)  # type: ignore[arg-type]
        if cells:
            written["difference"] = _draw(
                _grid(cells, len(xs), len(ys)), xs, ys, spec,
                f"{a} minus {b}\n{label}, median of same-case differences", label,
                folder / f"difference-{value}-{a}-minus-{b}.png", diverging=True)
    return written

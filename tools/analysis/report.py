"""``upfc-hil report DIR``: one markdown page, ``DIR/report.md``, for any run folder.

A run folder holds what different tools left there (stats JSON, CSV, ``.npy``, ``.rrd``, PNG);
a reviewer wants one page that says what ran, how it went and how the deadlines fared, without
knowing which tool wrote which file. The folder's kinds are told by the files present, and
every part found is rendered: a real-time or lockstep run, a batch simulation, a SISO study, a
Table II study, a viewer screenshot, the recordings. Figures the page needs and no tool drew
(``report-*.png``) are drawn from the data files; image links are relative to DIR, so the
folder can be moved or published as it is.
"""

import argparse
import json
import shlex
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from urllib.parse import quote

import numpy as np

from bridge.run_folder import ROLES, TRAJECTORY, Trajectory, read_trajectory, stats_path
from bridge.stats import PERCENTILES
from tools.analysis.figures import pyplot

REPORT_NAME = "report.md"
TRAJECTORY_FIGURE = "report-trajectory.png"
RUN_FIGURE = "report-run.png"
LOOKED_FOR = (*(stats_path(Path(), role).name for role in ROLES), TRAJECTORY,
              "run.csv", "run.json", "siso.json", "siso.png", "table2.md", "adaptive.md",
              "figures/*.png", "screenshot.png", "*.rrd")

SIMULATE_FIGURES = (
    ("steps", "steps"),
    ("duration_s", "plant time (s)"),
    ("dt", "step (s)"),
    ("completed", "completed"),
    ("real_time_factor", "faster than real time (x)"),
    ("p78_initial_mw", "P78 initial (MW)"),
    ("p78_final_mw", "P78 final (MW)"),
    ("p78_swing_first_5s_mw", "P78 swing, 1.5-6.5 s (MW)"),
    ("p78_swing_last_5s_mw", "P78 swing, last 5 s (MW)"),
    ("p78_swing_by_5s_window_mw", "P78 swing by 5 s window (MW)"),
    ("max_speed_deviation", "largest speed deviation (pu)"),
    ("max_abs_delta_m_se", "largest abs(delta m_se)"),
    ("st_counters", "self-tuning counters"),
)
SISO_FIGURES = (
    ("seed", "seed"),
    ("stable", "stable"),
    ("samples_run", "samples run"),
    ("n_samples", "samples planned"),
    ("param_error_1s", "parameter error at 1 s (relative)"),
    ("param_error_10s", "parameter error at 10 s (relative)"),
    ("param_error_end", "parameter error at the end (relative)"),
    ("tracking_rms_last_30s", "tracking RMS, last 30 s"),
    ("max_abs_u", "largest abs(u)"),
    ("alpha_min_setting", "alpha_min setting"),
    ("alpha_range", "alpha range"),
    ("alpha_median", "alpha median"),
    ("alpha_outside_feasible", "alpha outside its feasible interval (samples)"),
    ("controller_counters", "controller counters"),
    ("real_time_factor", "faster than real time (x)"),
)


class ReportError(ValueError):
    """A run folder that cannot be reported, in words for the command line."""


# --- reading -------------------------------------------------------------------------------
def _read_json(path: Path) -> dict:
    """A JSON object from ``path``; anything else is a ReportError naming the file."""
    try:
        content = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ReportError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read it ({exc})") from None
    if not isinstance(content, dict):
        raise ReportError(f"{path}: expected a JSON object, found {type(content).__name__}")
    return content


def _read_csv(path: Path, required: Sequence[str]) -> dict[str, np.ndarray]:
    """The columns of a numeric CSV table with a header line, by name."""
    try:
        with path.open() as f:
            header = [name.strip() for name in f.readline().strip().split(",")]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # loadtxt warns on an empty body
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read it ({exc})") from None
    except ValueError as exc:
        raise ReportError(f"{path}: not a numeric CSV table ({exc})") from None
    missing = [name for name in required if name not in header]
    if missing:
        raise ReportError(f"{path}: no column {', '.join(missing)} in the header line")
    if data.size == 0:
        raise ReportError(f"{path}: no data rows")
    if data.shape[1] != len(header):
        raise ReportError(f"{path}: {data.shape[1]} columns of data for {len(header)} names "
                          "in the header line")
    return {name: data[:, i] for i, name in enumerate(header)}


def _read_trajectory(run_dir: Path) -> Trajectory:
    """The emulator's trajectory by column name (``bridge.run_folder``)."""
    try:
        return read_trajectory(run_dir)
    except (OSError, ValueError, EOFError) as exc:
        raise ReportError(f"{run_dir / TRAJECTORY}: not a numpy array file of a run ({exc})"
                          ) from None


def _get(content: object, *keys: str) -> object:
    """``content[k1][k2]...``, or None where a level is missing (partial stats files)."""
    for key in keys:
        if not isinstance(content, dict):
            return None
        content = content.get(key)
    return content


# --- markdown ------------------------------------------------------------------------------
def _cell(value: object) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return ", ".join(_cell(v) for v in value) if value else "-"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_cell(v)}" for k, v in value.items()) if value else "-"
    return str(value).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _figures_table(summary: dict, figures: Sequence[tuple[str, str]]) -> str | None:
    rows = [(label, summary[key]) for key, label in figures if key in summary]
    return _table(("figure", "value"), rows) if rows else None


def _image(run_dir: Path, path: Path, caption: str) -> str:
    return f"![{caption}]({quote(path.relative_to(run_dir).as_posix())})"


def _size(n_bytes: int) -> str:
    if n_bytes < 1000:
        return f"{n_bytes} B"
    exponent = min(int(np.log10(n_bytes) // 3), 3)
    return f"{n_bytes / 1000 ** exponent:.1f} {('kB', 'MB', 'GB')[exponent - 1]}"


def _save(fig, path: Path) -> None:
    """Save and close a figure; a folder that cannot be written is a ReportError."""
    try:
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise ReportError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        pyplot().close(fig)


# --- real-time / lockstep runs -------------------------------------------------------------
def _overview(stats: dict[str, dict]) -> str:
    roles = list(stats)

    def row(label: str, get) -> list[object]:
        return [label, *(get(stats[r]) for r in roles)]

    def planned_s(s: dict) -> object:
        steps, dt = s.get("steps_planned"), s.get("dt_s")
        return steps * dt if isinstance(steps, int) and isinstance(dt, float) else None

    return _table(("", *roles), [
        row("run id", lambda s: s.get("run_id")),
        row("mode", lambda s: s.get("mode")),
        row("scenario", lambda s: s.get("scenario")),
        row("plant step / sample time (s)", lambda s: s.get("dt_s", s.get("ts_s"))),
        row("deadline after wake-up (s)", lambda s: s.get("deadline_s")),
        row("planned plant time (s)", planned_s),
        row("plant time reached (s)", lambda s: s.get("plant_time_s")),
        row("steps run / planned", lambda s: None if "steps" not in s
            else f"{s['steps']} / {s.get('steps_planned', '-')}"),
        row("controller cycles", lambda s: s.get("cycles")),
        row("controls applied / published", lambda s: s.get("controls_applied",
                                                            s.get("controls_published"))),
        row("measurements published", lambda s: s.get("measurements_published")),
        row("stopped by", lambda s: s.get("stopped_by")),
    ])


def _deadline_table(stats: dict[str, dict]) -> str:
    roles = list(stats)

    def row(label: str, *keys: str) -> list[object]:
        return [label, *(_get(stats[r], *keys) for r in roles)]

    def rate(s: dict) -> object:
        value = _get(s, "deadline", "miss_rate")
        return f"{100 * value:.3g} %" if isinstance(value, float) else None

    def reanchored(s: dict) -> object:
        policy = s.get("overrun_policy")
        return None if not isinstance(policy, dict) else (
            f"{policy.get('reanchors', '-')} / {policy.get('steps_skipped', '-')}")

    return _table(("", *roles), [
        row("cycles (steps / samples)", "deadline", "cycles"),
        row("deadline misses / overruns", "deadline", "misses"),
        ["miss rate", *(rate(stats[r]) for r in roles)],
        row("longest miss run", "deadline", "longest_miss_run"),
        ["re-anchors / steps skipped", *(reanchored(stats[r]) for r in roles)],
        row("watchdog trips", "watchdog", "trips"),
        row("frames accepted", "frames", "accepted"),
        row("frames rejected", "frames", "rejected_total"),
        row("frames lost (sequence gaps)", "frames", "gaps"),
        row("stale periods (no fresh input)", "frames", "stale"),
    ])


def _timing_table(stats: dict[str, dict]) -> str | None:
    quantiles = [f"p{p:g}" for p in PERCENTILES]
    rows = []
    for role, content in stats.items():
        timing = content.get("timing")
        for name, series in (timing.items() if isinstance(timing, dict) else ()):
            if isinstance(series, dict):
                rows.append([role, name, series.get("count"), series.get("mean_us"),
                             *(series.get(f"{q}_us") for q in quantiles), series.get("max_us")])
    if not rows:
        return None
    return _table(("process", "quantity", "count", "mean", *quantiles, "max"), rows)


def _rejected_table(stats: dict[str, dict]) -> str:
    roles = list(stats)
    recorded = {r: _get(stats[r], "frames", "rejected") for r in roles}
    by_role = {r: v if isinstance(v, dict) else {} for r, v in recorded.items()}
    reasons = list(dict.fromkeys(k for counts in by_role.values() for k in counts))
    rows = [[reason, *(by_role[r].get(reason, 0) for r in roles)] for reason in reasons
            if any(by_role[r].get(reason) for r in roles)]
    if not rows:
        counted = ", ".join(reasons) if reasons else "none recorded"
        return f"No frame was rejected (reasons counted: {counted})."
    rows.append(["total", *(_get(stats[r], "frames", "rejected_total") for r in roles)])
    return _table(("reason", *roles), rows)


def _trajectory_figure(trajectory: Trajectory, path: Path, title: str) -> None:
    """Tie-line power (or the SISO output) and the add-on input u over plant time."""
    plt = pyplot()
    t, u = trajectory.column("t"), trajectory.column("u_applied")
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    if "p78" not in trajectory.columns:
        if "y_ref" in trajectory.columns:
            axes[0].plot(t, trajectory.column("y_ref"), "k--", lw=1, label="reference $y_{ref}$")
        axes[0].plot(t, trajectory.column("y"), lw=1, label="plant output $y$")
        axes[0].set_ylabel("plant output")
    else:
        axes[0].plot(t, 100.0 * trajectory.column("p78"), lw=1, label="P78")
        axes[0].set_ylabel("tie-line power (MW)")
    axes[1].plot(t, u, lw=1, label="add-on input u")
    axes[1].set_ylabel("u")
    axes[1].set_xlabel("plant time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)  # 400 MW +- a swing, not "+3.998e2"
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    _save(fig, path)


def _realtime_section(run_dir: Path) -> list[str]:
    stats = {r: _read_json(stats_path(run_dir, r)) for r in ROLES
             if stats_path(run_dir, r).is_file()}
    trajectory = run_dir / TRAJECTORY
    if not stats and not trajectory.is_file():
        return []
    lockstep = bool(stats) and {s.get("mode") for s in stats.values()} == {"lockstep"}
    blocks = ["## Lockstep run" if lockstep else "## Real-time run"]
    if stats:
        blocks.append(_overview(stats))
        run_ids = {s.get("run_id") for s in stats.values()}
        if len(run_ids) > 1:
            blocks.append("**The two stats files carry different run ids**: they are not from "
                          "the same run.")
        warned = [f"- {role}: real-time setup warning: {_cell(warning)}"
                  for role, content in stats.items()
                  for warning in content.get("realtime_warnings") or ()]
        if warned:
            blocks.append("\n".join(warned))
        blocks.append("### Deadline statistics")
        if lockstep:
            blocks.append("Lockstep: the loops are not paced, so no deadlines are counted.")
        blocks.append(_deadline_table(stats))
        blocks.append("Timing, per process and quantity (us):")
        timing = _timing_table(stats)
        blocks.append(timing or "No percentiles in the stats files: a run that did not reach "
                      "its end leaves the in-run updates, which carry counters only.")
        blocks.append("### Rejected frames by reason")
        blocks.append(_rejected_table(stats))
        counters = _get(stats.get("controller"), "controller", "counters")
        if isinstance(counters, dict):
            blocks.append(f"Self-tuning controller at the end: {_cell(counters)}; alpha "
                          f"{_cell(_get(stats['controller'], 'controller', 'alpha'))}.")
    blocks.append("### Trajectory")
    if not trajectory.is_file():
        blocks.append(f"No `{TRAJECTORY}` in this folder.")
        return blocks
    named = _read_trajectory(run_dir)
    if named.data.shape[0] == 0:
        blocks.append(f"`{TRAJECTORY}` is empty: the plant never stepped.")
        return blocks
    scenario = _get(stats.get("emulator"), "scenario") or "emulator"
    _trajectory_figure(named, run_dir / TRAJECTORY_FIGURE,
                       f"{scenario}: plant output and add-on input ({named.data.shape[0]} "
                       f"steps)")
    blocks.append(_image(run_dir, run_dir / TRAJECTORY_FIGURE,
                         "plant output and add-on input u over plant time"))
    return blocks


# --- batch simulation ----------------------------------------------------------------------
def _run_figure(columns: dict[str, np.ndarray], path: Path, title: str) -> None:
    """P78, the add-on's delta m_se and (when the add-on ran) alpha over plant time."""
    plt = pyplot()
    t = columns["t"]
    alpha = columns.get("alpha")
    panels = [("p78_mw", "P78 (MW)"), ("delta_m_se", "delta m_se (u)")]
    if alpha is not None and np.isfinite(alpha).any():
        panels.append(("alpha", r"$\alpha$"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.6 * len(panels)), sharex=True)
    for ax, (name, label) in zip(axes, panels, strict=True):
        ax.plot(t, columns[name], lw=1)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    _save(fig, path)


def _simulate_section(run_dir: Path) -> list[str]:
    csv, summary_file = run_dir / "run.csv", run_dir / "run.json"
    if not (csv.is_file() or summary_file.is_file()):
        return []
    blocks = ["## Batch simulation"]
    summary = _read_json(summary_file) if summary_file.is_file() else None
    if summary is None:
        blocks.append("No `run.json` in this folder, so no summary: scenario and controller "
                      "are not known.")
    else:
        blocks.append(f"Scenario **{_cell(summary.get('scenario'))}**, controller "
                      f"**{_cell(summary.get('controller'))}**.")
        table = _figures_table(summary, SIMULATE_FIGURES)
        if table:
            blocks.append(table)
    if not csv.is_file():
        blocks.append("No `run.csv` in this folder, so no figure.")
        return blocks
    columns = _read_csv(csv, ("t", "p78_mw", "delta_m_se"))
    title = "run.csv" if summary is None else (
        f"{_cell(summary.get('scenario'))} with {_cell(summary.get('controller'))}")
    _run_figure(columns, run_dir / RUN_FIGURE, title)
    blocks.append(_image(run_dir, run_dir / RUN_FIGURE, "P78, delta m_se and alpha over time"))
    return blocks


# --- studies, viewer, recordings -----------------------------------------------------------
def _siso_section(run_dir: Path) -> list[str]:
    summary_file = run_dir / "siso.json"
    images = [p for p in (run_dir / "siso.png", run_dir / "siso-poles.png") if p.is_file()]
    if not (summary_file.is_file() or images):
        return []
    blocks = ["## SISO study"]
    if summary_file.is_file():
        summary = _read_json(summary_file)
        case = summary.get("case")
        if isinstance(case, dict):
            blocks.append("Case: " + _cell({k: v for k, v in case.items()
                                            if not isinstance(v, dict)}) + ".")
        table = _figures_table(summary, SISO_FIGURES)
        if table:
            blocks.append(table)
    else:
        blocks.append("No `siso.json` in this folder, so no summary.")
    blocks += [_image(run_dir, p, p.stem) for p in images]
    return blocks


ADAPTIVE_FIGURES = "adaptive-*.png"


def _study_section(run_dir: Path, title: str, table_name: str, adaptive: bool) -> list[str]:
    """A study's markdown table and its figures (the adaptive study's, or all the others)."""
    table = run_dir / table_name
    figures = sorted(p for p in (run_dir / "figures").glob("*.png") if p.is_file()
                     and p.match(ADAPTIVE_FIGURES) == adaptive)
    if not (table.is_file() or figures):
        return []
    blocks = [f"## {title}"]
    if table.is_file():
        try:
            blocks.append(table.read_text().strip())
        except (OSError, UnicodeDecodeError) as exc:
            raise ReportError(f"{table}: cannot read it ({exc})") from None
    if figures:
        blocks.append("### Figures")
        blocks += [_image(run_dir, p, p.stem) for p in figures]
    return blocks


def _table2_section(run_dir: Path) -> list[str]:
    return _study_section(run_dir, "Table II study", "table2.md", adaptive=False)


def _adaptive_section(run_dir: Path) -> list[str]:
    """``upfc-hil study adaptive``'s summary and its grid figures."""
    return _study_section(run_dir, "Adaptive study", "adaptive.md", adaptive=True)


def _viewer_section(run_dir: Path) -> list[str]:
    shot = run_dir / "screenshot.png"
    if not shot.is_file():
        return []
    return ["## Viewer", _image(run_dir, shot, "the recordings in the Rerun viewer")]


def _recordings_section(run_dir: Path) -> list[str]:
    files = sorted(p for p in run_dir.glob("*.rrd") if p.is_file())
    if not files:
        return []
    folder = shlex.quote(str(run_dir))
    return ["## Recordings",
            "\n".join(f"- `{p.name}` ({_size(p.stat().st_size)})" for p in files),
            f"Open them together: `upfc-hil view {folder}` (a picture without a display: "
            f"`upfc-hil view {folder} --screenshot {shlex.quote(str(run_dir / 'screenshot.png'))}`"
            ")."]


SECTIONS = (_realtime_section, _simulate_section, _siso_section, _table2_section,
            _adaptive_section, _viewer_section, _recordings_section)


def render_report(run_dir: Path) -> Path:
    """Write ``run_dir/report.md`` (and the figures it needs) and return its path."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise ReportError(f"no run folder {run_dir}")
    if not run_dir.is_dir():
        raise ReportError(f"{run_dir} is not a folder")
    parts = [blocks for section in SECTIONS if (blocks := section(run_dir))]
    if not parts:
        raise ReportError(f"nothing to report in {run_dir}: none of {', '.join(LOOKED_FOR)}")
    contents = ", ".join(blocks[0].removeprefix("## ") for blocks in parts)
    text = "\n\n".join([f"# Run report: {run_dir.resolve().name}",
                        f"Written by `upfc-hil report` from this folder's files. "
                        f"Contents: {contents}.",
                        *(block for blocks in parts for block in blocks)]) + "\n"
    path = run_dir / REPORT_NAME
    try:
        path.write_text(text)
    except OSError as exc:
        raise ReportError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


HELP = "render a run folder to DIR/report.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``report`` subcommand's arguments (``tools.cli`` registers the command)."""
    parser.add_argument("run_dir", type=Path, metavar="DIR",
                        help="run folder: writes DIR/report.md and the figures it links")


def run(args: argparse.Namespace) -> int:
    """Dispatch ``upfc-hil report``: print the path written."""
    print(render_report(args.run_dir))
    return 0

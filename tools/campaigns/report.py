"""A campaign's scorecard (Markdown, for a README) and its self-contained HTML report: the
verdict, the criteria against their limits per mode, heat maps of each criterion over the
operating grid, the failures, per case the P78 and u plots, and the recordings of the
lockstep and real-time cases linked.

The report is one file that opens from the file system: figures are PNG embedded as data
URIs, the style inline, no script, nothing fetched. A figure per (mode, point, disturbance)
shows its impairments' runs over the baseline's.
"""

import base64
import html
import io
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bridge.run_folder import recording_path
from tools.analysis.figures import pyplot
from tools.campaigns.criteria import Judgment, baseline_key, counts, worst
from tools.campaigns.spec import CRITERIA, MODES

if TYPE_CHECKING:
    from tools.campaigns.runner import CampaignResult

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1200px; }
.verdict { padding: 0.8em 1.2em; color: white; font-size: 1.6em; font-weight: bold; }
.pass { background: #2e7d32; } .fail { background: #c62828; }
table { border-collapse: collapse; margin: 0.8em 0; }
td, th { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; font-size: 0.9em; }
th { background: #eee; } td.failed, td.error { background: #ffcdd2; }
td.passed { background: #c8e6c9; } td.skipped { background: #eeeeee; }
img { max-width: 100%; } details { margin: 0.3em 0; } code { background: #f4f4f4; }
"""


def _png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=72)
    pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def format_value(value: float | None, criterion: str) -> str:
    if value is None:
        return "-"
    if not math.isfinite(value):
        return "not settled" if criterion == "settling_s" else str(value)
    if criterion == "damping_ratio":
        return f"{100 * value:.2f} %"
    if criterion == "delay_margin_s":
        return f"{1e3 * value:g} ms"
    return f"{value:.0f}" if criterion == "law_failures" else f"{value:.3g}"


def score_rows(result: "CampaignResult") -> list[dict]:
    """Per criterion and mode: the limit, the worst value and the counts."""
    out = []
    for limit in result.spec.criteria:
        for mode in MODES:
            summary = worst(result.judgments, limit.name, mode)
            if summary is not None:
                out.append({"criterion": limit.name, "mode": mode, **summary})
    return out


def write_scorecard(result: "CampaignResult", path: Path) -> Path:
    """The campaign's scorecard as a Markdown table."""
    c = counts(result.judgments)
    lines = [f"**{result.spec.name}** under `{result.setting}`: "
             f"{'PASS' if result.passed else 'FAIL'} ({c['passed']} passed, {c['failed']} "
             f"failed, {c['error']} errors, {c['skipped']} skipped; {result.wall_s:.0f} s)",
             "", "| criterion | mode | limit | worst | passed | failed | skipped |",
             "|---|---|---|---|---|---|---|"]
    for r in score_rows(result):
        lines.append(f"| {r['criterion']} | {r['mode']} | {r['limit']} | "
                     f"{format_value(r['worst'], r['criterion'])} | {r['passed']} | "
                     f"{r['failed'] + r['error']} | {r['skipped']} |")
    path.write_text("\n".join(lines) + "\n")
    return path


def _heat_maps(result: "CampaignResult") -> list[tuple[str, str]]:
    """(title, figure) per criterion judged per batch case over a grid of at least 2 x 2
    points: one panel per impairment, each cell the worst value over the disturbances."""
    points = result.spec.points
    p78s = sorted({p.p78_mw for p in points})
    ties = sorted({p.tie_km for p in points})
    if len(p78s) < 2 or len(ties) < 2:
        return []
    by_subject = {c.name: c for c in result.spec.cases()}
    out = []
    plt = pyplot()
    impairments = result.spec.modes.get("batch", {}).get("impairments", [])
    for limit in result.spec.criteria:
        if CRITERIA[limit.name].per != "case" or "batch" not in CRITERIA[limit.name].modes:
            continue
        mine = [j for j in result.judgments if j.criterion == limit.name and j.mode == "batch"]
        if not mine:
            continue
        fig, axes = plt.subplots(1, len(impairments), figsize=(3.2 * len(impairments), 3.0),
                                 squeeze=False)
        for ax, impairment in zip(axes[0], impairments, strict=True):
            grid = np.full((len(p78s), len(ties)), np.nan)
            failed = np.zeros(grid.shape, bool)
            for j in mine:
                case = by_subject[j.subject]
                if case.impairment.name != impairment:
                    continue
                i, k = p78s.index(case.point.p78_mw), ties.index(case.point.tie_km)
                failed[i, k] |= j.outcome in ("failed", "error")
                if j.value is not None and math.isfinite(j.value):
                    scale = 100.0 if limit.name == "damping_ratio" else 1.0
                    v = scale * j.value
                    low = limit.bound == "min"
                    grid[i, k] = v if np.isnan(grid[i, k]) else (min(grid[i, k], v) if low
                                                                 else max(grid[i, k], v))
            image = ax.imshow(grid, origin="lower", cmap="viridis", aspect="auto")
            for i in range(len(p78s)):
                for k in range(len(ties)):
                    text = "-" if np.isnan(grid[i, k]) else f"{grid[i, k]:.2g}"
                    ax.text(k, i, text + (" x" if failed[i, k] else ""), ha="center",
                            va="center", fontsize=7, color="red" if failed[i, k] else "w")
            ax.set_xticks(range(len(ties)), [f"{t:g}" for t in ties], fontsize=7)
            ax.set_yticks(range(len(p78s)), [f"{p:g}" for p in p78s], fontsize=7)
            ax.set_xlabel("tie (km)", fontsize=8)
            ax.set_ylabel("P78 (MW)", fontsize=8)
            ax.set_title(impairment, fontsize=9)
            fig.colorbar(image, ax=ax, shrink=0.8)
        unit = "%" if limit.name == "damping_ratio" else CRITERIA[limit.name].unit
        fig.suptitle(f"{limit.name} ({unit or 'ratio'}), worst over the disturbances; "
                     f"x: fails {limit.text()}", fontsize=9)
        fig.tight_layout()
        out.append((limit.name, _png(fig)))
    return out


def _case_figure(title: str, runs: list[tuple[str, dict]], baseline: dict | None) -> str:
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 4.0), sharex=True)
    if baseline is not None and baseline.get("signals"):
        s = baseline["signals"]
        top.plot(s["t"], s["p78_mw"], color="0.6", ls="--", lw=1, label="baseline")
    for name, row in runs:
        s = row.get("signals")
        if s:
            top.plot(s["t"], s["p78_mw"], lw=1, label=name)
            bottom.plot(s["t"], s["u"], lw=1, label=name)
    top.set_ylabel("P78 (MW)")
    bottom.set_ylabel("u (pu)")
    bottom.set_xlabel("t (s)")
    top.set_title(title, fontsize=9)
    if top.get_legend_handles_labels()[0]:  # a group of skipped cases has nothing drawn
        top.legend(fontsize=7, ncol=3)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _cell(j: Judgment) -> str:
    return (f'<td class="{j.outcome}" title="{html.escape(j.message)}">'
            f"{html.escape(format_value(j.value, j.criterion))}</td>")


def write_report(result: "CampaignResult", path: Path, baselines: dict) -> Path:
    """``path``: the self-contained HTML report."""
    esc = html.escape
    spec = result.spec
    c = counts(result.judgments)
    passed = result.passed
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{esc(spec.name)}: {esc(result.setting)}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<div class='verdict {'pass' if passed else 'fail'}' id='verdict'>"
             f"{'PASS' if passed else 'FAIL'}: {esc(spec.name)} under {esc(result.setting)}"
             f"</div>",
             f"<p>{c['passed']} criteria passed, {c['failed']} failed, {c['error']} errors, "
             f"{c['skipped']} not applicable; {len(spec.cases())} cases, baseline "
             f"<code>{esc(spec.baseline)}</code>, {result.wall_s:.0f} s "
             f"({result.ran} runs now{', interrupted' if result.interrupted else ''}).</p>"]
    if result.floor is not None:
        parts.append(f"<p>Real-time cases judged against this machine's platform floor "
                     f"({esc(str(result.floor.get('seconds', '?')))} s measured).</p>")
    parts.append("<h2>Criteria</h2><table><tr><th>criterion</th><th>mode</th><th>limit</th>"
                 "<th>worst</th><th>passed</th><th>failed</th><th>skipped</th></tr>")
    for r in score_rows(result):
        bad = r["failed"] + r["error"]
        parts.append(f"<tr><td>{esc(r['criterion'])}</td><td>{r['mode']}</td>"
                     f"<td>{esc(r['limit'])}</td><td class='{'failed' if bad else 'passed'}'>"
                     f"{esc(format_value(r['worst'], r['criterion']))}</td><td>{r['passed']}</td>"
                     f"<td>{bad}</td><td>{r['skipped']}</td></tr>")
    parts.append("</table><p>" + "; ".join(
        f"<b>{esc(limit.name)}</b>: {esc(CRITERIA[limit.name].description)}"
        for limit in spec.criteria) + ".</p>")
    maps = _heat_maps(result)
    if maps:
        parts.append("<h2>Over the operating grid (batch)</h2>")
        parts += [f"<img alt='{esc(name)} heat map' src='{src}'>" for name, src in maps]
    bad = [j for j in result.judgments if j.outcome in ("failed", "error")]
    parts.append(f"<h2>Failures ({len(bad)})</h2>")
    if bad:
        parts.append("<table><tr><th>case</th><th>criterion</th><th>value</th><th>limit</th>"
                     "<th>why</th></tr>")
        parts += [f"<tr><td>{esc(j.subject)}</td><td>{esc(j.criterion)}</td>{_cell(j)}"
                  f"<td>{esc(j.limit)}</td><td>{esc(j.message)}</td></tr>" for j in bad]
        parts.append("</table>")
    parts.append("<h2>Cases</h2>")
    parts += _cases(result, baselines, path.parent)
    parts.append("</body></html>")
    path.write_text("\n".join(parts))
    return path


def _cases(result: "CampaignResult", baselines: dict, folder: Path) -> list[str]:
    """Per (mode, point, disturbance): the judgments of its cases and their figure."""
    esc = html.escape
    groups: dict[str, list] = {}
    for case in result.spec.cases():
        groups.setdefault(case.group, []).append(case)
    by_case: dict[str, dict[str, Judgment]] = {}
    for j in result.judgments:
        by_case.setdefault(j.subject, {})[j.criterion] = j
    names = [limit.name for limit in result.spec.criteria]
    parts = []
    for group, cases in groups.items():
        judged = [j for case in cases for j in by_case.get(case.name, {}).values()]
        judged += list(by_case.get(group, {}).values())
        bad = sum(j.outcome in ("failed", "error") for j in judged)
        parts.append(f"<details{' open' if bad and len(groups) <= 20 else ''}><summary>"
                     f"{esc(group)}: {'all passed' if not bad else f'{bad} failed'}"
                     f"</summary><table><tr><th>impairment</th>"
                     + "".join(f"<th>{esc(n)}</th>" for n in names) + "<th>run</th></tr>")
        runs = []
        for case in cases:
            row = result.rows.get(result.keys[case.name])
            mine = by_case.get(case.name, {})
            cells = "".join(_cell(mine[n]) if n in mine else
                            (_cell(by_case[group][n]) if n in by_case.get(group, {})
                             else "<td></td>") for n in names)
            parts.append(f"<tr><td>{esc(case.impairment.name)}</td>{cells}"
                         f"<td>{_run_link(row, folder)}</td></tr>")
            if row is not None:
                runs.append((case.impairment.name, row))
        parts.append("</table>")
        parts.append(f"<img alt='{esc(group)} P78 and u' src='"
                     f"{_case_figure(group, runs, baselines.get(baseline_key(cases[0])))}'>")
        parts.append("</details>")
    return parts


def _run_link(row: dict | None, folder: Path) -> str:
    """The recordings of a lockstep or real-time case, linked relative to the report."""
    if row is None:
        return "not run"
    if not row.get("folder"):
        return html.escape(row["status"] if row["status"] != "ok" else "batch")
    run = Path(row["folder"])
    links = []
    for role in ("emulator", "controller"):
        rrd = recording_path(run, role)
        if rrd.exists():
            rel = os.path.relpath(rrd, folder)
            links.append(f"<a href='{html.escape(rel)}'>{role}.rrd</a>")
    text = " ".join(links) or "no recording"
    return f"{text} <code>rerun {html.escape(os.path.relpath(run, folder))}/*.rrd</code>"

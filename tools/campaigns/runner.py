"""``upfc-hil campaign``: run a campaign's cases under one law, judge its criteria, write its
reports.

Batch cases (and the baseline's batch runs the P78 RMS ratio needs) run on the study engine
(Dask); lockstep and real-time cases one at a time as the two processes of ``upfc-hil run``,
each in its own folder under ``runs/`` (its recordings, stats and verdict), the real-time
ones judged against the platform floor the campaign measures right before them. Finished
rows are appended to ``journal.jsonl`` as they arrive; a second call with the same campaign
and law runs only the cases not done (a row of this version, whatever its status), so a
campaign resumes like a sweep. The reports are written from the journal at the end, after
Ctrl-C (or SIGTERM) too: ``results.json``, ``junit.xml``, ``report.html``, ``scorecard.md``.
"""

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from bridge.floor import FLOOR_MEASURED_BY_KEY
from bridge.settings import law_setting, parse_setting
from controller.laws import LawError, make_law
from tools.campaigns.cases import controller_process, run_case
from tools.campaigns.criteria import (
    Judgment,
    baseline_key,
    counts,
    judge,
    verdict,
    with_ratios,
)
from tools.campaigns.spec import CampaignSpec, Case, Impairment
from tools.studies.engine import EMBEDDED, Engine, EngineSpec, package_version

JOURNAL = "journal.jsonl"


def campaign_setting(law: str) -> str:
    """The setting a campaign's ``--law`` names: a setting (pi, pi+pod, pi+st, ...) or a
    plug-in law (``controller.laws``), which is then pi's add-on."""
    try:
        return parse_setting(law, warm=False).name
    except ValueError:
        pass
    try:
        make_law(law)
    except LawError as exc:
        raise ValueError(f"--law {law}: neither a setting nor a law ({exc})") from None
    return law_setting(law)


@dataclass
class CampaignResult:
    spec: CampaignSpec
    setting: str
    law_params: dict
    rows: dict[str, dict]
    """Every finished row by key: the law's and the baseline's."""
    keys: dict[str, str]
    """Each case's name: its row's key."""
    judgments: list[Judgment]
    ran: int
    interrupted: bool
    wall_s: float
    floor: dict | None
    paths: dict[str, Path]

    @property
    def passed(self) -> bool:
        return not self.interrupted and verdict(self.judgments)


def baseline_case(case: Case) -> Case:
    """The baseline's run of a case: batch, on the clean link (pi alone sees no link)."""
    return replace(case, mode="batch", impairment=Impairment("clean"))


def _read_journal(out: Path, version: str) -> dict[str, dict]:
    rows: dict[str, dict] = {}
    path = out / JOURNAL
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line a crash cut short
            if isinstance(row, dict) and row.get("version") == version and "key" in row:
                rows[row["key"]] = row
    return rows


def _end_torn_line(path: Path) -> None:
    if path.exists() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
        with path.open("ab") as f:
            f.write(b"\n")


def run_campaign(spec: CampaignSpec, law: str, out: Path, law_params: dict | None = None,
                 engine: EngineSpec = EMBEDDED, say: Callable[[str], None] = print
                 ) -> CampaignResult:
    """Run what is not done of ``spec`` under ``law`` into ``out``, judge it, write the
    reports. Ctrl-C stops it and still writes them (``interrupted``)."""
    from tools.campaigns.junit import write_junit
    from tools.campaigns.report import write_report, write_scorecard

    started = time.perf_counter()
    setting = campaign_setting(law)
    params = dict(law_params or {})
    version = package_version()
    out.mkdir(parents=True, exist_ok=True)
    cases = spec.cases()
    tasks: dict[str, dict[str, Any]] = {}
    keys: dict[str, str] = {}
    base_keys: dict[tuple[str, str], str] = {}
    for case in cases:
        key = case.key(setting, params, version)
        keys[case.name] = key
        tasks[key] = {"case": case, "setting": setting, "law_params": params, "key": key,
                      "folder": str(out / "runs" / f"{case.name}-{key}")}
        base = baseline_case(case)
        base_params: dict = {}
        base_key = base.key(spec.baseline, base_params, version)
        base_keys[baseline_key(case)] = base_key
        tasks.setdefault(base_key, {"case": base, "setting": spec.baseline,
                                    "law_params": base_params, "key": base_key})
    rows = _read_journal(out, version)
    todo = [t for k, t in tasks.items() if k not in rows]
    batch = [t for t in todo if t["case"].mode == "batch"]
    paced = [t for t in todo if t["case"].mode != "batch"]
    ran, interrupted, floor = 0, False, None
    journal_path = out / JOURNAL
    _end_torn_line(journal_path)
    with journal_path.open("a") as journal:
        def keep(row: dict) -> None:
            nonlocal ran
            journal.write(json.dumps(row) + "\n")
            journal.flush()
            rows[row["key"]] = row
            ran += 1

        try:
            if batch:
                with Engine(engine) as running:
                    running.map(run_case, batch, f"{len(batch)} batch cases",
                                on_result=lambda k, row: keep(
                                    row if isinstance(row, dict) else _lost(batch[k], row,
                                                                            version)),
                                errors="return")
            if any(t["case"].mode == "realtime" and controller_process(setting)
                   for t in paced):
                floor = measure_floor(spec.modes["realtime"]["floor_s"], say)
            for k, task in enumerate(paced, 1):
                case = task["case"]
                say(f"campaign: {case.mode} case {k} of {len(paced)}: {case.name}")
                keep(run_case({**task, "floor": floor}))
        except KeyboardInterrupt:
            interrupted = True
    law_rows = {keys[c.name]: rows[keys[c.name]] for c in cases if keys[c.name] in rows}
    baselines = {bk: rows[k] for bk, k in base_keys.items() if k in rows}
    with_ratios(law_rows, baselines)
    judgments = judge(spec, law_rows, keys, baselines)
    result = CampaignResult(spec, setting, params, rows, keys, judgments, ran,
                            interrupted, time.perf_counter() - started, floor, {})
    result.paths["results"] = _write_results(result, out)
    result.paths["junit"] = write_junit(result, out / "junit.xml")
    result.paths["scorecard"] = write_scorecard(result, out / "scorecard.md")
    result.paths["report"] = write_report(result, out / "report.html", baselines)
    return result


def _lost(task: dict, exc: BaseException, version: str) -> dict:
    """The row of a case whose worker died (run again next time: not journalled as done)."""
    case: Case = task["case"]
    return {"key": f"lost-{task['key']}", "case": case.name, "status": "error",
            "reason": f"its worker died: {type(exc).__name__}: {exc}", "version": version}


def measure_floor(seconds: float, say: Callable[[str], None]) -> dict | None:
    """The platform floor measured now, for ``seconds``, right before the real-time cases
    that are judged against it (None, said, when it cannot be measured: ``run_pair`` then
    judges by the floor this machine recorded, or not at all)."""
    import subprocess

    from tools.bench.floor import platform_floor

    say(f"campaign: measuring the platform floor for {seconds:g} s before the real-time cases")
    try:
        floor = platform_floor(seconds)
    except (OSError, ValueError, subprocess.SubprocessError) as exc:
        say(f"campaign: the floor could not be measured ({exc}): the real-time cases are "
            f"judged against this machine's recorded floor, if it has one")
        return None
    return {**floor, FLOOR_MEASURED_BY_KEY: "this campaign measured before its real-time cases"}


def _write_results(result: CampaignResult, out: Path) -> Path:
    path = out / "results.json"
    keep = {k: {n: v for n, v in r.items() if n != "signals"} for k, r in result.rows.items()}
    path.write_text(json.dumps({
        "campaign": result.spec.name, "law": result.setting, "law_params": result.law_params,
        "baseline": result.spec.baseline, "passed": result.passed,
        "interrupted": result.interrupted, "wall_s": result.wall_s, "ran": result.ran,
        "version": package_version(), "floor": result.floor,
        "counts": counts(result.judgments),
        "judgments": [asdict(j) for j in result.judgments],
        "cases": {name: keep.get(key) for name, key in result.keys.items()},
        "spec": result.spec.source}, indent=1, default=str) + "\n")
    return path

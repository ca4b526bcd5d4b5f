"""The pytest entry point: one campaign case run from a test, its figures by name.

    def test_my_law_damps_fault_a(upfc_case):          # the fixture: tools.campaigns.plugin
        result = upfc_case("my_law.py:make", law_params={"k": 2.0}, disturbance="A")
        assert result.damping_ratio > 0.05
        assert result.rms_ratio < 0.8
        result.figure("my-law-A.png")

``run_case`` runs the case as a campaign does (``tools.campaigns.cases``: batch by default,
lockstep or real time as the two processes) and the baseline's batch run beside it for the
P78 RMS ratio; a case that cannot run raises ``CaseError`` with its reason.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tools.analysis.figures import pyplot
from tools.campaigns.cases import run_case as run_task
from tools.campaigns.runner import baseline_case, campaign_setting
from tools.campaigns.spec import (
    IMPAIRMENT_FIELDS,
    MODES,
    CampaignError,
    Case,
    parse_campaign,
)
from tools.studies.engine import package_version


class CaseError(RuntimeError):
    """The case could not be run or judged (its reason)."""


@dataclass
class CaseResult:
    """A case's figures (as the campaign criteria name them) and signals."""

    status: str
    reason: str
    damping_ratio: float | None
    freq_hz: float | None
    p78_rms_mw: float | None
    rms_ratio: float | None
    settling_s: float | None
    saturated_share: float | None
    control_effort: float | None
    law_failures: int | None
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    """t (s), p78_mw, u at 50 Hz; and the baseline's P78 as baseline_p78_mw."""
    timing: dict | None = None
    """A real-time case's verdict figures: misses and overruns per minute, the floor's."""
    folder: Path | None = None
    """A lockstep or real-time case's run folder (recordings, stats)."""

    def figure(self, path: Path | str) -> Path:
        """P78 (over the baseline's) and u against time, as a PNG at ``path``."""
        plt = pyplot()
        s = self.signals
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 4.0), sharex=True)
        top.plot(s["t"], s["baseline_p78_mw"], color="0.6", ls="--", label="baseline")
        top.plot(s["t"], s["p78_mw"], label="law")
        bottom.plot(s["t"], s["u"])
        top.set_ylabel("P78 (MW)")
        bottom.set_ylabel("u (pu)")
        bottom.set_xlabel("t (s)")
        top.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=80)
        plt.close(fig)
        return Path(path)


def run_case(law: str, *, point: str = "II", disturbance: str = "A",
             impairment: dict[str, Any] | None = None, mode: str = "batch",
             duration_s: float = 20.0, law_params: dict | None = None,
             baseline: str = "pi", out: Path | None = None) -> CaseResult:
    """One case under ``law`` (a setting or a law, as ``upfc-hil campaign --law``): at
    Table I's condition ``point``, disturbance ``disturbance``, with ``impairment``'s fields
    (delay_ms, loss, ...: a campaign's), in ``mode``. ``out``: where a lockstep or
    real-time case leaves its run folder (required for those)."""
    if mode not in MODES:
        raise CaseError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    unknown = set(impairment or {}) - set(IMPAIRMENT_FIELDS)
    if unknown:
        raise CaseError(f"unknown impairment fields {sorted(unknown)}; fields: "
                        f"{', '.join(IMPAIRMENT_FIELDS)}")
    try:
        spec = parse_campaign({"baseline": baseline, "duration_s": duration_s,
                               "cases": {"conditions": [point], "disturbances": [disturbance]},
                               "impairments": {"case": dict(impairment or {})},
                               "modes": {mode: {}}, "criteria": {"damping_ratio": {"min": 0}}})
    except CampaignError as exc:
        raise CaseError(str(exc)) from None
    if mode != "batch" and out is None:
        raise CaseError(f"a {mode} case needs out=FOLDER for its run folder")
    (case,) = spec.cases()
    setting = campaign_setting(law)
    row = _row(case, setting, law_params or {}, out)
    base = _row(baseline_case(case), spec.baseline, {}, None)
    if row["status"] in ("error", "skipped"):
        raise CaseError(f"{case.name}: {row['status']}: {row['reason']}")
    ratio = (row["p78_rms_mw"] / base["p78_rms_mw"]
             if row.get("p78_rms_mw") is not None and base.get("p78_rms_mw") else None)
    signals = {k: np.asarray(v) for k, v in (row.get("signals") or {}).items()}
    if base.get("signals"):
        n = min(len(signals.get("t", [])), len(base["signals"]["p78_mw"]))
        signals = {k: v[:n] for k, v in signals.items()}
        signals["baseline_p78_mw"] = np.asarray(base["signals"]["p78_mw"][:n])
    return CaseResult(row["status"], row["reason"], row.get("damping_ratio"),
                      row.get("freq_hz"), row.get("p78_rms_mw"), ratio, row.get("settling_s"),
                      row.get("saturated_share"), row.get("control_effort"),
                      row.get("law_failures"), signals, row.get("timing"),
                      Path(row["folder"]) if row.get("folder") else None)


def _row(case: Case, setting: str, params: dict, out: Path | None) -> dict:
    key = case.key(setting, params, package_version())
    floor = None
    if case.mode == "realtime":
        from tools.campaigns.runner import measure_floor
        from tools.campaigns.spec import FLOOR_S

        floor = measure_floor(FLOOR_S, print)
    return run_task({"case": case, "setting": setting, "law_params": params, "key": key,
                     "folder": None if out is None else str(out / f"{case.name}-{key}"),
                     "floor": floor})

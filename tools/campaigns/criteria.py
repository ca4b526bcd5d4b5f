"""The criteria judged on a campaign's rows: one judgment per (case, criterion), or per
(mode, point, disturbance) for the delay margin; what the JUnit file and the report show.

A judgment passes, fails (the value beyond its limit, or no value where the run lost
synchronism or no mode could be read), is an error (the case could not run) or is skipped
(not applicable: a point without a power flow, a case where the baseline itself lost
synchronism, a setting without a controller process in lockstep or real time).
"""

import math
from dataclasses import dataclass
from typing import Any

from tools.campaigns.spec import CRITERIA, FLOOR, CampaignSpec, Case, Limit
from tools.studies.runs import ORDER_MARGIN

OUTCOMES = ("passed", "failed", "error", "skipped")


@dataclass(frozen=True)
class Judgment:
    subject: str
    """The case's name (mode.point.disturbance.impairment), or the group's for the margin."""
    mode: str
    criterion: str
    limit: str
    value: float | None
    outcome: str
    message: str
    wall_s: float = 0.0

    @property
    def passed(self) -> bool:
        return self.outcome in ("passed", "skipped")


def baseline_key(case: Case) -> tuple[str, str]:
    """A baseline's runs are batch and clean: pi without an add-on sees no link."""
    return case.point.name, case.disturbance


def with_ratios(rows: dict[str, dict], baselines: dict[tuple[str, str], dict]) -> None:
    """Each row's rms_ratio: its P78 RMS over its baseline's (None without one)."""
    for row in rows.values():
        base = baselines.get((row["point"], row["disturbance"]))
        ref = None if base is None or base["status"] != "ok" else base["p78_rms_mw"]
        row["rms_ratio"] = (row["p78_rms_mw"] / ref
                            if row.get("p78_rms_mw") is not None and ref else None)


def _beyond(limit: Limit, value: float, floor_allowed: float | None) -> bool:
    bound = floor_allowed if limit.value == FLOOR else float(limit.value)
    assert bound is not None
    return value < bound if limit.bound == "min" else value > bound


def _deadline_value(row: dict) -> tuple[float | None, float | None, str]:
    """The larger of the controller's miss rate and the emulator's overrun rate, the rate
    the floor allows, and why none where timing was not judged."""
    timing = row.get("timing") or {}
    if not timing.get("judged"):
        return None, None, f"timing not judged: {timing.get('note') or 'no verdict'}"
    figures = timing.get("figures", {})
    rates = [(figures.get(role, {}).get(key), figures.get(role, {}).get("allowed_per_minute"))
             for role, key in (("controller", "deadline_misses_per_minute"),
                               ("emulator", "overruns_per_minute"))]
    rates = [(r, a) for r, a in rates if r is not None]
    if not rates:
        return None, None, "no deadline figures in the verdict"
    rate, allowed = max(rates, key=lambda ra: ra[0] - (ra[1] or 0.0))
    return rate, allowed, ""


def judge_case(limit: Limit, case: Case, row: dict | None, baseline: dict | None
               ) -> Judgment:
    """``limit`` on one case's row."""
    def judgment(outcome: str, message: str, value: float | None = None) -> Judgment:
        return Judgment(case.name, case.mode, limit.name, limit.text(), value, outcome,
                        message, 0.0 if row is None else row.get("wall_s", 0.0))

    if row is None:
        return judgment("error", "no result: the campaign was interrupted, or the case's "
                                 "worker died (run the campaign again to resume)")
    if row["status"] in ("skipped", "error"):
        return judgment(row["status"], row["reason"])
    if baseline is not None and baseline["status"] == "lost":
        return judgment("skipped", f"the baseline lost synchronism here: {baseline['reason']}")
    if baseline is not None and baseline["status"] == "skipped":
        return judgment("skipped", baseline["reason"])
    allowed = None
    if limit.name == "deadline_misses":
        value, allowed, why = _deadline_value(row)
        if value is None:
            return judgment("skipped", why)
    elif row["status"] == "lost" and limit.name != "law_failures":
        return judgment("failed", row["reason"])
    else:
        value = row.get(limit.name)
        if value is None:
            return judgment("failed", row.get("note") or f"no {limit.name}")
    shown = f"{value:.4g}" + (f" (the floor allows {allowed:.4g})" if allowed is not None
                              else "")
    if _beyond(limit, float(value), allowed):
        return judgment("failed", f"{limit.name} = {shown}, beyond {limit.text()}",
                        float(value))
    return judgment("passed", f"{limit.name} = {shown}", float(value))


def delay_margin(rows: list[tuple[Case, dict]], baseline: dict | None) -> tuple[float | None,
                                                                                  str]:
    """The largest control delay up to which the law damps better than the baseline (by
    more than ``ORDER_MARGIN``) at every pure delay tried; None: not even at the first."""
    if baseline is None or baseline["status"] != "ok" or baseline["damping_ratio"] is None:
        return None, "no baseline damping"
    margin = None
    tried = sorted(rows, key=lambda cr: cr[0].impairment.delay_s)
    for case, row in tried:
        zeta = row.get("damping_ratio") if row["status"] == "ok" else None
        if zeta is None or zeta - baseline["damping_ratio"] <= ORDER_MARGIN:
            break
        margin = case.impairment.delay_s
    delays = ", ".join(f"{1e3 * c.impairment.delay_s:g}" for c, _ in tried)
    return margin, f"delays tried {delays} ms"


def judge(spec: CampaignSpec, rows: dict[str, dict], keys: dict[str, str],
          baselines: dict[tuple[str, str], dict]) -> list[Judgment]:
    """Every judgment of the campaign, in the cases' order; ``keys`` maps a case's name to
    its row's key."""
    out: list[Judgment] = []
    groups: dict[str, list[tuple[Case, dict]]] = {}
    for case in spec.cases():
        row = rows.get(keys[case.name])
        baseline = baselines.get(baseline_key(case))
        for limit in spec.criteria:
            meaning = CRITERIA[limit.name]
            if case.mode in meaning.modes and meaning.per == "case":
                out.append(judge_case(limit, case, row, baseline))
        if case.impairment.pure_delay and row is not None:
            groups.setdefault(case.group, []).append((case, row))
    for limit in (c for c in spec.criteria if CRITERIA[c.name].per == "group"):
        for group, members in groups.items():
            if len(members) < 2:  # one delay tried (the clean link): no margin to read
                continue
            out.append(_judge_group(limit, group, members,
                                    baselines.get(baseline_key(members[0][0]))))
    return out


def _judge_group(limit: Limit, group: str, members: list[tuple[Case, dict]],
                 baseline: dict | None) -> Judgment:
    """The delay margin of one (mode, point, disturbance) against ``limit``."""
    def judgment(outcome: str, message: str, value: float | None = None) -> Judgment:
        return Judgment(group, members[0][0].mode, limit.name, limit.text(), value, outcome,
                        message, sum(r.get("wall_s", 0.0) for _, r in members))

    statuses = {r["status"] for _, r in members}
    if statuses <= {"skipped"} or (baseline or {}).get("status") in ("lost", "skipped"):
        return judgment("skipped", "not applicable here (see the cases)")
    if "error" in statuses:
        return judgment("error", "a case of the group could not run")
    margin, tried = delay_margin(members, baseline)
    if margin is None:
        return judgment("failed", f"damps no better than the baseline even without added "
                                  f"delay ({tried})")
    failed = _beyond(limit, margin, None)
    return judgment("failed" if failed else "passed",
                    f"delay margin {1e3 * margin:g} ms ({tried})"
                    + (f", beyond {limit.text()}" if failed else ""), margin)


def counts(judgments: list[Judgment]) -> dict[str, int]:
    return {outcome: sum(j.outcome == outcome for j in judgments) for outcome in OUTCOMES}


def verdict(judgments: list[Judgment]) -> bool:
    """The campaign passes when every criterion passes (skipped ones are not applicable)."""
    return bool(judgments) and all(j.passed for j in judgments)


def worst(judgments: list[Judgment], criterion: str, mode: str) -> dict[str, Any] | None:
    """The worst value of ``criterion`` in ``mode`` against its limit (None: no values)."""
    mine = [j for j in judgments if j.criterion == criterion and j.mode == mode]
    values = [j.value for j in mine if j.value is not None and math.isfinite(j.value)]
    if not mine:
        return None
    limit = mine[0].limit
    low = ">=" in limit
    return {"limit": limit, "worst": (min(values) if low else max(values)) if values else None,
            **counts(mine)}

"""A campaign's judgments as JUnit XML: one test suite per mode, one test case per (case,
criterion), so that CI systems and test dashboards show a controller's campaign as tests.

The layout is the one Jenkins, GitLab and the junitparser library read (the de facto
schema of Ant's JUnit report): ``<testsuites>`` of ``<testsuite>`` with the counts, each
``<testcase classname=... name=... time=...>`` holding ``<failure>``, ``<error>`` or
``<skipped>`` when it did not pass, and ``<system-out>`` with the measured value.
"""

import socket
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

from tools.campaigns.criteria import Judgment, counts
from tools.campaigns.spec import MODES

if TYPE_CHECKING:
    from tools.campaigns.runner import CampaignResult

_ELEMENT = {"failed": "failure", "error": "error", "skipped": "skipped"}


def _suite_attributes(judgments: list[Judgment], name: str) -> dict[str, str]:
    c = counts(judgments)
    return {"name": name, "tests": str(len(judgments)), "failures": str(c["failed"]),
            "errors": str(c["error"]), "skipped": str(c["skipped"]),
            "time": f"{sum(j.wall_s for j in judgments):.3f}"}


def write_junit(result: "CampaignResult", path: Path) -> Path:
    """``path``: the campaign's JUnit XML."""
    campaign = result.spec.name
    root = ET.Element("testsuites", _suite_attributes(result.judgments, campaign))
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    for mode in MODES:
        mine = [j for j in result.judgments if j.mode == mode]
        if not mine:
            continue
        suite = ET.SubElement(root, "testsuite", {
            **_suite_attributes(mine, f"{campaign}.{mode}"), "timestamp": stamp,
            "hostname": socket.gethostname()})
        properties = ET.SubElement(suite, "properties")
        for name, value in (("law", result.setting), ("baseline", result.spec.baseline),
                            ("law_params", str(result.law_params)),
                            ("interrupted", str(result.interrupted).lower())):
            ET.SubElement(properties, "property", {"name": name, "value": value})
        for j in mine:
            case = ET.SubElement(suite, "testcase", {
                "classname": f"{campaign}.{j.subject}", "name": j.criterion,
                "time": f"{j.wall_s:.3f}"})
            element = _ELEMENT.get(j.outcome)
            if element is not None:
                ET.SubElement(case, element, {"message": j.message, "type": j.criterion}
                              ).text = f"{j.subject}: {j.message} ({j.limit})"
            ET.SubElement(case, "system-out").text = (
                f"{j.criterion} = {j.value} ({j.limit}): {j.message}")
    ET.indent(root)
    path.write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n")
    return path

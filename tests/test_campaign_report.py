"""The campaign's HTML report opened in a real browser: Debian's chromium (a system package
``make test`` installs), driven headless by Playwright. It renders without console errors
or failed requests, from the file system alone, and its screenshot shows the verdict."""

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tools.campaigns.runner import run_campaign
from tools.campaigns.spec import parse_campaign
from tools.studies.engine import EngineSpec

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium (Debian package "
                                "chromium; make test installs it as root)")
PASS_GREEN = (0x2E, 0x7D, 0x32)
FAIL_RED = (0xC6, 0x28, 0x28)


def _open(report: Path, screenshot: Path) -> tuple[list[str], list[str], dict]:
    """(console errors and page errors, failed requests, what the page shows)."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    failed: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                    args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: failed.append(r.url))
            page.goto(report.as_uri(), wait_until="load")
            shown = {"verdict": page.inner_text("#verdict"),
                     "images": page.eval_on_selector_all(
                         "img", "els => els.map(e => [e.complete, e.naturalWidth])"),
                     "title": page.title()}
            page.screenshot(path=str(screenshot), full_page=False)
        finally:
            browser.close()
    return errors, failed, shown


def test_the_report_renders_in_chromium_without_errors(tmp_path):
    spec = parse_campaign({
        "name": "browser", "duration_s": 10.0,
        "cases": {"grid": {"p78_mw": [300, 400], "tie_km": [250, 300]},
                  "disturbances": ["A"]},
        "impairments": {"clean": {}, "delay-50ms": {"delay_ms": 50}},
        "modes": {"batch": {}},
        "criteria": {"damping_ratio": {"min": 0.08}, "rms_ratio": {"max": 1.0}}})
    result = run_campaign(spec, "pi+st", tmp_path, engine=EngineSpec(workers=2,
                                                                     progress=False),
                          say=lambda _: None)
    assert not result.passed  # 8 % is more than pi+st gives at every point
    errors, failed, shown = _open(result.paths["report"], tmp_path / "shot.png")
    assert errors == [] and failed == []
    assert shown["verdict"].startswith("FAIL: browser under pi+st")
    # two heat maps and one figure per (point, disturbance), every one decoded
    assert len(shown["images"]) == 2 + 4
    assert all(complete and width > 100 for complete, width in shown["images"])
    shot = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB"))
    assert shot.shape[:2] == (900, 1280)
    banner = shot[30, 40]  # inside the verdict's bar
    assert tuple(banner) == FAIL_RED
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 50  # text, tables, figures drawn

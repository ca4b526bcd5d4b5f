"""The adaptive study: its definitions (RMS ratio, growing oscillation, pairing) and a small
run end to end."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from tools.studies.adaptive import (
    AdaptiveStudy,
    assess,
    case_table,
    growing,
    run_study,
    window_rms,
)
from tools.studies.engine import EngineSpec


def testwindow_rms_takes_the_mean_of_the_last_five_seconds_as_the_level():
    t = np.arange(0.0, 30.0, 1e-3)
    x = 300.0 + np.where(t < 10.0, 0.0, 10.0 * np.sin(2 * np.pi * 0.4 * t))  # 2 cycles in 5 s
    # a pure sine of amplitude 10 around its own level: RMS 10 / sqrt(2)
    assert window_rms(t, x, 10.0, 20.0) == pytest.approx(10.0 / math.sqrt(2.0), rel=1e-3)
    assert window_rms(t, x + 50.0, 10.0, 20.0) == pytest.approx(window_rms(t, x, 10.0, 20.0))


def test_growing_oscillation_by_its_definition():
    t = np.arange(0.0, 100.0, 0.01)
    steady = 300.0 + 5.0 * np.sin(2 * np.pi * 0.45 * t)
    assert not growing(t, steady, 30.0)
    rising = 300.0 + 5.0 * np.exp(0.02 * (t - 30.0)) * np.sin(2 * np.pi * 0.45 * t)
    assert growing(t, rising, 30.0)  # 1.49x over 20 s
    slow = 300.0 + 5.0 * np.exp(0.005 * (t - 30.0)) * np.sin(2 * np.pi * 0.45 * t)
    assert not growing(t, slow, 30.0)  # 1.11x: within the 1.2 allowance


def _row(setting, seed, rms, synchronous=True, std=3.0, dist="A", q=1.0):
    return {"p78_mw": 300.0, "tie_km": 250.0, "disturbance": dist, "quiet_s": q,
            "seed": seed, "setting": setting, "synchronous": synchronous,
            "rms_mw": rms if synchronous else None, "damping_ratio": 0.12, "saturated": 0.0,
            "quiet_std_mw": std, "growing": False}


def test_cases_pair_each_setting_with_pi_on_the_same_seed():
    study = AdaptiveStudy(seeds=(1, 2, 3), settings=("pi", "pi+st", "pi+st-fixed", "oracle"))
    rows = []
    for seed, (pi, st, fixed) in enumerate(((10.0, 8.0, 9.5), (20.0, 15.0, 19.0),
                                            (10.0, 9.0, 10.0)), start=1):
        rows += [_row("pi", seed, pi), _row("pi+st", seed, st, std=3.4),
                 _row("pi+st-fixed", seed, fixed), _row("oracle", seed, st)]
    (case,) = case_table(rows, study)
    assert case["counts"]
    assert case["pi+st"]["rms_ratio"] == pytest.approx(0.8)  # median of 0.8, 0.75, 0.9
    assert case["pi+st"]["excitation_cost_mw"] == pytest.approx(0.4)
    summary = assess(rows, study)
    assert summary["targets"]["median_rms_ratio_at_most_0.85"]
    assert summary["targets"]["fixed_weak_cases"] == 1
    assert summary["targets"]["fixed_weak_cases_beaten"] == 1
    # a setting that loses synchronism where pi keeps it: an infinite ratio for that seed
    lost = [r for r in rows if not (r["setting"] == "pi+st" and r["seed"] > 1)]
    lost += [_row("pi+st", 2, None, synchronous=False), _row("pi+st", 3, None, False)]
    case = case_table(lost, study)[0]["pi+st"]
    assert math.isinf(case["rms_ratio"]) and not case["synchronous"]
    # a case where pi itself lost synchronism does not count
    pi_lost = [_row("pi", 1, None, synchronous=False), *rows[1:]]
    assert not case_table(pi_lost, study)[0]["counts"]


def test_a_small_study_end_to_end(tmp_path):
    study = replace(AdaptiveStudy(), p78_mw=(300.0,), tie_km=(250.0, 800.0),
                    disturbances=("A",), quiet_s=(1.0,), seeds=(1,),
                    settings=("pi", "pi+st"), open_line=False, warm_start_seeds=None)
    result = run_study(tmp_path, study, EngineSpec(workers=2, progress=False))
    data = json.loads((tmp_path / "adaptive.json").read_text())
    assert [c["p78_mw"] for c in data["meta"]["conditions"]] == [300.0]  # 800 km: no flow
    assert data["meta"]["skipped"][0]["tie_km"] == 800.0
    (case,) = data["cases"]
    assert case["counts"]
    ratio = case["pi+st"]["rms_ratio"]
    assert 0.4 < ratio < 0.95  # measured 0.75: the add-on commissions itself, then damps
    rows = {r["setting"]: r for r in data["rows"]}
    assert rows["pi+st"]["addon_status"] == "in service"
    assert rows["pi+st"]["counters"]["commissions"] == 1
    # the law's mode when the fault came, against the linearised plant's (0.498 Hz, 3.0 %)
    before = rows["pi+st"]["law_mode_before"]
    truth = data["meta"]["pi_modes"]["300MW-250km"]
    assert before["freq_hz"] == pytest.approx(truth["freq_hz"], rel=0.05)
    assert abs(before["damping_ratio"] - truth["damping_ratio"]) < 0.03
    text = (tmp_path / "adaptive.md").read_text()
    assert "## Every case that counts" in text and "| pi+st |" in text
    assert (tmp_path / "adaptive.csv").read_text().count("\n") == 3
    assert [p.name for p in result.figures] == ["adaptive-rms-ratio.png",
                                                   "adaptive-damping-ratio.png"]

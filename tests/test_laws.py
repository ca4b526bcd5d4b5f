"""Plug-in laws: finding and making them, the guard's failure policy, and the same law object
in batch, lockstep and real time."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import lockstep_equals_batch

from controller.laws import (
    HOLD_SAMPLES,
    GuardedLaw,
    LawError,
    guarded,
    law_choice,
    make_law,
    parse_law_param,
)
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.drivers.pair import run_pair

HERE = Path(__file__).parent
FAULTY = f"{HERE / 'laws' / 'faulty.py'}"
EXAMPLE = str(HERE.parent / "examples" / "gain_law.py")


@pytest.mark.parametrize(("spec", "message"), [
    ("nothing", "give a name"),
    ("missing.py:make", "no file"),
    (f"{FAULTY}:absent", "no callable 'absent'"),
    (f"{FAULTY}:NOT_A_FACTORY", "no callable"),
    ("no_such_module_here:make", "cannot import"),
    ("math:sqrt", "factory refused"),
])
def test_a_law_that_cannot_be_made_says_why(spec, message):
    with pytest.raises(LawError, match=message):
        make_law(spec)


def test_a_factory_must_return_a_law():
    with pytest.raises(LawError, match="has no step"):
        make_law("collections:OrderedDict")


def test_parameters_from_flags_and_a_file(tmp_path):
    assert parse_law_param("k=1.5") == ("k", 1.5)
    assert parse_law_param("raising=[1, 2]") == ("raising", [1, 2])
    assert parse_law_param("name=plain text") == ("name", "plain text")
    with pytest.raises(LawError, match="key=value"):
        parse_law_param("k")
    path = tmp_path / "law.toml"
    path.write_text(f'law = "{FAULTY}:make"\n[params]\nk = 2.0\nslow_ms = 3\n')
    assert law_choice(None, ["k=4"], path) == (f"{FAULTY}:make", {"k": 4.0, "slow_ms": 3})
    assert law_choice(None) is None
    with pytest.raises(LawError, match="needs --law"):
        law_choice(None, ["k=1"])
    with pytest.raises(LawError, match="disagree"):
        law_choice("st", [], path)
    with pytest.raises(LawError, match="refused the parameters"):
        make_law(*law_choice(f"{FAULTY}:make", ["speed=3"]))


def test_the_guard_holds_then_zeroes_then_recovers_and_counts_by_reason():
    messages = []
    law = GuardedLaw(make_law(f"{FAULTY}:bursts"), "bursts", budget_s=0.005,
                     report=messages.append)
    out = [law.step(0.1, 0.0, 0.0, np.zeros(4)) for _ in range(60)]
    good = 0.1 + 0.04
    assert out[9] == pytest.approx(good)
    # samples 11-15 raise: held for HOLD_SAMPLES, then 0, then the law answers again
    assert out[10:10 + HOLD_SAMPLES] == [out[9]] * HOLD_SAMPLES
    assert out[10 + HOLD_SAMPLES:15] == [0.0] * (5 - HOLD_SAMPLES)
    assert out[15] == pytest.approx(good)
    assert out[30:33] == [out[29]] * 3 and out[33:35] == [0.0, 0.0]
    assert law.failures["raised"] == 5 and law.failures["non_finite"] == 5
    assert law.failures["slow"] >= 5, "a sleep of 10 ms is over a 5 ms budget"
    assert law.held >= 9 and law.zeroed >= 4
    assert [m.split(" at ")[0] for m in messages] == [
        "law bursts: raised", "law bursts: non_finite", "law bursts: slow"], "once each"
    assert law.status == "active"


def test_limits_clip_and_bad_limits_are_refused():
    law = guarded(EXAMPLE + ":make", {"k": 100.0})
    assert max(abs(law.step(y, 0.0, 0.0, np.zeros(1))) for y in (0.0, 1.0, -1.0)) == 0.55
    broken = make_law(EXAMPLE + ":make")
    broken.limits = (1.0, -1.0)
    with pytest.raises(LawError, match="limits"):
        GuardedLaw(broken, "broken")


def test_the_built_in_self_tuning_law_is_the_pi_st_add_on():
    """``--law st`` is the same object as ``--controller pi+st``: the same run, bit for bit."""
    as_law = simulate(builtin("I-A"), "pi", duration=4.0, law=guarded("st"))
    as_addon = simulate(builtin("I-A"), "pi+st", duration=4.0)
    np.testing.assert_array_equal(as_law.column("p78_mw"), as_addon.column("p78_mw"))
    np.testing.assert_array_equal(as_law.column("delta_m_se"), as_addon.column("delta_m_se"))


def test_a_failing_law_in_batch_is_counted_and_the_run_goes_on():
    result = simulate(builtin("I-A"), "pi", duration=2.0, law=guarded(f"{FAULTY}:bursts"))
    counters = result.summary["st_counters"]
    assert result.summary["completed"]
    assert counters["law_failures"] == {"raised": 5, "non_finite": 5, "slow": 0}, \
        "batch runs have no time budget"
    assert counters["held"] == 6 and counters["zeroed"] == 4


def test_lockstep_with_a_law_equals_batch_bit_for_bit(tmp_path):
    lockstep_equals_batch(tmp_path, f"{EXAMPLE}:make", {"k": 1.5}, acts_above=0.1)


@pytest.mark.slow
def test_a_failing_law_in_real_time_is_counted_and_the_process_keeps_running(tmp_path):
    assert run_pair("I-A", 4.0, tmp_path, quiet=True,
                    extra_controller=["--law", f"{FAULTY}:bursts"]) == 0
    controller = json.loads((tmp_path / "controller-stats.json").read_text())
    emulator = json.loads((tmp_path / "emulator-stats.json").read_text())
    counters = controller["controller"]["counters"]
    assert counters["law_failures"]["raised"] == 5
    assert counters["law_failures"]["non_finite"] == 5
    assert counters["law_failures"]["slow"] >= 5, "10 ms against the 2 ms deadline"
    assert counters["samples"] == controller["controls_published"] > 150
    assert emulator["steps"] == 4000, "the run went to its end"
    log = (tmp_path / "controller.log").read_text()
    for reason in ("raised at sample 11", "non_finite at sample 31", "slow at sample"):
        assert log.count(f"bursts: {reason}") == 1, reason
    assert math.isnan(controller["controller"]["alpha"])

"""Table IV's PI gains by modal analysis, the RLS-against-CRLS study, and the adaptive study's
check of the law's mode against the eigenvalues."""

import json

import pytest

from emulator.scenarios import CONDITIONS
from emulator.two_area import TwoAreaPlant
from emulator.upfc import SOFT_GAINS, TABLE_IV_GAINS
from tools.cli import main
from tools.studies.adaptive import AdaptiveStudy, law_modes
from tools.studies.crls import VARIANTS, crls_study
from tools.studies.engine import EngineSpec
from tools.studies.pi_gains import _off_but, inter_area, markdown, variants


def test_table_iv_is_pi_and_the_earlier_gains_are_pi_soft():
    pi = TwoAreaPlant(CONDITIONS["II"], "pi").upfc
    soft = TwoAreaPlant(CONDITIONS["II"], "pi-soft").upfc
    assert {k: getattr(pi, k) for k in TABLE_IV_GAINS} == TABLE_IV_GAINS
    assert {k: getattr(soft, k) for k in SOFT_GAINS} == SOFT_GAINS
    assert TABLE_IV_GAINS["ki_v"] == pytest.approx(1 / 0.01)  # PSCAD's Kp + 1/(s Ti)


def test_the_ac_bus_loop_raises_the_frequency_and_table_iv_is_unstable_at_condition_i():
    """The linearised plant: the |V7| loop alone takes none's inter-area mode up by more
    than 0.05 Hz at condition I (the paper's none -> pi rise), and Table IV's four loops
    leave it in the right half-plane there (-1.2 %), not at II."""
    none = inter_area("I", "none", {})
    ac = inter_area("I", "pi", _off_but("shunt AC bus (|V7| -> m_sh)"))
    assert ac["freq_hz"] - none["freq_hz"] > 0.05
    table_iv = inter_area("I", "pi", {})
    assert table_iv["damping_ratio"] < 0.0 < table_iv["max_real"]
    assert table_iv["upfc_participation"] < 0.1  # the mode is the machines'
    assert inter_area("II", "pi", {})["damping_ratio"] > 0.02
    rows = [{"condition": c, "variant": label, **(table_iv if c == "I" else none)}
            for c in CONDITIONS for label, _, _ in variants()]
    text = markdown(rows)
    assert "| pi (Table IV) |" in text and "paper change" in text
    with pytest.raises(ValueError, match="setting must be one of"):
        inter_area("I", "pi+st", {})


def test_rls_against_crls_smoke(tmp_path):
    result = crls_study(tmp_path, ["II-C"], duration_s=10.0,
                        engine=EngineSpec(workers=2, progress=False))
    table = {t["variant"]: t for t in result.table}
    assert set(table) == set(VARIANTS)
    # after commissioning the constraint cuts nothing here: the two identifiers are the same
    assert all(t["constrained"] == 0 for t in table.values())
    assert table["crls"]["rms_ratio"] == table["rls"]["rms_ratio"] < 0.9
    assert table["crls, no guard"]["updates"] > table["crls"]["updates"]  # nothing held
    assert result.figure is None  # Fig. 5 is drawn for I-A
    assert "| II-C | crls |" in (tmp_path / "crls.md").read_text()
    assert json.loads((tmp_path / "crls.json").read_text())["summary"]["crls"]


def _row(setting, disturbance, seed, quiet, freq, damping, key):
    return {"setting": setting, "p78_mw": 300.0, "tie_km": 250.0, "disturbance": disturbance,
            "seed": seed, "quiet_s": quiet,
            key: {"freq_hz": freq, "damping_ratio": damping}}


def test_law_modes_judge_the_mode_against_the_eigenvalues():
    found = [type("C", (), {"p78_mw": 300.0, "tie_km": 250.0, "name": "300MW-250km"})()]
    truth = {"300MW-250km": {"freq_hz": 0.50, "damping_ratio": 0.03}}
    opened = {"300MW-250km": {"freq_hz": 0.40, "damping_ratio": 0.01}}
    rows = [_row("pi+st", "A", 1, 1.0, 0.51, 0.04, "law_mode_before"),
            _row("pi+st", "A", 1, 5.0, 0.49, 0.05, "law_mode_before"),  # median 0.50 / 4.5 %
            _row("pi+st", "A", 2, 1.0, 0.60, 0.03, "law_mode_before"),  # 20 % off
            _row("pi+st", "open+E", 1, 5.0, 0.41, 0.02, "law_mode_after_opening"),
            _row("pi+st", "open+E", 2, 5.0, 0.41, 0.08, "law_mode_after_opening")]
    study = AdaptiveStudy(settings=("pi", "pi+st"))
    result = law_modes(rows, found, truth, opened, study)
    bias = result["bias"]["pi+st"]["300MW-250km"]
    assert bias[1]["freq_hz"] == pytest.approx(0.50) and bias[1]["within"]
    assert not bias[2]["within"]
    tracked = result["tracking"]["pi+st"]["300MW-250km"]
    assert tracked[1]["within"] and not tracked[2]["within"]  # 7 points of damping off
    assert result["tracking_share_within"]["pi+st"] == pytest.approx(0.5)


def test_the_adaptive_study_flags(tmp_path, capsys):
    assert main(["study", "adaptive", "--settings", "pi,pi+zz", "--out", str(tmp_path)]) == 2
    assert "unknown settings ['pi+zz']" in capsys.readouterr().err
    for study in ("adaptive", "table2"):
        assert main(["study", study, "--st-params", '{"bogus": 1}', "--out",
                     str(tmp_path)]) == 2
        assert "unknown add-on parameters ['bogus']" in capsys.readouterr().err
    assert main(["study", "adaptive", "--st-params", '{"order": 1}', "--out",
                 str(tmp_path)]) == 2
    assert "order must be an integer in [2, 16]" in capsys.readouterr().err

"""ANDES's eigenvalue analysis of the textbook system against our linearisation: the same
inter-area mode, within 0.05 Hz, and both barely damped with the fast exciters in (the
paper's base case). Skipped without ANDES (CI has none), except the install hint."""

import sys

import pytest

from tools.bench.andes_modes import andes_modes


@pytest.fixture(scope="module")
def theirs() -> dict:
    pytest.importorskip("andes")
    return andes_modes(with_exciters=True)


@pytest.fixture(scope="module")
def ours() -> dict:
    """The inter-area mode as ``upfc-hil modes textbook`` finds it."""
    from emulator.modes import electromechanical_modes, jacobian
    from emulator.two_area import TwoAreaPlant

    plant = TwoAreaPlant(None, "none")
    names = [g.name for g in plant.network.generators]
    modes = electromechanical_modes(jacobian(plant.f, plant.x0), names)
    return min(modes, key=lambda m: m.freq_hz).as_dict()


def test_andes_finds_our_inter_area_mode(theirs, ours):
    inter = theirs["inter_area"]
    assert inter is not None
    assert 0.2 <= ours["freq_hz"] <= 0.8
    assert inter["freq_hz"] == pytest.approx(ours["freq_hz"], abs=0.05)
    assert inter["electromechanical_share"] > 0.5
    assert inter["participants"][0] == ours["participants"][0]  # G3: the same machine leads


def test_both_damp_the_inter_area_mode_below_one_percent_with_the_exciters(theirs, ours):
    assert theirs["with_exciters"] and theirs["exciter"] == "EXST1"
    assert theirs["inter_area"]["damping_ratio"] < 0.01
    assert ours["damping_ratio"] < 0.01


def test_andes_has_the_two_local_modes(theirs):
    assert len(theirs["local"]) == 2
    pairs = [set(m["participants"][:2]) for m in theirs["local"]]
    assert {"G1", "G2"} in pairs and {"G3", "G4"} in pairs


def test_without_andes_the_error_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "andes", None)  # import andes now raises ImportError
    with pytest.raises(ImportError, match=r"pip install -e '\.\[andes\]'"):
        andes_modes()

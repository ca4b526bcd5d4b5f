"""Controller settings by name (bridge.settings): the one parser every room uses."""

import pytest

from bridge.settings import PLANT_WITH_ADDON, WARM, law_setting, parse_setting
from bridge.wire import ADDON_VARIANTS, WITHOUT_ADDON
from emulator.two_area import SETTINGS, plant_setting


@pytest.mark.parametrize("name", WITHOUT_ADDON)
def test_the_plants_own_settings_compute_nothing(name):
    setting = parse_setting(name)
    assert setting.plant == name and not setting.acts and name in SETTINGS


@pytest.mark.parametrize("name", ADDON_VARIANTS)
def test_an_add_on_is_pi_st_to_the_plant(name):
    setting = parse_setting(name)
    assert (setting.addon, setting.law, setting.warm) == (name, None, False)
    assert setting.plant == plant_setting(name) == PLANT_WITH_ADDON == "pi+st"


def test_the_warm_start_and_a_law():
    warm = parse_setting(WARM)
    assert (warm.name, warm.addon, warm.warm, warm.plant) == ("pi+st-warm", "pi+st", True, "pi+st")
    with pytest.raises(ValueError, match="a study setting: start pi\\+st warm with --model-in"):
        parse_setting(WARM, warm=False)
    law = parse_setting("pi+examples/gain_law.py:make")
    assert law.law == "examples/gain_law.py:make" and law.addon is None and law.acts
    assert law_setting(law.law) == law.name and law.plant == "pi+st"


@pytest.mark.parametrize("text", ["", "pi+", "st", "PI", "pi-hard", "none+st"])
def test_anything_else_is_refused_naming_the_settings(text):
    with pytest.raises(ValueError, match="is not a setting: use none, pi, pi-soft, pi\\+st"):
        parse_setting(text)

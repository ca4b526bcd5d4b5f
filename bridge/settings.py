"""Controller settings by name, parsed in one place for the command line, the drivers, the
studies and the plant.

The grammar:

- ``none``, ``pi``, ``pi-soft``: the plant's own controls alone (``WITHOUT_ADDON``);
- ``pi+st``, ``pi+st-frozen``, ``pi+st-fixed``, ``pi+st-spec``: pi with an add-on variant
  (``ADDON_VARIANTS``);
- ``pi+st-warm``: ``pi+st`` started from its packaged condition-II model (a study setting:
  Table II's ``pi+st`` column);
- ``pi+LAW``: pi with a plug-in law as the add-on (``controller.laws``: a name,
  ``module:factory`` or ``path.py:factory``).

To the plant every setting with an add-on or a law is ``pi+st`` (``PLANT_WITH_ADDON``): PI
with the add-on's input u on m_se, whatever computes u.
"""

from dataclasses import dataclass

from bridge.wire import ADDON_VARIANTS, WITHOUT_ADDON

PLANT_WITH_ADDON = ADDON_VARIANTS[0]
"""The plant's setting under any add-on or law: its PI controls plus the add-on input."""
WARM = f"{PLANT_WITH_ADDON}-warm"
LAW_PREFIX = "pi+"


@dataclass(frozen=True)
class Setting:
    """A parsed setting: what the plant runs and what computes its add-on input."""

    name: str
    addon: str | None = None
    """The add-on variant (``pi+st`` for ``pi+st-warm``), or None."""
    law: str | None = None
    """The plug-in law's spec of ``pi+LAW``, or None."""
    warm: bool = False

    @property
    def plant(self) -> str:
        """The plant's own setting (``emulator.two_area.SETTINGS``)."""
        return PLANT_WITH_ADDON if self.addon or self.law else self.name

    @property
    def acts(self) -> bool:
        """Whether an add-on or a law computes an input."""
        return self.addon is not None or self.law is not None


def parse_setting(text: str, warm: bool = True) -> Setting:
    """``text`` by the grammar above; ValueError naming the settings there are (``warm``
    False: ``pi+st-warm`` is refused, for the commands that start an add-on warm from a
    model file instead)."""
    if text in WITHOUT_ADDON:
        return Setting(text)
    if text in ADDON_VARIANTS:
        return Setting(text, addon=text)
    if text == WARM:
        if not warm:
            raise ValueError(f"{WARM} is a study setting: start {PLANT_WITH_ADDON} warm with "
                             f"--model-in FILE.json")
        return Setting(text, addon=PLANT_WITH_ADDON, warm=True)
    if text.startswith(LAW_PREFIX) and len(text) > len(LAW_PREFIX):
        return Setting(text, law=text[len(LAW_PREFIX):])
    raise ValueError(f"{text!r} is not a setting: use {', '.join(WITHOUT_ADDON)}, "
                     f"{', '.join(ADDON_VARIANTS)}{f', {WARM}' if warm else ''} or "
                     f"{LAW_PREFIX}LAW")


def law_setting(law: str) -> str:
    """The setting name of a plug-in law run as pi's add-on."""
    return f"{LAW_PREFIX}{law}"

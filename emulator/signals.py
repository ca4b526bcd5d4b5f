"""The controller's input on a case, declared by name, as a PMU would deliver it.

- ``coi``: the centre-of-inertia speed deviation (each machine's speed deviation weighted by
  its inertia M = 2H), the one signal every case has (the default without a UPFC);
- ``p:BRANCH``: a branch's active power at its from end (pu on the system base; the UPFC's
  own branch at its series node, the line the series loops control; the default with one);
- ``angle:A-B``: bus A's voltage angle less bus B's (rad);
- ``f:BUS``: a bus's frequency deviation (pu), and ``f:A-B`` the difference of two: the
  backward difference of the bus angle over one plant step, as a PMU estimates it from
  successive phasors (0 at the first step).

Buses are named by number or name, branches by name, as the case file has them.
"""

import math
from dataclasses import dataclass

from emulator.case import Case

KINDS = ("coi", "p", "angle", "f")
COI = "coi"


class SignalError(ValueError):
    """A signal the case cannot deliver, with what it can."""


@dataclass(frozen=True)
class Signal:
    """A declared signal: its text, kind and the branch or buses it reads."""

    text: str
    kind: str
    branch: str = ""
    buses: tuple[int, ...] = ()

    @property
    def unit(self) -> str:
        return {"coi": "pu", "p": "pu", "angle": "rad", "f": "pu"}[self.kind]


def parse_signal(text: str, case: Case) -> Signal:
    """The signal ``text`` names on ``case`` (module docstring), its buses as bus numbers."""
    kind, _, rest = text.partition(":")
    usage = ("give coi, p:BRANCH, angle:BUS-BUS, f:BUS or f:BUS-BUS (buses by number or "
             "name, branches by name)")
    if kind not in KINDS or (kind == COI) == bool(rest):
        raise SignalError(f"signal {text!r}: {usage}")
    if kind == COI:
        return Signal(text, kind)
    if kind == "p":
        try:
            br = case.branch(rest)
        except (KeyError, ValueError):
            raise SignalError(f"signal {text!r}: case {case.name} has no branch {rest!r}") \
                from None
        return Signal(text, kind, br.name, (br.from_bus, br.to_bus))
    names = rest.split("-")
    if len(names) != (2 if kind == "angle" else len(names)) or not 1 <= len(names) <= 2:
        raise SignalError(f"signal {text!r}: {usage}")
    buses = []
    for name in names:
        try:
            buses.append(case.bus(int(name) if name.isdigit() else name).number)
        except (KeyError, ValueError):
            raise SignalError(f"signal {text!r}: case {case.name} has no bus {name!r}") \
                from None
    return Signal(text, kind, "", tuple(buses))


def wrapped(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi

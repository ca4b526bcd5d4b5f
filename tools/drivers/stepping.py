"""The one closed loop: a plant (``emulator.plant.Plant``) and a damping law
(``controller.laws.Law``) composed without a wire, in one process, as fast as the machine
allows. Batch runs (``batch.simulate``), the studies (Table II through batch; the adaptive
study and the sweeps through ``advance``; the SISO test; commissioning) and the bench all
close their loop here: the law is sampled at every ``bridge.wire.steps_per_sample``-th plant
step, and between samples (and the arrivals of delayed controls) the plant takes its steps
in one ``Plant.run`` call, its one-kernel stepping, recording the columns its caller asked for.
``advance`` is the lean use: P78, the applied add-on input and the G1 - G3 rotor angle."""

import math
from collections.abc import Callable

import numpy as np

from bridge.delay import DelayLine
from bridge.settings import PLANT_WITH_ADDON, WARM, parse_setting
from bridge.wire import ADDON_VARIANTS, LAYOUT_TWO_AREA, WITHOUT_ADDON, steps_per_sample
from controller.laws import Addon, Law, guarded
from controller.profiles import make_addon, warm_model
from emulator.plant import Plant
from emulator.two_area import TwoAreaPlant

STUDY_SETTINGS = (*WITHOUT_ADDON, *ADDON_VARIANTS, WARM, "pi+pod")
"""A study's settings: the plant's PI controls without (none) or with (pi) their add-on
input, an add-on variant (pi+st from no model: it probes, then damps), pi+st started warm
from the model it commissioned itself at condition II (Table II's pi+st column), or a law as
the add-on (pi+pod: the lead-lag POD; pi+LAW: any ``controller.laws`` law)."""

Inputs = tuple[float, ...]
"""What a law is given at a sample: (y, y_ref, u_applied, *measurement)."""


class ClosedLoop:
    """``plant`` under ``law`` (None: the plant alone), from the plant's present step.

    At a sample the plant's measurement and the law's inputs go to the law (through
    ``measurement_line``, held until the first arrives), its control to the plant (through
    ``control_line``), as the emulator's ``--meas-delay`` and ``--delay`` pass them.
    ``admit(k, inputs)`` (optional) may refuse a sample's inputs before the law sees them:
    the loop stops there; ``sampled(k, inputs, u)`` is told each control. The plant records
    its ``columns`` (``Plant.recording``; None: its default) into ``out`` from row ``at``.
    Without a law the plant runs in stretches of ``stretch`` steps (default: a sample's), each
    judged by ``run``'s ``accept``."""

    def __init__(self, plant: Plant, law: Law | None, out: np.ndarray, at: int = 0,
                 columns: np.ndarray | None = None, control_line: DelayLine | None = None,
                 measurement_line: DelayLine | None = None,
                 admit: Callable[[int, Inputs], bool] | None = None,
                 sampled: Callable[[int, Inputs, float], None] | None = None,
                 stretch: int | None = None) -> None:
        self.plant = plant
        self.law = law
        self.out = out
        self.n = at
        """Rows recorded so far."""
        self.columns = columns
        self.every = steps_per_sample(plant.dt)
        self.stretch = self.every if stretch is None else stretch
        self.k = round(plant.time / plant.dt)
        self._control = DelayLine() if control_line is None else control_line
        self._measurement = DelayLine() if measurement_line is None else measurement_line
        self._admit = admit
        self._sampled = sampled
        self._first: Inputs | None = None
        self._sampled_at = -1

    def sample(self) -> bool:
        """The law's sample at the present step; False when ``admit`` refused it."""
        if self.law is None:
            raise ValueError("a plant without a law has no samples")
        plant, k = self.plant, self.k
        measured = plant.measurement()
        values = (*plant.controller_inputs(measured), *measured)
        self._first = self._first or values
        self._measurement.push(k, values)
        held = self._measurement.held(k, self._first)
        if self._admit is not None and not self._admit(k, held):
            return False
        u = self.law.step(held[0], held[1], held[2], np.asarray(held[3:]))
        self._control.push(k, u)
        if self._sampled is not None:
            self._sampled(k, held, u)
        self._sampled_at = k
        return True

    def run(self, k_end: int, accept: Callable[[int, int], bool] | None = None) -> bool:
        """Close the loop up to plant step ``k_end`` (its sample is the next run's);
        ``accept(first, stop)`` judges each stretch of rows out[first:stop] the plant
        recorded: False (or a refused sample) stops the loop there and returns False."""
        plant, every = self.plant, self.every
        while self.k < k_end:
            k = self.k
            if self.law is not None and k % every == 0 and self._sampled_at != k \
                    and not self.sample():
                return False
            if (u := self._control.due(k)) is not None:
                plant.u = u
            span = every if self.law is not None else self.stretch
            n = min(k_end - k, span - k % span)
            arrival = self._control.next_due
            if arrival is not None and arrival > k:
                n = min(n, arrival - k)
            first = self.n
            plant.run(n, self.out, first, self.columns)
            self.n += n
            self.k += n
            if accept is not None and not accept(first, self.n):
                return False
        return True


class Recorder:
    """Per step: P78 (pu), the add-on input that reached the plant, the G1 - G3 rotor angle."""

    def __init__(self, n: int, dt: float, t0: float) -> None:
        self.t = t0 + dt * np.arange(n)
        self.data = np.full((n, 3), np.nan)
        self.n = 0

    @property
    def p78(self) -> np.ndarray:
        """MW."""
        return 100.0 * self.data[:, 0]

    @property
    def u(self) -> np.ndarray:
        return self.data[:, 1]


def advance(plant: TwoAreaPlant, ctl: Law | None, until_s: float, rec: Recorder) -> bool:
    """Step plant and add-on (None: none) to ``until_s`` in the closed loop, recording into
    ``rec``; False when synchronism was lost (the two areas' machines 180 degrees apart from
    where they started, or P78 not finite; the run stops there)."""
    reference = rec.data[0, 2] if rec.n else None

    def synchronous(first: int, stop: int) -> bool:
        nonlocal reference
        chunk = rec.data[first:stop]
        reference = chunk[0, 2] if reference is None else reference
        return bool(np.all(np.abs(chunk[:, 2] - reference) < math.pi)
                    and np.all(np.isfinite(chunk[:, 0])))

    loop = ClosedLoop(plant, ctl, rec.data, rec.n)
    ok = loop.run(round(until_s / plant.dt), synchronous)
    rec.n = loop.n
    return ok


def study_addon(setting: str, overrides: dict | None = None, warm: dict | None = None
                ) -> Addon | None:
    """The add-on of a study ``setting`` (None for none and pi); ``overrides`` are the
    self-tuning add-on's parameters (pi+st and its warm start), ``warm`` the warm start's
    model (default: the packaged one)."""
    parsed = parse_setting(setting)
    if parsed.law is not None:
        return guarded(parsed.law)
    if parsed.addon is None:
        return None
    if parsed.warm:
        return make_addon(LAYOUT_TWO_AREA, parsed.addon, overrides,
                          model=warm_model() if warm is None else warm)
    return make_addon(LAYOUT_TWO_AREA, parsed.addon,
                      overrides if parsed.addon == PLANT_WITH_ADDON else None)

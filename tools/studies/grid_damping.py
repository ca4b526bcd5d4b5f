"""Damping control on a case: the UPFC on one of its branches under none, pi or pi+pod (or
any law), closed in one process (``tools.drivers.stepping.ClosedLoop``, the loop every batch
run closes), its declared signal's ringdown read by the matrix pencil, and the benchmark
table over disturbances and operating points on Dask (``tools.studies.engine``).

An operating point is the case with every load and every generator's scheduled power
scaled by one factor (``emulator.case.scaled_case``): the slack takes the difference, the
UPFC's branch carries more or less.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from bridge.delay import DelayOptions
from bridge.settings import parse_setting
from controller.laws import guarded
from emulator.case import load_case, scaled_case
from emulator.case_plant import CasePlant
from emulator.scenarios import parse_case_scenario
from tools.analysis.closed_loop import INTER_AREA_MAX_HZ
from tools.analysis.ringdown import RingdownError, analyse, dominant_mode
from tools.drivers.stepping import ClosedLoop

RINGDOWN_AFTER_S = 1.0
"""The ringdown window opens this long after the last event's end (the first swing out)."""
INTER_AREA_HZ = (0.1, INTER_AREA_MAX_HZ)
"""Where the ringdown looks for the inter-area mode: the electromechanical band's low end to
the inter-area modes' upper bound (``closed_loop.INTER_AREA_MAX_HZ``)."""


@dataclass(frozen=True)
class CaseLoop:
    """One batch run on a case: the UPFC's branch, a scenario (a case scenario's JSON
    object), the setting (none, pi or pi+LAW), the declared signal, the POD's parameter file
    (pi+pod) or a law's parameters, the operating point's scale, the delays added to the
    control and to the measurement."""

    case: str
    upfc: str
    scenario: dict
    setting: str = "pi"
    signal: str | None = None
    pod_file: str | None = None
    load_scale: float = 1.0
    delay_s: float = 0.0
    meas_delay_s: float = 0.0
    duration_s: float = 20.0
    dt: float = 1e-3
    law_params: tuple[tuple[str, object], ...] = ()


@dataclass
class CaseLoopResult:
    spec: CaseLoop
    t: np.ndarray
    """The start of each step, the instant its row is measured at."""
    data: np.ndarray
    """Every measurement at each step's start (``names``), as ``Plant.run`` records it."""
    names: tuple[str, ...]
    operating_value: float
    """The declared signal at the operating point."""
    ringdown: dict = field(default_factory=dict)
    """The dominant inter-area mode of y's ringdown: freq_hz, damping_ratio (or error)."""
    wall_s: float = 0.0

    @property
    def signal(self) -> np.ndarray:
        """The declared signal's deviation from its operating point (y)."""
        return self.data[:, -4] - self.operating_value

    @property
    def m_se(self) -> np.ndarray:
        """The series converter's modulation (the PI's and the add-on's together)."""
        return self.data[:, -2]


def case_plant(spec: CaseLoop) -> CasePlant:
    case = scaled_case(load_case(spec.case), spec.load_scale)
    return CasePlant(case, spec.dt, parse_case_scenario(spec.scenario, case), upfc=spec.upfc,
                     signal=spec.signal, controls_on=spec.setting != "none")


def run_case_loop(spec: CaseLoop, plant: CasePlant | None = None) -> CaseLoopResult:
    """The closed loop of ``spec`` (``plant``: already built for it, with its UPFC)."""
    parsed = parse_setting(spec.setting, warm=False)
    law_name = "st" if spec.setting == "pi+st" else parsed.law
    if parsed.plant not in ("none", "pi") and law_name is None:
        raise ValueError(f"setting {spec.setting!r} on a case: none, pi, pi+st (the "
                         "self-tuning add-on from no model) or pi+LAW")
    plant = case_plant(spec) if plant is None else plant
    if not plant.grid.has_upfc:
        raise ValueError(f"case {spec.case}: a damping loop needs its UPFC (--upfc BRANCH)")
    plant.reset()
    params = dict(spec.law_params)
    if spec.pod_file is not None:
        params["file"] = spec.pod_file
    law = None if law_name is None else guarded(law_name, params)
    n = round(spec.duration_s / spec.dt)
    names = plant.measurement_names
    out = np.zeros((n, len(names)))
    control_line, measurement_line = DelayOptions(
        delay=spec.delay_s, meas_delay=spec.meas_delay_s).lines(spec.dt)
    loop = ClosedLoop(plant, law, out, columns=plant.recording(names),
                      control_line=control_line, measurement_line=measurement_line, stretch=n)
    started = time.perf_counter()
    loop.run(n)
    wall = time.perf_counter() - started
    result = CaseLoopResult(spec, np.arange(n) * spec.dt, out, names,
                            plant.operating_value, wall_s=wall)
    result.ringdown = ringdown(result.t, result.signal, plant)
    return result


def ringdown(t: np.ndarray, y: np.ndarray, plant: CasePlant) -> dict:
    """The dominant inter-area mode of y after the disturbances (``RINGDOWN_AFTER_S``)."""
    # an event that lasts past the run (a line out for good) counts from its start
    edges = [e.end_s if e.end_s < t[-1] else e.start_s for e in plant.events]
    start = max(edges, default=0.0) + RINGDOWN_AFTER_S
    try:
        mode = dominant_mode(analyse(t, y, start=start), *INTER_AREA_HZ)
    except RingdownError as exc:
        return {"error": str(exc), "window_s": [start, float(t[-1])]}
    return {"freq_hz": mode.freq_hz, "damping_ratio": mode.damping_ratio,
            "window_s": [start, float(t[-1])]}

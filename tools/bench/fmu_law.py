"""What an FMU law's step costs (``upfc-hil bench --fmu``): the lead-lag FMU built from source
(``tools.bench.fmu_build``), FMI 2.0 and 3.0, replaying the inputs it had in closed loop on
I-A (20 s batch, pi + the FMU), against the controller's 2 ms deadline; FMPy's calls into the
binary (set the input, doStep, get the output) are the cost, the model is a few flops."""

import tempfile
from pathlib import Path

import numpy as np

from controller.fmu_law import FmuLaw
from controller.laws import GuardedLaw
from emulator.scenarios import builtin
from tools.bench.fmu_build import build_fmu
from tools.bench.suite import collector_off, percentiles, time_calls
from tools.drivers.batch import simulate

DEADLINE_US = 2000.0


class _Recorded:
    """A law that records its inputs on the way to ``law``."""

    def __init__(self, law: FmuLaw) -> None:
        self.law, self.limits = law, law.limits
        self.inputs: list[tuple[float, float, float]] = []

    def step(self, y, y_ref, u_applied, measurement) -> float:
        self.inputs.append((y, y_ref, u_applied))
        return self.law.step(y, y_ref, u_applied, measurement)

    def reset(self) -> None:
        self.law.reset()


def _steps_ns(law: FmuLaw, inputs: np.ndarray, repeats: int) -> np.ndarray:
    """Each step's wall time over ``repeats`` passes from a reset law, the collector off."""
    empty = np.empty(0)
    with collector_off():
        parts = []
        for _ in range(repeats):
            law.reset()
            parts.append(time_calls(
                lambda k: law.step(inputs[k, 0], inputs[k, 1], inputs[k, 2], empty),
                len(inputs)))
    return np.concatenate(parts)


def fmu_law_bench(repeats: int = 5) -> dict:
    """Step p50 / p99 (µs) of the FMU law per FMI version, ``repeats`` passes over the trace
    from a reset law."""
    result: dict = {"trace": "I-A, 20 s, pi + the lead-lag FMU (defaults), its inputs",
                    "deadline_us": DEADLINE_US}
    with tempfile.TemporaryDirectory() as scratch:
        for version in (2, 3):
            law = FmuLaw(build_fmu(Path(scratch), version))
            recorded = _Recorded(law)
            simulate(builtin("I-A"), "pi", duration=20.0,
                     law=GuardedLaw(recorded, f"fmu{version}"))
            step = percentiles(_steps_ns(law, np.array(recorded.inputs), repeats))
            result[f"fmi{version}"] = {"step": step,
                                       "p99_within_deadline": step["p99_us"] <= DEADLINE_US}
            law.close()
    return result

"""The plant interface every driver (batch, lockstep, real time) uses.

A plant holds its input ``u`` (zero-order hold over a step), advances by one step of ``dt``
with ``step()`` (applying its scheduled events at their plant times), reports its present
measurement vector, named by ``measurement_names``, and the controller's inputs at the present
instant (``controller_inputs()``: the plant computes them, so batch runs and the processes
feed the controller the same numbers). ``TwoAreaPlant`` and ``SisoRig`` (the SISO test plant
with its reference) implement it.
"""

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Plant(Protocol):
    dt: float
    time: float
    u: float
    measurement_names: tuple[str, ...]

    def reset(self) -> None:
        """Back to the initial operating point at time 0 with u = 0."""

    def step(self) -> None:
        """Advance one dt under the held u."""

    def measurement(self) -> np.ndarray:
        """The measurement vector at the present time (a new array)."""

    def controller_inputs(self, measured: np.ndarray | None = None) -> tuple[float, float, float]:
        """(y, y_ref, the input applied over the last step) for the controller now;
        ``measured`` is this instant's ``measurement()`` when the caller already has it."""

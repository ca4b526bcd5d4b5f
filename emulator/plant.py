"""The one plant interface every driver (batch, lockstep, real time) uses.

A plant holds its input ``u`` (zero-order hold over a step), advances by one step of ``dt``
with ``step()`` (applying its scheduled events at their plant times), and reports its present
measurement vector, named by ``measurement_names``.
"""

from typing import Protocol

import numpy as np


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

"""The paper's discrete SISO test plant (Section III-C), A(q^-1) y = B(q^-1) u + e.

A plant behind the same measure/apply shape as the emulator's power system, so the controller
can be tried on it in batch, lockstep or real time.
"""

import numpy as np
from numba import njit

from bridge.wire import SAMPLE_TIME_S

PAPER_A = (-2.54, 2.69, -1.05)
"""Eq. (21): open-loop poles 0.8213 and 0.8593 +- j0.7348 (|p| = 1.1307, unstable)."""
PAPER_B = (0.5, 0.1, 0.25)
"""Eq. (21): zeros -0.1 +- j0.7 (minimum phase)."""


@njit(cache=True, nogil=True)
def arma_output(a: np.ndarray, b: np.ndarray, y_past: np.ndarray, u_past: np.ndarray,
                e: float) -> float:
    """y(t) = -sum a_i y(t-i) + sum b_i u(t-i) + e(t); histories newest first."""
    y = e
    for i in range(a.shape[0]):
        y -= a[i] * y_past[i]
    for i in range(b.shape[0]):
        y += b[i] * u_past[i]
    return y


@njit(cache=True, nogil=True)
def _push(past, value):
    for i in range(past.shape[0] - 1, 0, -1):
        past[i] = past[i - 1]
    if past.shape[0] > 0:
        past[0] = value


class ArmaPlant:
    """A discrete ARMA plant behind the ``emulator.plant.Plant`` interface.

    ``noise[t]`` is the equation noise e(t) (zeros by default, for as many samples as given);
    ``measurement()`` is [y(t)], and ``step()`` applies the held u over [t, t+1).
    """

    measurement_names = ("y",)

    def __init__(self, a: tuple[float, ...] = PAPER_A, b: tuple[float, ...] = PAPER_B,
                 noise: np.ndarray | None = None, dt: float = SAMPLE_TIME_S) -> None:
        self.a = np.asarray(a, dtype=np.float64)
        self.b = np.asarray(b, dtype=np.float64)
        if self.a.ndim != 1 or self.b.ndim != 1 or self.a.size == 0 or self.b.size == 0:
            raise ValueError("a and b must be non-empty sequences of coefficients")
        if not (np.all(np.isfinite(self.a)) and np.all(np.isfinite(self.b))):
            raise ValueError("plant coefficients must be finite")
        self.noise = np.zeros(1) if noise is None else np.asarray(noise, dtype=np.float64)
        self.dt = dt
        self._y_past = np.zeros(self.a.size)
        self._u_past = np.zeros(self.b.size)
        self.reset()

    @property
    def theta(self) -> np.ndarray:
        """The true parameters [a..., b...] in the identifier's layout."""
        return np.concatenate([self.a, self.b])

    def reset(self) -> None:
        self._y_past[:] = 0.0
        self._u_past[:] = 0.0
        self._k = 0
        self.time = 0.0
        self.u = 0.0
        self._y = float(self.noise[0])

    def measurement(self) -> np.ndarray:
        return np.array([self._y])

    def step(self) -> None:
        _push(self._y_past, self._y)
        _push(self._u_past, float(self.u))
        self._k += 1
        self.time = self._k * self.dt
        e = self.noise[self._k] if self._k < self.noise.size else 0.0
        self._y = arma_output(self.a, self.b, self._y_past, self._u_past, float(e))

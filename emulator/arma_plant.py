"""The paper's discrete SISO test plant (Section III-C), A(q^-1) y = B(q^-1) u + e.

A plant behind the same measure/apply shape as the emulator's power system, so the controller
can be tried on it in batch, lockstep or real time.
"""

import numpy as np
from numba import njit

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
    """A discrete ARMA plant: ``measure(e)`` gives y(t), ``apply(u)`` holds u over [t, t+1)."""

    def __init__(self, a: tuple[float, ...] = PAPER_A, b: tuple[float, ...] = PAPER_B) -> None:
        self.a = np.asarray(a, dtype=np.float64)
        self.b = np.asarray(b, dtype=np.float64)
        if self.a.ndim != 1 or self.b.ndim != 1 or self.a.size == 0 or self.b.size == 0:
            raise ValueError("a and b must be non-empty sequences of coefficients")
        if not (np.all(np.isfinite(self.a)) and np.all(np.isfinite(self.b))):
            raise ValueError("plant coefficients must be finite")
        self._y_past = np.zeros(self.a.size)
        self._u_past = np.zeros(self.b.size)
        self._y = 0.0

    @property
    def theta(self) -> np.ndarray:
        """The true parameters [a..., b...] in the identifier's layout."""
        return np.concatenate([self.a, self.b])

    def measure(self, e: float = 0.0) -> float:
        """The output y(t) with the equation noise e(t) of this sample."""
        self._y = arma_output(self.a, self.b, self._y_past, self._u_past, float(e))
        return self._y

    def apply(self, u: float) -> None:
        """Apply u(t) and advance to t+1."""
        _push(self._y_past, self._y)
        _push(self._u_past, float(u))

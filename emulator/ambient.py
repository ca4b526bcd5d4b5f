"""Ambient excitation of the two-area plant: random load fluctuations and measurement noise.

A real grid is never quiet: its loads wander, and that wandering keeps exciting the
inter-area mode, which is what lets an identifier learn the system without being fed a
disturbance. Each fluctuating load's P and Q follow their own Ornstein-Uhlenbeck process
(steady-state standard deviation ``load_std`` of the load's power-flow P and Q, correlation
time ``tau_s``), sampled exactly every ``HOLD_S`` and held in between (the fluctuations have
next to nothing above a few hertz, and the network update then costs a step 0.1 % of its
time instead of half of it). The fluctuation is a
constant-impedance deviation of the load, Delta Y = (Delta P - j Delta Q) / |V0|^2, added to
the network in force by the Woodbury identity (``perturbed_network``): exact, and cheap
enough for a plant step. Optional white noise of ``meas_noise_mw`` (standard deviation) is
added to the add-on's P78 input, a new value every ``HOLD_S`` (so independent from one 20 ms
controller sample to the next).

Every draw comes from one seeded generator in plant-step order, so a run is a function of
the seed alone: a lockstep run equals the batch run bit for bit, however often the drivers
read the measurement.
"""

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

AMBIENT_FIELDS = ("seed", "load_std", "tau_s", "buses", "meas_noise_mw")
HOLD_S = 0.01
"""The ambient processes move on every 10 ms of plant time and are held in between."""
BLOCK_DRAWS = 1024
"""Updates' worth of random numbers drawn at a time (one numpy call per block)."""


class AmbientError(ValueError):
    """An ambient specification with an unknown or non-physical field."""


@dataclass(frozen=True)
class Ambient:
    """Seeded ambient excitation: OU load fluctuations at ``buses`` and measurement noise."""

    seed: int = 1
    load_std: float = 0.005
    """Steady-state standard deviation of each load's P and Q, relative to its value."""
    tau_s: float = 0.5
    """Correlation time of the fluctuations."""
    buses: tuple[int, ...] = (7, 9)
    """Load buses that fluctuate (loads of the textbook system: 7 and 9)."""
    meas_noise_mw: float = 0.0
    """Standard deviation of white noise on the add-on's P78 input (MW)."""

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise AmbientError(f"ambient seed must be a non-negative integer, got {self.seed!r}")
        for name in ("load_std", "meas_noise_mw"):
            value = getattr(self, name)
            if not _number(value) or value < 0.0:
                raise AmbientError(f"ambient {name} must be a number >= 0, got {value!r}")
        if not _number(self.tau_s) or self.tau_s <= 0.0:
            raise AmbientError(f"ambient tau_s must be a positive time, got {self.tau_s!r}")
        if not self.buses or len(set(self.buses)) != len(self.buses):
            raise AmbientError(f"ambient buses must be distinct bus numbers, got {self.buses!r}")

    def as_dict(self) -> dict:
        return {"seed": self.seed, "load_std": self.load_std, "tau_s": self.tau_s,
                "buses": list(self.buses), "meas_noise_mw": self.meas_noise_mw}


def _number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def parse_ambient(spec) -> Ambient | None:
    """The scenario format's ``"ambient"``: absent, null or false (off), true (the defaults),
    or an object of ``AMBIENT_FIELDS`` (the rest default)."""
    if spec is None or spec is False:
        return None
    if spec is True:
        return Ambient()
    if not isinstance(spec, dict):
        raise AmbientError(f"ambient must be true, false or an object, got {spec!r}")
    unknown = sorted(set(spec) - set(AMBIENT_FIELDS))
    if unknown:
        raise AmbientError(f"unknown ambient fields {unknown}; known: {list(AMBIENT_FIELDS)}")
    fields = dict(spec)
    if "buses" in fields:
        buses = fields["buses"]
        if not isinstance(buses, list | tuple) or not all(
                isinstance(b, int) and not isinstance(b, bool) for b in buses):
            raise AmbientError(f"ambient buses must list bus numbers, got {buses!r}")
        fields["buses"] = tuple(buses)
    return Ambient(**fields)


class AmbientSource:
    """The random processes of one plant: the OU states and the present measurement noise.

    ``restart`` goes back to the seed's first draw (a plant reset); ``advance`` is called at
    the end of every plant step and returns True when the processes moved on (every
    ``HOLD_S``; ``state`` then holds the new relative load deviations [P, Q per bus], in force
    from that instant: for the measurement taken there and the steps that follow).
    """

    def __init__(self, ambient: Ambient, dt: float) -> None:
        self.ambient = ambient
        n = len(ambient.buses)
        self.every = max(1, round(HOLD_S / dt))
        self.decay = math.exp(-self.every * dt / ambient.tau_s)
        self.gain = ambient.load_std * math.sqrt(1.0 - self.decay ** 2)
        self.state = np.zeros(2 * n)
        self._block = np.zeros((BLOCK_DRAWS, 2 * n + 1))
        self.meas_noise_pu = 0.0
        """The present noise on the add-on's P78 input (pu on 100 MVA)."""
        self.restart()

    def restart(self) -> None:
        self._rng = np.random.Generator(np.random.PCG64(self.ambient.seed))
        # start in the stationary distribution: the grid was not quiet before t = 0
        self.state[:] = self.ambient.load_std * self._rng.standard_normal(self.state.size)
        self._row = BLOCK_DRAWS
        self._step = 0
        self.meas_noise_pu = 0.0

    def steps_to_update(self) -> int:
        """Steps that can end (``skip``) before the one whose end moves the processes."""
        return self.every - 1 - self._step % self.every

    def skip(self, steps: int) -> None:
        """Count ``steps`` without an update (``steps_to_update`` of them at most)."""
        self._step += steps

    def advance(self) -> bool:
        self._step += 1
        if self._step % self.every:
            return False
        if self._row == BLOCK_DRAWS:
            self._rng.standard_normal(out=self._block)
            self._row = 0
        draw = self._block[self._row]
        self._row += 1
        ou_step(self.state, draw, self.decay, self.gain)
        self.meas_noise_pu = self.ambient.meas_noise_mw / 100.0 * draw[-1]
        return True


@njit(cache=True, nogil=True)
def ou_step(state: np.ndarray, draw: np.ndarray, decay: float, gain: float) -> None:
    """Exact discretisation of dx = -x/tau dt + sigma sqrt(2/tau) dW over one hold."""
    for i in range(state.shape[0]):
        state[i] = decay * state[i] + gain * draw[i]


@njit(cache=True, nogil=True)
def perturbed_network(Zc: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                      base_p: np.ndarray, base_q: np.ndarray, deviation: np.ndarray,
                      work: np.ndarray, out: np.ndarray) -> None:
    """out = Zc of the network with shunt admittances Delta Y_j added at bus rows ``rows``
    (one or two: the system's loads are at buses 7 and 9).

    Delta Y_j = base_p[j] deviation[2j] - 1j base_q[j] deviation[2j+1] (the loads'
    G0 = P0/|V0|^2 and B0 = Q0/|V0|^2 times their relative deviations). ``cols[j]`` is the
    column of a unit injection at ``rows[j]``. Woodbury: Z' = Z - Z_b W Z_b^T rows with
    W = (I + D Z_bb)^-1 D, solved in closed form. ``work`` is complex (n, 2n + 1).
    """
    n = rows.shape[0]
    for j in range(n):
        dy = base_p[j] * deviation[2 * j] - 1j * base_q[j] * deviation[2 * j + 1]
        for k in range(n):
            work[j, k] = (1.0 if j == k else 0.0) + dy * Zc[rows[j], cols[k]]  # S = I + D Zbb
        work[j, n] = dy
    # W = S^-1 D into work[:, n + 1 : 2n + 1]
    if n == 1:
        work[0, 2] = work[0, 1] / work[0, 0]
    else:
        det = work[0, 0] * work[1, 1] - work[0, 1] * work[1, 0]
        d0 = work[0, 2] / det
        d1 = work[1, 2] / det
        w00, w01, w10, w11 = work[1, 1] * d0, -work[0, 1] * d1, -work[1, 0] * d0, work[0, 0] * d1
        work[0, 3], work[0, 4], work[1, 3], work[1, 4] = w00, w01, w10, w11
    n_rows, n_cols = Zc.shape
    for c in range(n_cols):
        for i in range(n_rows):
            acc = Zc[i, c]
            for j in range(n):
                t = 0.0j  # (W Z[rows, c])_j
                for k in range(n):
                    t += work[j, n + 1 + k] * Zc[rows[k], c]
                acc -= Zc[i, cols[j]] * t
            out[i, c] = acc

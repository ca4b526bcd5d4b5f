"""Laws for the tests: a gain that fails on purpose at chosen samples."""

import math
import time


class Faulty:
    """u = k * y, but samples in ``raising`` raise, in ``nan`` return NaN and in ``slow``
    take ``slow_ms`` first (sample numbers from 1)."""

    def __init__(self, k: float, raising, nan, slow, slow_ms: float) -> None:
        self.k, self.raising, self.nan, self.slow = k, set(raising), set(nan), set(slow)
        self.slow_ms = slow_ms
        self.n = 0
        self.resets = 0

    def step(self, y, y_ref, u_applied, measurement):
        self.n += 1
        if self.n in self.raising:
            raise RuntimeError(f"sample {self.n} fails on purpose")
        if self.n in self.nan:
            return math.nan
        if self.n in self.slow:
            time.sleep(self.slow_ms / 1e3)
        return self.k * (y - y_ref) + 0.01 * len(measurement)

    def reset(self):
        self.resets += 1
        self.n = 0


def make(k: float = 1.0, raising=(), nan=(), slow=(), slow_ms: float = 10.0) -> Faulty:
    return Faulty(float(k), raising, nan, slow, float(slow_ms))


def bursts(k: float = 1.0) -> Faulty:
    """Five raising samples from 11, five NaN from 31, five slow (10 ms) from 51."""
    return Faulty(float(k), range(11, 16), range(31, 36), range(51, 56), 10.0)


NOT_A_FACTORY = 3

"""An example damping law for ``--law examples/gain_law.py:make``: a washed-out proportional
feedback of the tie-line power's deviation onto the UPFC's add-on input."""

import math


class WashedOutGain:
    """u = k * (y - y_ref) through a washout (time constant t_w): the steady deviation of P78
    is the PI controls' business, the swings are the law's."""

    limits = (-0.55, 0.55)

    def __init__(self, k: float, t_w: float, ts: float = 0.02) -> None:
        self.k, self.a = k, math.exp(-ts / t_w)
        self.reset()

    def reset(self) -> None:
        self.x_last = None
        self.w = 0.0

    def step(self, y: float, y_ref: float, u_applied: float, measurement) -> float:
        x = y - y_ref
        self.w = self.a * (self.w + x - (x if self.x_last is None else self.x_last))
        self.x_last = x
        return self.k * self.w

    def diagnostics(self) -> dict[str, float]:
        return {"washout_state": self.w}


def make(k: float = 1.0, t_w: float = 3.0) -> WashedOutGain:
    return WashedOutGain(float(k), float(t_w))

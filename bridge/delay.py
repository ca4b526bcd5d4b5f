"""Transport delays on the measurement and control paths, counted in plant steps so that they
are deterministic.

The emulator (lockstep and real time) and the batch runner pass every control through one of
these before it reaches the plant, and every published measurement through another: an item
sent at step k arrives at step k + delay (+ a seeded random jitter of up to ``jitter_steps``),
never before one sent earlier (a link keeps its order). The identifier sees the plant input
the delayed measurement carries, as it was then.

Loss is seeded too, so that a lossy lockstep run equals the lossy batch run: an item pushed
is lost with probability ``loss``, drawn from a stream of its own (the kept items' jitter is
the lossless line's), and the receiver holds what it had (``held``): the plant its previous
control, the law the last measurement that arrived.
"""

import random
from collections import deque
from dataclasses import dataclass, field


@dataclass(kw_only=True)
class DelayOptions:
    """The emulator's added delays (in plant seconds) and losses of both paths (each field
    named as its flag)."""

    delay: float = 0.0
    """Added transport delay of each control."""
    delay_jitter: float = 0.0
    delay_seed: int = 1
    """The seed of both paths' jitter and loss (the measurements': ``delay_seed + 1``)."""
    meas_delay: float = 0.0
    """Added transport delay of each published measurement."""
    meas_delay_jitter: float = 0.0
    loss: float = 0.0
    """Probability that a control is lost on its way."""
    meas_loss: float = 0.0
    """Probability that a published measurement is lost on its way."""

    def lines(self, dt: float) -> tuple["DelayLine", "DelayLine"]:
        """(control line, measurement line) for a plant stepping at ``dt``."""
        return (DelayLine.of_seconds(self.delay, self.delay_jitter, dt, self.delay_seed,
                                     self.loss),
                DelayLine.of_seconds(self.meas_delay, self.meas_delay_jitter, dt,
                                     self.delay_seed + 1, self.meas_loss))

    def report(self, control: "DelayLine", measurement: "DelayLine") -> dict:
        """Both paths' settings and what their lines dropped (stats file, run.json)."""
        return {"control_delay": {"delay_s": self.delay, "jitter_s": self.delay_jitter,
                                  "loss": self.loss, "dropped": control.dropped},
                "measurement_delay": {"delay_s": self.meas_delay,
                                      "jitter_s": self.meas_delay_jitter,
                                      "loss": self.meas_loss, "dropped": measurement.dropped}}


@dataclass
class DelayLine:
    delay_steps: int = 0
    jitter_steps: int = 0
    seed: int = 1
    loss: float = 0.0
    """Probability that a pushed item is lost."""
    dropped: int = field(default=0, init=False)
    """Items lost so far."""
    _pending: deque = field(default_factory=deque, init=False, repr=False)
    _rng: random.Random = field(init=False, repr=False)
    _loss_rng: random.Random = field(init=False, repr=False)
    _held: object = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("delay_steps", "jitter_steps"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"{name} must be a non-negative whole number of steps, "
                                 f"got {value!r}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss must lie in [0, 1) (a probability: 0.01 is 1 %), "
                             f"got {self.loss}")
        self._rng = random.Random(self.seed)
        self._loss_rng = random.Random(f"{self.seed}/loss")

    @classmethod
    def of_seconds(cls, delay_s: float, jitter_s: float, dt: float, seed: int = 1,
                   loss: float = 0.0) -> "DelayLine":
        """Delay and jitter given in plant seconds, rounded to whole steps of ``dt``."""
        for name, value in (("delay", delay_s), ("jitter", jitter_s)):
            if not (value >= 0.0 and value < 60.0):
                raise ValueError(f"{name} must lie in [0, 60) s, got {value}")
        return cls(round(delay_s / dt), round(jitter_s / dt), seed, loss)

    def push(self, step: int, item: object) -> bool:
        """An item (a control, a measurement) sent at ``step``; False: it was lost (its
        jitter drawn all the same, so that the kept items' is the lossless line's)."""
        due = step + self.delay_steps
        if self.jitter_steps:
            due += self._rng.randint(0, self.jitter_steps)
        if self.loss and self._loss_rng.random() < self.loss:
            self.dropped += 1
            return False
        if self._pending:
            due = max(due, self._pending[-1][0])
        self._pending.append((due, item))
        return True

    def due(self, step: int):
        """The newest item arrived by ``step`` (None: nothing new)."""
        item = None
        while self._pending and self._pending[0][0] <= step:
            item = self._pending.popleft()[1]
        return item

    @property
    def next_due(self) -> int | None:
        """The step the oldest item in flight arrives at (None: nothing in flight)."""
        return self._pending[0][0] if self._pending else None

    def held(self, step: int, before: object):
        """The newest item arrived by ``step``, held until the next one; ``before`` until the
        first arrives (what the receiver had seen before the run)."""
        item = self.due(step)
        if item is not None:
            self._held = item
        return before if self._held is None else self._held

    def clear(self) -> None:
        """Drop what is in flight (the watchdog took the add-on out)."""
        self._pending.clear()

"""Transport delays on the measurement and control paths, counted in plant steps so that they
are deterministic.

The emulator (lockstep and real time) and the batch runner pass every control through one of
these before it reaches the plant, and every published measurement through another: an item
sent at step k arrives at step k + delay (+ a seeded random jitter of up to ``jitter_steps``),
never before one sent earlier (a link keeps its order). The identifier sees the plant input
the delayed measurement carries, as it was then.
"""

import random
from collections import deque
from dataclasses import dataclass, field


@dataclass(kw_only=True)
class DelayOptions:
    """The emulator's added delays of both paths, in plant seconds (each field named as its
    flag)."""

    delay: float = 0.0
    """Added transport delay of each control."""
    delay_jitter: float = 0.0
    delay_seed: int = 1
    """The seed of both paths' jitter (the measurements': ``delay_seed + 1``)."""
    meas_delay: float = 0.0
    """Added transport delay of each published measurement."""
    meas_delay_jitter: float = 0.0


@dataclass
class DelayLine:
    delay_steps: int = 0
    jitter_steps: int = 0
    seed: int = 1
    _pending: deque = field(default_factory=deque, init=False, repr=False)
    _rng: random.Random = field(init=False, repr=False)
    _held: object = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("delay_steps", "jitter_steps"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"{name} must be a non-negative whole number of steps, "
                                 f"got {value!r}")
        self._rng = random.Random(self.seed)

    @classmethod
    def of_seconds(cls, delay_s: float, jitter_s: float, dt: float, seed: int = 1
                   ) -> "DelayLine":
        """Delay and jitter given in plant seconds, rounded to whole steps of ``dt``."""
        for name, value in (("delay", delay_s), ("jitter", jitter_s)):
            if not (value >= 0.0 and value < 60.0):
                raise ValueError(f"{name} must lie in [0, 60) s, got {value}")
        return cls(round(delay_s / dt), round(jitter_s / dt), seed)

    def push(self, step: int, item: object) -> None:
        """An item (a control, a measurement) sent at ``step``."""
        due = step + self.delay_steps
        if self.jitter_steps:
            due += self._rng.randint(0, self.jitter_steps)
        if self._pending:
            due = max(due, self._pending[-1][0])
        self._pending.append((due, item))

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

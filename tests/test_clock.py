"""The pacing clock's grid arithmetic (no timing measured here)."""

import pytest

from bridge.clock import PacingClock, phase_shift_ns

MS = 1_000_000
TS = 20 * MS
TOLERANCE = MS * 3 // 10


@pytest.mark.parametrize(("offset", "shift"), [
    (0, 0),                     # on the grid
    (MS // 10, 0),              # within tolerance, later
    (-MS // 10, 0),             # within tolerance, earlier
    (3 * TS, 0),                # whole periods later: still on the grid
    (6 * MS, 6 * MS),           # the emulator re-anchored 6 steps: follow it
    (-6 * MS, 14 * MS),         # earlier: the grid moves later, to the next such instant
    (TS - MS // 10, 0),         # a hair before the next period's instant
    (2 * TS + 7 * MS, 7 * MS),  # modulo the period
])
def test_phase_shift_moves_the_grid_later_onto_the_peers_instants(offset, shift):
    expected = 1_000 * TS
    assert phase_shift_ns(expected + offset, expected, TS, TOLERANCE) == shift
    if shift:
        assert (expected + shift - (expected + offset)) % TS == 0  # on the instant again


def test_shift_and_reanchor_move_the_deadlines():
    clock = PacingClock(0.02)
    clock.start(at_ns=5 * TS)
    assert clock.deadline_ns(3) == 8 * TS
    clock.shift(7 * MS)
    assert clock.deadline_ns(3) == 8 * TS + 7 * MS
    clock.reanchor(2)
    assert clock.k == 2 and clock.deadline_ns() == 7 * TS + 7 * MS

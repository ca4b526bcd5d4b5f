"""Shared fixtures: the design test vectors shipped with the tests (tests/data: the pole-shift
vectors of docs/CONTROLLER-SPEC.md section 11)."""

import json
import os
import socket
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from bridge.floor import FLOOR_FILE_ENV

DATA = Path(__file__).parent / "data"


@pytest.fixture(autouse=True, scope="session")
def _platform_floor_in_a_temporary_file(tmp_path_factory) -> None:
    """The processes the tests start read (and a first real-time run records,
    bridge.floor.first_floor) this machine's platform floor in a temporary file, never in the
    home folder's cache; a test of its own points FLOOR_FILE_ENV elsewhere."""
    os.environ.setdefault(FLOOR_FILE_ENV, str(tmp_path_factory.mktemp("floor")
                                              / "platform-floor.json"))


@pytest.fixture(scope="session")
def pole_shift_cases() -> list[dict]:
    return json.loads((DATA / "pole_shift_vectors.json").read_text())["cases"]


def match_roots(actual: np.ndarray, expected: np.ndarray) -> float:
    """Largest distance from each expected root to a distinct nearest actual root."""
    remaining = list(np.asarray(actual, dtype=complex))
    worst = 0.0
    for target in np.asarray(expected, dtype=complex):
        distances = [abs(r - target) for r in remaining]
        k = int(np.argmin(distances))
        worst = max(worst, distances[k])
        remaining.pop(k)
    return worst


def closed_loop_polynomial(a, b, f, g) -> np.ndarray:
    """T = A F + B G, coefficients of q^0, q^-1, ... (independent of the kernels)."""
    A = np.r_[1.0, a]
    B = np.r_[0.0, b]
    AF = np.convolve(A, np.r_[1.0, f])
    BG = np.convolve(B, g)
    T = np.zeros(max(AF.size, BG.size))
    T[: AF.size] += AF
    T[: BG.size] += BG
    return T


def poly_roots_with_exact_zeros(T: np.ndarray) -> np.ndarray:
    """Roots of z^deg T(z^-1), trailing |T_k| <= 1e-12 max|T| taken as exact zeros
    (docs/CONTROLLER-SPEC.md 8)."""
    T = np.asarray(T, dtype=float)
    k = T.size
    while k > 1 and abs(T[k - 1]) <= 1e-12 * np.max(np.abs(T)):
        k -= 1
    return np.r_[np.roots(T[:k]), np.zeros(T.size - k)]


# CI runs a fixed, reproducible set of examples; local runs keep exploring new ones.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


def lockstep_equals_batch(tmp_path: Path, spec: str, params: dict[str, float],
                          acts_above: float) -> None:
    """``--law spec`` with ``params`` as the controller process in a 2 s lockstep run of I-A
    and the same law in batch: P78 and u bit for bit, and u beyond ``acts_above`` (the law
    acted)."""
    from bridge.run_folder import read_trajectory
    from controller.laws import guarded
    from emulator.scenarios import builtin
    from tools.drivers.batch import simulate
    from tools.drivers.pair import run_pair

    flags = [f for key, value in params.items() for f in ("--law-param", f"{key}={value}")]
    assert run_pair("I-A", 2.0, tmp_path, mode="lockstep",
                    extra_controller=["--law", spec, *flags]) == 0
    trajectory = read_trajectory(tmp_path)
    batch = simulate(builtin("I-A"), "pi", duration=2.0, law=guarded(spec, params))
    assert trajectory.data.shape[0] == batch.data.shape[0] == 2000
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    np.testing.assert_array_equal(trajectory.column("u"), batch.column("delta_m_se"))
    assert np.abs(batch.column("delta_m_se")).max() > acts_above, "the law acted"


def run_args(**given):
    """``upfc-hil run``'s parsed flags (its defaults) with ``given`` set."""
    from tools.cli import build_parser

    args = build_parser().parse_args(["run"])
    for key, value in given.items():
        setattr(args, key, value)
    return args


def _ipv6_loopback() -> bool:
    """Whether this machine can bind ::1 (some containers have no IPv6 at all)."""
    if not socket.has_ipv6:
        return False
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as s:
            s.bind(("::1", 0))
    except OSError:
        return False
    return True


needs_ipv6 = pytest.mark.skipif(not _ipv6_loopback(),
                                reason="no IPv6 loopback (::1) on this machine")

"""A conventional power-oscillation damper (POD), the industry's fixed baseline: a washout, two
identical lead-lag stages and a gain on the tie-line power's deviation, limited to +-u_max and
discretised at the sample time by the bilinear transform. ``--law pod`` (``controller.laws``);
its parameters are data: ``controller/data/pod_condition_II.json``, made by ``upfc-hil study
tune-pod`` (the residue method on the linearised plant).

Each first-order section runs in transposed direct form II (y = b0 x + s, then s = b1 x - a1 y),
whose state-space form (``pod_state_space``) is what the tuning analyses: a test checks the two
give the same sequence."""

import json
from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from bridge.wire import SAMPLE_TIME_S

POD_FILE = "pod_condition_II.json"
POD_KIND = "upfc-hil-pod"
N_SECTIONS = 3
"""The washout and the two lead-lag stages."""


@dataclass(frozen=True)
class PodParams:
    k: float
    """Gain (pu of the add-on input per pu of P78 deviation)."""
    t_w: float
    """Washout time constant (s)."""
    t1: float
    """Lead-lag numerator time constant (s), both stages."""
    t2: float
    """Lead-lag denominator time constant (s), both stages."""
    u_max: float = 0.55
    ts: float = SAMPLE_TIME_S

    def __post_init__(self) -> None:
        for name in ("t_w", "t1", "t2", "u_max", "ts"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"POD parameter {name} must be a positive number, got "
                                 f"{value!r}")
        if not np.isfinite(self.k):
            raise ValueError(f"POD gain k must be finite, got {self.k!r}")


def section_coefficients(p: PodParams) -> np.ndarray:
    """(b0, b1, a1) of each section by the bilinear transform: washout, lead-lag, lead-lag."""
    c = 2.0 / p.ts
    wash = (c * p.t_w / (1 + c * p.t_w), -c * p.t_w / (1 + c * p.t_w),
            (1 - c * p.t_w) / (1 + c * p.t_w))
    lead = ((1 + c * p.t1) / (1 + c * p.t2), (1 - c * p.t1) / (1 + c * p.t2),
            (1 - c * p.t2) / (1 + c * p.t2))
    return np.array([wash, lead, lead])


@njit(cache=True)
def pod_step(coef: np.ndarray, state: np.ndarray, x: float, k: float, u_max: float) -> float:
    """One sample: the sections in cascade on ``x``, times ``k``, within +-u_max."""
    for i in range(coef.shape[0]):
        b0, b1, a1 = coef[i, 0], coef[i, 1], coef[i, 2]
        y = b0 * x + state[i]
        state[i] = b1 * x - a1 * y
        x = y
    u = k * x
    return min(max(u, -u_max), u_max)


def pod_state_space(p: PodParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B, C, D) of the discrete POD (without its limit): z' = A z + B x, u = C z + D x."""
    coef = section_coefficients(p)
    n = coef.shape[0]
    A, B, C, D = np.zeros((n, n)), np.zeros(n), np.zeros(n), 1.0
    # section i's input is the output of section i - 1: y_i = b0_i y_{i-1} + s_i
    for i, (b0, b1, a1) in enumerate(coef):
        # y_i = D_i * x + sum_j<i (...) s_j + s_i, built up in C (row of the output so far)
        row_in = C.copy()  # y_{i-1} = row_in @ s + D * x
        A[i] = (b1 - a1 * b0) * row_in
        A[i, i] -= a1
        B[i] = (b1 - a1 * b0) * D
        C = b0 * row_in
        C[i] += 1.0
        D = b0 * D
    return A, B, p.k * C, p.k * D


class LeadLagPod:
    """The POD as a law (``controller.laws.Law``)."""

    def __init__(self, params: PodParams) -> None:
        self.params = params
        self.limits = (-params.u_max, params.u_max)
        self._coef = section_coefficients(params)
        self._state = np.zeros(N_SECTIONS)
        self._u = 0.0

    def step(self, y: float, y_ref: float, u_applied: float, measurement: np.ndarray) -> float:
        p = self.params
        self._u = pod_step(self._coef, self._state, y - y_ref, p.k, p.u_max)
        return self._u

    def reset(self) -> None:
        self._state[:] = 0.0
        self._u = 0.0

    def diagnostics(self) -> dict[str, float]:
        return {"washout_state": float(self._state[0]), "u": self._u}

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The law's small-signal form at Ts (``controller.laws.Law``): ``pod_state_space``."""
        return pod_state_space(self.params)


def warm_up() -> None:
    """Compile or load the POD's kernel (before a paced process says it is ready)."""
    LeadLagPod(PodParams(k=0.0, t_w=1.0, t1=1.0, t2=1.0)).step(0.0, 0.0, 0.0, np.empty(0))


def save_params(params: PodParams, path: Path, **made: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"kind": POD_KIND, "params": asdict(params), **made},
                               indent=2) + "\n")
    return path


def load_params(path: Path | None = None) -> PodParams:
    """The POD's parameters from a tune-pod file (default: the packaged condition-II one)."""
    try:
        text = (path.read_text() if path is not None else
                resources.files("controller").joinpath("data", POD_FILE).read_text())
        spec = json.loads(text)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read POD parameters from {path or POD_FILE}: {exc}") from None
    if not isinstance(spec, dict) or spec.get("kind") != POD_KIND:
        raise ValueError(f"{path or POD_FILE}: not a POD parameter file (kind {POD_KIND})")
    known = {f.name for f in fields(PodParams)}
    return PodParams(**{k: v for k, v in spec["params"].items() if k in known})


def make(file: str | None = None, **overrides: float) -> LeadLagPod:
    """``--law pod``: the packaged parameters, or ``file``'s, with ``overrides`` (k, t_w, t1,
    t2, u_max) on top."""
    base = load_params(None if file is None else Path(file))
    unknown = set(overrides) - {f.name for f in fields(PodParams)}
    if unknown:
        raise TypeError(f"unknown POD parameters {sorted(unknown)}")
    return LeadLagPod(PodParams(**{**asdict(base), **overrides}))

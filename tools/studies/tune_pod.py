"""``upfc-hil study tune-pod``: the lead-lag POD tuned by the residue method on the linearised
plant, as a utility would tune one.

1. Linearise the plant under ``pi`` with the add-on input u at the condition's operating point:
   x' = A x + B u, and the add-on's input y = P78 deviation = C x + D u.
2. The inter-area mode lambda (the lowest electromechanical mode) and its residue from u to
   y, R = (C v)(w B) (v, w: its right and left eigenvectors).
3. Phase compensation: the two lead-lag stages give together the angle that turns R G(lambda)
   to 180 degrees (the eigenvalue moves straight left), after the washout's lead and the
   sample-and-hold's lag (Ts / 2); a compensation beyond 120 degrees flips the gain's sign
   instead.
4. The gain: the smallest |k| whose closed loop (the plant discretised at Ts with a zero-order
   hold, the POD as its kernel runs, the measurement taken before each new control as the
   drivers take it) damps the inter-area mode by at least the target, every other
   eigenvalue inside the unit circle (but the angle reference's z = 1). The mode is followed
   continuously as k grows.
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from bridge.wire import SAMPLE_TIME_S
from controller.pod import PodParams, pod_state_space
from emulator.scenarios import CONDITIONS
from tools.analysis.closed_loop import (
    LEAST_DAMPED,
    closed_loop,
    discrete_plant,
    linearise,
    linearise_case,
    open_radius,
    residue,
    spectral_radius,
)

DEFAULT_TARGET = 0.15
"""The issue's target: inter-area damping of at least 15 % at condition II, by eigenvalues."""
WASHOUT_S = 10.0
MAX_STAGE_DEG = 60.0
GAINS = np.logspace(-3, 1.5, 300)
SMALL_RESIDUE = 0.01
"""A residue below this (a frequency signal's, in pu of 60 Hz) stretches the gains searched
by SMALL_RESIDUE / |R|: the same loop gains, reached through a weaker input. The Kundur
plant's residue to P78 (0.085) searches GAINS as they are."""
OWN_RADIUS_SLACK = 1e-6
"""How far past the plant's own spectral radius (when that is beyond 1) a loop may move an
eigenvalue and count as stable: the eigenvalue solver's scatter there is 1e-10 (measured on
the 68-bus case), 1e-6 in |z| at Ts = 20 ms is 5e-5 1/s."""


@dataclass(frozen=True)
class TunePodResult:
    """The tuned POD and what its eigenvalues say; its fields but ``params`` are what
    pod.json keeps beside the parameters (``controller.pod.save_params``)."""

    condition: str
    """The Kundur plant's condition, or the case, its UPFC's branch and the signal."""
    target_damping: float
    target_met: bool
    params: PodParams
    open_loop: dict
    """The inter-area mode under pi: freq_hz, damping_ratio, participants."""
    residue: dict
    compensation_deg: float
    gain_sign: float
    closed_loop: dict
    """The mode with the POD: freq_hz, damping_ratio, max_abs_z."""
    gain_trace: list[dict]
    wall_s: float


def lead_lag(phase_rad: float, omega: float) -> tuple[float, float]:
    """(T1, T2) of one stage giving ``phase_rad`` at ``omega`` (its maximum there)."""
    s = math.sin(phase_rad)
    alpha = (1 - s) / (1 + s)
    t1 = 1.0 / (omega * math.sqrt(alpha))
    return t1, alpha * t1


def _follow(z: np.ndarray, previous: complex, ts: float) -> complex:
    s = np.log(z.astype(complex)) / ts
    s = s[s.imag > 0]
    return complex(s[np.argmin(np.abs(s - previous))])


def _damping(s: complex) -> float:
    return -s.real / abs(s)


def tune_pod(condition: str = "II", target: float = DEFAULT_TARGET, ts: float = SAMPLE_TIME_S,
             t_w: float = WASHOUT_S, u_max: float = 0.55) -> TunePodResult:
    """The tuned POD's parameters on the Kundur plant at a condition and what its
    eigenvalues say (``DEFAULT_TARGET``)."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; conditions: {list(CONDITIONS)}")
    started = time.perf_counter()
    return tuned(linearise(condition), condition, target, ts, t_w, u_max, started)


def tune_pod_on_case(case: str, upfc: str, signal: str | None = None,
                     mode: str = LEAST_DAMPED, target: float = DEFAULT_TARGET,
                     ts: float = SAMPLE_TIME_S, t_w: float = WASHOUT_S, u_max: float = 0.55
                     ) -> TunePodResult:
    """The POD tuned the same way on a case with a UPFC on branch ``upfc``, its input the
    declared ``signal``, for the mode ``pick_mode`` picks (default: the least damped
    inter-area mode)."""
    started = time.perf_counter()
    lin = linearise_case(case, upfc, signal, mode)
    return tuned(lin, lin["label"], target, ts, t_w, u_max, started)


def tuned(lin: dict, label: str, target: float, ts: float, t_w: float, u_max: float,
          started: float) -> TunePodResult:
    """Steps 2-4 of the module docstring on a linearised plant. With an eigenvalue of its
    own outside the unit circle at Ts (the 68-bus case's slow real mode), a loop counts as
    stable while it moves nothing beyond that radius (``open_radius``, ``OWN_RADIUS_SLACK``)."""
    lam = lin["mode"].eigenvalue
    omega = abs(lam.imag)
    r = residue(lin)
    washout_phase = math.atan2(1.0, omega * t_w)
    needed = math.pi - math.atan2(r.imag, r.real) - washout_phase + omega * ts / 2
    needed = math.atan2(math.sin(needed), math.cos(needed))
    sign = 1.0
    if abs(needed) > math.radians(2 * MAX_STAGE_DEG):
        sign = -1.0
        needed -= math.copysign(math.pi, needed)
    t1, t2 = lead_lag(needed / 2, omega)
    discrete = discrete_plant(lin, ts)
    own = open_radius(lin, ts)
    bound = 1.0 if own < 1.0 else own + OWN_RADIUS_SLACK
    mode = lam
    trace = []
    for k in GAINS * max(1.0, SMALL_RESIDUE / abs(r)):
        p = PodParams(k=sign * float(k), t_w=t_w, t1=t1, t2=t2, u_max=u_max, ts=ts)
        z = closed_loop(lin, discrete, pod_state_space(p))
        mode = _follow(z, mode, ts)
        radius = spectral_radius(z)
        trace.append({"k": p.k, "damping_ratio": _damping(mode), "freq_hz": mode.imag
                      / (2 * math.pi), "stable": radius < bound, "max_abs_z": radius})
    stable = [t for t in trace if t["stable"]]
    if not stable:
        raise ValueError(f"{label}: no gain of the lead-lag keeps the loop stable")
    reaching = [t for t in stable if t["damping_ratio"] >= target]
    # the smallest gain that reaches the target, else the best stable damping there is
    pick = reaching[0] if reaching else max(stable, key=lambda t: t["damping_ratio"])
    params = PodParams(k=pick["k"], t_w=t_w, t1=t1, t2=t2, u_max=u_max, ts=ts)
    open_mode = lin["mode"]
    return TunePodResult(
        condition=label, target_damping=target, target_met=bool(reaching), params=params,
        open_loop={"freq_hz": open_mode.freq_hz, "damping_ratio": open_mode.damping_ratio,
                   "participants": list(open_mode.participants)},
        residue={"magnitude": abs(r), "angle_deg": math.degrees(math.atan2(r.imag, r.real))},
        compensation_deg=math.degrees(needed), gain_sign=sign,
        closed_loop={k: pick[k] for k in ("freq_hz", "damping_ratio", "max_abs_z")},
        gain_trace=trace[::10], wall_s=time.perf_counter() - started)

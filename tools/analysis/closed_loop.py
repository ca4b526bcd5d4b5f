"""The plant linearised with the add-on input, discretised at the control's sample time and
closed with a damping law in state-space form: the eigenvalues behind the POD's tuning
(``tools.studies.tune_pod``) and behind Table II's check of each law at its end-of-run design
against the ringdown (``tools.studies.table2``)."""

from functools import cache

import numpy as np

from bridge.settings import PLANT_WITH_ADDON
from emulator import dynamics as dyn
from emulator.modes import electromechanical_modes, jacobian
from emulator.scenarios import CONDITIONS
from emulator.two_area import TwoAreaPlant


@cache
def linearise(condition: str = "II", dt: float = 1e-3) -> dict:
    """A, B, C, D of the plant under pi with the add-on input, and its inter-area mode (kept
    per condition: a study linearises each once per process)."""
    plant = TwoAreaPlant(CONDITIONS[condition], PLANT_WITH_ADDON, dt)
    x0 = plant.x0.copy()
    A = jacobian(lambda x: plant.f(x, 0.0), x0)
    du = 1e-4
    B = (plant.f(x0, du) - plant.f(x0, -du)) / (2 * du)
    C = jacobian(lambda x: plant.outputs(x, 0.0)[dyn.A_P78:dyn.A_P78 + 1], x0)[0]
    D = float((plant.outputs(x0, du)[dyn.A_P78] - plant.outputs(x0, -du)[dyn.A_P78])
              / (2 * du))
    names = [g.name for g in plant.network.generators]
    modes = electromechanical_modes(A, names)
    inter_area = min(modes, key=lambda m: m.freq_hz)
    return {"A": A, "B": B, "C": C, "D": D, "mode": inter_area, "names": names,
            "label": f"condition {condition}"}


INTER_AREA_MAX_HZ = 1.0
"""Electromechanical modes below this are taken as inter-area (Kundur 1994, 12.1: inter-area
modes 0.1-1 Hz, local plant modes 0.8-2.0 Hz; the 68-bus system's four inter-area modes are
its four below 0.8 Hz, its lowest local one 1.08 Hz)."""
LEAST_DAMPED = "least-damped"


def pick_mode(modes: list, choice: str = LEAST_DAMPED):
    """The mode a damping law is tuned for: the least damped inter-area mode, or (a number,
    Hz) the electromechanical mode nearest that frequency."""
    if choice == LEAST_DAMPED:
        inter_area = [m for m in modes if m.freq_hz < INTER_AREA_MAX_HZ]
        if not inter_area:
            raise ValueError(f"no electromechanical mode below {INTER_AREA_MAX_HZ} Hz (an "
                             "inter-area mode): give --mode FREQ_HZ")
        return min(inter_area, key=lambda m: m.damping_ratio)
    try:
        hz = float(choice)
    except ValueError:
        raise ValueError(f"--mode {choice!r}: give {LEAST_DAMPED} or a frequency in Hz") \
            from None
    return min(modes, key=lambda m: abs(m.freq_hz - hz))


@cache
def linearise_case(case: str, upfc: str, signal: str | None = None,
                   mode: str = LEAST_DAMPED, load_scale: float = 1.0) -> dict:
    """As ``linearise`` for a case with a UPFC on branch ``upfc`` (at the operating point
    ``emulator.case.scaled_case`` makes of ``load_scale``): A, B (its add-on input delta
    m_se), C and D of the declared ``signal`` (``emulator.signals``; a frequency as its
    angle's rate, C A / omega_0 and C B / omega_0), the modes and the one ``pick_mode``
    picks."""
    from emulator.case import load_case, scaled_case
    from emulator.case_plant import CasePlant

    if not upfc:
        raise ValueError(f"case {case}: a damping law needs a device to act on (--upfc BRANCH)")
    plant = CasePlant(scaled_case(load_case(case), load_scale), upfc=upfc, signal=signal)
    grid = plant.grid
    x0 = grid.x0.copy()
    A = grid.state_matrix()
    du = 1e-4
    B = (grid.f(x0, u=du) - grid.f(x0, u=-du)) / (2 * du)
    C = jacobian(lambda x: np.array([plant.signal_at(x)]), x0)[0]
    D = float((plant.signal_at(x0, du) - plant.signal_at(x0, -du)) / (2 * du))
    if plant.signal.kind == "f":
        omega_0 = 2 * np.pi * plant.case.frequency_hz
        C, D = C @ A / omega_0, float(C @ B) / omega_0
    modes = grid.modes()
    return {"A": A, "B": B, "C": C, "D": D, "mode": pick_mode(modes, mode),
            "names": grid.units, "modes": modes,
            "label": f"{plant.case.name}, UPFC on {upfc}, {plant.signal.text}"}


def residue(lin: dict) -> complex:
    """The inter-area mode's residue from the add-on input to the law's input (P78)."""
    eigenvalues, right = np.linalg.eig(lin["A"])
    i = int(np.argmin(np.abs(eigenvalues - lin["mode"].eigenvalue)))
    left = np.linalg.inv(right)
    return complex((lin["C"] @ right[:, i]) * (left[i] @ lin["B"]))


def discrete_plant(lin: dict, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The plant under a zero-order hold at ``ts``: x[k+1] = Ad x[k] + Bd u[k]."""
    return _held(lin, ts)


def _held(lin: dict, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{A t}, the integral of e^{A s} B over [0, t]): one input held for t."""
    from scipy.linalg import expm

    n = lin["A"].shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = lin["A"]
    M[:n, n] = lin["B"]
    E = expm(M * t)
    return E[:n, :n], E[:n, n]


def delayed_plant(lin: dict, ts: float, delay_s: float) -> tuple:
    """The plant at ``ts`` with each control arriving ``delay_s`` = m Ts + f after its sample
    (as the emulator's ``--delay`` holds it): over a sample the input is u[k-m-1] for f,
    then u[k-m]; (Ad, Gamma of u[k-m], Gamma of u[k-m-1], m)."""
    if delay_s < 0:
        raise ValueError(f"a delay is not negative, got {delay_s}")
    m = int(delay_s // ts + 1e-9)
    f = delay_s - m * ts
    if f < 1e-12:
        Ad, Bd = discrete_plant(lin, ts)
        return Ad, Bd, np.zeros_like(Bd), m
    rest, g_rest = _held(lin, ts - f)
    first, g_first = _held(lin, f)
    return rest @ first, g_rest, rest @ g_first, m


def closed_loop(lin: dict, discrete: tuple,
                law: tuple[np.ndarray, np.ndarray, np.ndarray, float]) -> np.ndarray:
    """Eigenvalues (z) of plant + a law in state-space form at Ts (z[k+1] = Ap z + Bp y,
    u = Cp z + Dp y): y[k] = C x[k] + D times the input applied at the sample (the
    measurement before the new control, as the drivers take it), u[k] = law(y[k]) at once.
    ``discrete``: ``discrete_plant``'s, or ``delayed_plant``'s for a control delay."""
    Ad, g_now, g_before, m = (*discrete, np.zeros_like(discrete[1]), 0) \
        if len(discrete) == 2 else discrete
    Ap, Bp, Cp, Dp = law
    C, D = lin["C"], lin["D"]
    n, p = Ad.shape[0], Ap.shape[0]
    # state [x, u[k-1] .. u[k-1-m], z]; u = Cp z + Dp (C x + D u[k-1-m])
    size = n + m + 1 + p
    held = n + m  # u[k-1-m], the input applied at the sample
    u_row = np.concatenate([Dp * C, np.zeros(m), [Dp * D], Cp])
    y_row = np.concatenate([C, np.zeros(m), [D], np.zeros(p)])
    before = np.zeros(size)
    before[held] = 1.0
    now = u_row if m == 0 else np.eye(size)[n + m - 1]
    M = np.zeros((size, size))
    M[:n, :n] = Ad
    M[:n] += np.outer(g_now, now)
    M[:n] += np.outer(g_before, before)
    M[n] = u_row
    for i in range(1, m + 1):
        M[n + i, n + i - 1] = 1.0
    M[n + m + 1:, n + m + 1:] = Ap
    M[n + m + 1:] += np.outer(Bp, y_row)
    return np.linalg.eigvals(M)


def open_radius(lin: dict, ts: float) -> float:
    """The open loop's spectral radius at ``ts`` without the mode a law is tuned for (nor
    the angle reference's z = 1): what the plant does on its own that no law is asked to
    fix."""
    s = np.linalg.eigvals(lin["A"])
    others = s[np.abs(s - lin["mode"].eigenvalue) > 1e-6]
    others = others[np.abs(others - np.conj(lin["mode"].eigenvalue)) > 1e-6]
    return spectral_radius(np.exp(others * ts))


def spectral_radius(z: np.ndarray) -> float:
    """The largest |z| but the angle reference's z = 1 (no infinite bus: the machines'
    common angle is a pure integrator)."""
    return float(np.max(np.abs(z[np.abs(z - 1.0) > 1e-6])))


def inter_area(z: np.ndarray, lin: dict, ts: float) -> complex:
    """The closed loop's continuous eigenvalue (ln z / Ts) nearest the open-loop inter-area
    mode: the mode a law was designed to move."""
    s = np.log(z.astype(complex)) / ts
    s = s[s.imag > 0]
    return complex(s[np.argmin(np.abs(s - lin["mode"].eigenvalue))])


def damping_ratio(s: complex) -> float:
    return -s.real / abs(s)

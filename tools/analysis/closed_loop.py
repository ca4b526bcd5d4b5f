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
    return {"A": A, "B": B, "C": C, "D": D, "mode": inter_area, "names": names}


def residue(lin: dict) -> complex:
    """The inter-area mode's residue from the add-on input to P78."""
    eigenvalues, right = np.linalg.eig(lin["A"])
    i = int(np.argmin(np.abs(eigenvalues - lin["mode"].eigenvalue)))
    left = np.linalg.inv(right)
    return complex((lin["C"] @ right[:, i]) * (left[i] @ lin["B"]))


def discrete_plant(lin: dict, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The plant under a zero-order hold at ``ts``: x[k+1] = Ad x[k] + Bd u[k]."""
    from scipy.linalg import expm

    n = lin["A"].shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = lin["A"]
    M[:n, n] = lin["B"]
    E = expm(M * ts)
    return E[:n, :n], E[:n, n]


def closed_loop(lin: dict, discrete: tuple[np.ndarray, np.ndarray],
                law: tuple[np.ndarray, np.ndarray, np.ndarray, float]) -> np.ndarray:
    """Eigenvalues (z) of plant + a law in state-space form at Ts (z[k+1] = Ap z + Bp y,
    u = Cp z + Dp y): y[k] = C x[k] + D u[k-1] (the measurement before the new control, as
    the drivers take it), u[k] = law(y[k]) at once."""
    Ad, Bd = discrete
    Ap, Bp, Cp, Dp = law
    C, D = lin["C"], lin["D"]
    n, m = Ad.shape[0], Ap.shape[0]
    # state [x, u_prev, z]; u = Cp z + Dp (C x + D u_prev)
    u_row = np.concatenate([Dp * C, [Dp * D], Cp])
    y_row = np.concatenate([C, [D], np.zeros(m)])
    M = np.zeros((n + 1 + m, n + 1 + m))
    M[:n, :n] = Ad
    M[:n] += np.outer(Bd, u_row)
    M[n] = u_row
    M[n + 1:, n + 1:] = Ap
    M[n + 1:] += np.outer(Bp, y_row)
    return np.linalg.eigvals(M)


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

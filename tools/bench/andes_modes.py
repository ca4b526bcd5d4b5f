"""ANDES's own eigenvalue analysis of the textbook two-area system: an independent check of the
inter-area mode our linearisation finds (``upfc-hil modes textbook``: about 0.557 Hz and
-0.26 % damping with the exciters in).

The ANDES case is ``tools.bench.andes_ratio.andes_textbook`` (the same network, loads, shunts,
dispatch and Table III machines, built in memory; its power flow equals ours), with its bus-8
fault left out (a small-signal study has no event) and, for the case without exciters, its
EXST1 devices left out: GENROU's field voltage then stays at its initial value (ANDES's
``vf = vf0`` when no exciter drives it). The eigenvalues are ANDES's ``EIG`` routine's, after
``PFlow`` (EIG initialises TDS itself), loads as constant impedance (PQ ``p2z = q2z = 1``, the
paper's; set explicitly).

Parameter mapping (Table III name -> ANDES parameter = value), from ``andes_textbook``:

- GENROU (per unit on Sn = 900 MVA, Vn = 20 kV, fn = 60 Hz): ra -> ra = 0.0025, xl -> xl =
  0.2, xd -> xd = 1.8, xq -> xq = 1.7, xd' -> xd1 = 0.3, xq' -> xq1 = 0.55, xd'' = xq'' ->
  xd2 = xq2 = 0.25, Td0' -> Td10 = 8, Tq0' -> Tq10 = 0.4, Td0'' -> Td20 = 0.03, Tq0'' -> Tq20
  = 0.05 s, H -> M = 2 H = 13, 13, 12.3, 12.3 s, D = 0, S10 = S12 = 0 (no saturation: ANDES
  turns S12 = 0 into 1, so its SAT_B is 0).
- IEEE ST1A -> EXST1 (not ESST1A): TR -> TR = 0.01 s, TC -> TC = 1 s, TB -> TB = 10 s, KA ->
  KA = 50, VMAX/VMIN -> VRMAX/VRMIN = +-9; TA = 0 (Table III gives none; EIG folds the
  zero-time-constant lag into the algebraic equations), VIMAX/VIMIN = +-99 (no input limit),
  KC = 0, KF = 0 with TF = 1 s (no rate feedback: a decoupled real eigenvalue at -1/TF). EXST1
  applies its output limit to the KF path, so the +-9 never acts; no limit binds at the
  operating point either way.
- Governor and turbine -> IEEEG1: droop R -> K = 1/R = 25 (on Sn), T1 -> T1 = 0.1 s (speed
  relay, the lag of IEEEG1's lead-lag with its lead T2 = 0), T3 -> T3 = 0.25 s (gate servo,
  the valve integrator's unity feedback), rate and gate limits UO/UC, PMAX/PMIN = +-99 (none in
  Table III), turbine T4, T5, T6 -> T4 = 0.42, T5 = 4.25, T6 = 0.72 s, fractions K2, K3, K4 ->
  K1 = 0.25, K3 = 0.25, K5 = 0.5 (HP shaft after each stage), K2 = K4 = K6 = K7 = K8 = 0, T7 =
  0.05 s (unused: K7 = 0).

Participation factors come from ANDES's own eigenvectors (``EIG.N`` and ``EIG.W``, with W^T N
= I) as |w_ki n_ki|, normalised so that each mode's factors sum to 1. ANDES 2.0's
``EIG.pfactors`` are not used: ``calc_pfactor`` divides each state's column by the sum of the
mode with that column's index, so its rows (modes) do not sum to 1 (measured: 0.10 to 1.01).

Measured (ANDES 2.0.0): inter-area 0.5546 Hz, -0.53 % with EXST1 (ours 0.5566 Hz, -0.26 %),
0.5565 Hz, +1.01 % without exciters (ours 0.5591 Hz, +1.14 %); the local modes are about
0.022 Hz higher and 0.5 points less damped in ANDES, with or without governors and exciters:
the machine models differ (GENROU against our Sauer-Pai subtransient model), not the network
(the power flows agree to 5e-5 degrees).
"""

import math
from types import ModuleType
from typing import Any

import numpy as np

from emulator import dynamics as dyn
from emulator.modes import electromechanical_modes, jacobian
from emulator.two_area import TwoAreaPlant
from tools.bench.andes_ratio import INSTALL_HINT, _import_andes, andes_textbook, textbook_plant

INTER_AREA_HZ = (0.2, 0.8)
"""The band the inter-area mode is looked for in (the lowest electromechanical mode in it)."""
LOCAL_MAX_HZ = 2.5
"""Electromechanical modes above INTER_AREA_HZ and up to this are the local modes (as
``emulator.modes.electromechanical_modes``'s default band)."""
ELECTROMECHANICAL_SHARE = 0.5
"""A mode is electromechanical when at least this much of its participation is in the
machines' rotor angles and speeds."""
PARTICIPANT_SHARE = 0.2
"""Machines listed as participants: angle + speed participation at least this fraction of the
largest machine's (the rule of ``emulator.modes``, which uses the speeds alone)."""
TOP_STATES = 6
EXCITER = "EXST1"
LEFT_OUT = ("Fault",)
"""Devices of ``andes_textbook`` that a small-signal case does not take."""


def _require_andes() -> ModuleType:
    """ANDES, or an ImportError that says how to install it."""
    andes, reason = _import_andes()
    if andes is None:
        raise ImportError(reason or f"andes is not installed: {INSTALL_HINT}")
    return andes


def _leaving_out(andes: ModuleType, models: set[str]) -> ModuleType:
    """``andes`` as ``andes_textbook`` uses it, except that its systems ignore ``add`` of the
    named models: reuses the benchmark's case builder without copying it."""
    def system(*args: Any, **kwargs: Any) -> Any:
        ss = andes.System(*args, **kwargs)
        add = ss.add

        def add_unless_left_out(model: str, param_dict: dict | None = None,
                                **more: Any) -> Any:
            return None if model in models else add(model, param_dict, **more)

        ss.add = add_unless_left_out
        return ss

    proxy = ModuleType(f"{andes.__name__}_without_{'_'.join(sorted(models))}")
    proxy.System = system  # type: ignore[attr-defined]
    return proxy


def andes_system(with_exciters: bool = True) -> Any:
    """The ANDES textbook case after its power flow, loads as constant impedance, ready for
    ``EIG``."""
    andes = _require_andes()
    models = set(LEFT_OUT) | (set() if with_exciters else {EXCITER})
    ss = andes_textbook(_leaving_out(andes, models), textbook_plant())
    pq = ss.PQ.config
    pq.p2p, pq.p2i, pq.p2z = 0.0, 0.0, 1.0
    pq.q2q, pq.q2i, pq.q2z = 0.0, 0.0, 1.0
    ss.PFlow.run()
    if not ss.PFlow.converged:
        raise RuntimeError("ANDES's power flow of the textbook case did not converge")
    return ss


def _mode(eigenvalue: complex, machines: dict[str, float], states: list[tuple[str, float]],
          share: float) -> dict:
    """One mode as both sides report it: machine participants largest first."""
    largest = max(machines.values())
    participants = [g for g, p in sorted(machines.items(), key=lambda kv: -kv[1])
                    if p >= PARTICIPANT_SHARE * largest]
    return {"freq_hz": abs(eigenvalue.imag) / (2.0 * math.pi),
            "damping_ratio": -eigenvalue.real / abs(eigenvalue),
            "eigenvalue": complex(eigenvalue), "participants": participants,
            "machine_participation": machines, "top_states": states,
            "electromechanical_share": share}


def _split(modes: list[dict]) -> tuple[dict | None, list[dict]]:
    """The inter-area mode (the lowest in INTER_AREA_HZ) and the local modes above the band."""
    lo, hi = INTER_AREA_HZ
    inter = [m for m in modes if lo <= m["freq_hz"] <= hi]
    local = [m for m in modes if hi < m["freq_hz"] <= LOCAL_MAX_HZ]
    return (inter[0] if inter else None), local


def andes_modes(with_exciters: bool = True) -> dict:
    """ANDES's inter-area and local modes of the textbook system, with or without the
    exciters (field voltage constant), by its EIG routine."""
    andes = _require_andes()
    ss = andes_system(with_exciters)
    ss.TDS.config.no_tqdm = 1
    if not ss.EIG.run():
        raise RuntimeError("ANDES's eigenvalue analysis failed")
    eig = ss.EIG
    names = [str(n) for n in eig.x_name]
    where = {n: k for k, n in enumerate(names)}
    gens = [str(g) for g in ss.GENROU.idx.v]
    x_name = ss.dae.x_name
    rotor = {g: [where[x_name[ss.GENROU.delta.a[k]]], where[x_name[ss.GENROU.omega.a[k]]]]
             for k, g in enumerate(gens)}
    participation = np.abs(eig.W * eig.N).T  # [mode, state]
    participation /= participation.sum(axis=1, keepdims=True)
    modes = []
    for i, lam in enumerate(eig.mu):
        freq = lam.imag / (2.0 * math.pi)
        if not (lam.imag > 0.0 and INTER_AREA_HZ[0] <= freq <= LOCAL_MAX_HZ):
            continue
        p = participation[i]
        machines = {g: float(p[rows].sum()) for g, rows in rotor.items()}
        share = sum(machines.values())
        if share < ELECTROMECHANICAL_SHARE:
            continue
        top = [(names[k], float(p[k])) for k in np.argsort(p)[::-1][:TOP_STATES]]
        modes.append(_mode(complex(lam), machines, top, share))
    modes.sort(key=lambda m: m["freq_hz"])
    inter, local = _split(modes)
    return {"with_exciters": with_exciters, "andes_version": str(andes.__version__),
            "exciter": EXCITER if with_exciters else None, "n_states": len(eig.mu),
            "inter_area": inter, "local": local}


def our_modes(with_exciters: bool = True) -> dict:
    """Our linearisation of the same system (``TwoAreaPlant(None, "none")``, as ``upfc-hil
    modes textbook``), for the table: without exciters, the columns of the exciter states
    are zeroed outside their own rows, so no other state sees them (field voltage constant)
    and the remaining modes are those of the plant without exciters."""
    plant = TwoAreaPlant(None, "none")
    gens = [g.name for g in plant.network.generators]
    A = jacobian(plant.f, plant.x0)
    if not with_exciters:
        exciter = np.array([k * dyn.N_STATES + s for k in range(len(gens))
                            for s in (dyn.VM, dyn.XLL)])
        others = np.setdiff1d(np.arange(A.shape[0]), exciter)
        A[np.ix_(others, exciter)] = 0.0
    modes = []
    for m in electromechanical_modes(A, gens, INTER_AREA_HZ[0], LOCAL_MAX_HZ):
        mode = m.as_dict() | {"eigenvalue": complex(m.eigenvalue),
                              "participants": list(m.participants)}
        modes.append(mode)
    inter, local = _split(modes)
    return {"with_exciters": with_exciters, "inter_area": inter, "local": local}


def _row(case: str, side: str, kind: str, mode: dict | None) -> str:
    if mode is None:
        return f"  {case:<11} {side:<5} {kind:<10} {'none found':>9}"
    lam = mode["eigenvalue"]
    return (f"  {case:<11} {side:<5} {kind:<10} {mode['freq_hz']:9.4f} "
            f"{100 * mode['damping_ratio']:11.2f} {lam.real:+8.4f}{lam.imag:+8.4f}j  "
            f"{', '.join(mode['participants'])}")


def main() -> int:
    """Print ANDES's modes beside ours, with and without the exciters."""
    print("textbook two-area system, electromechanical modes: ANDES EIG against ours")
    print(f"  {'case':<11} {'side':<5} {'mode':<10} {'freq (Hz)':>9} {'damping (%)':>11} "
          f"{'eigenvalue (1/s)':>17}  participants")
    version = None
    for with_exciters in (True, False):
        case = "EXST1 in" if with_exciters else "no exciters"
        theirs, mine = andes_modes(with_exciters), our_modes(with_exciters)
        version = theirs["andes_version"]
        for side, result in (("ANDES", theirs), ("ours", mine)):
            print(_row(case, side, "inter-area", result["inter_area"]))
            for mode in result["local"]:
                print(_row(case, side, "local", mode))
        inter = theirs["inter_area"]
        if inter is not None:
            states = ", ".join(f"{n} {p:.3f}" for n, p in inter["top_states"])
            print(f"  {'':<11} ANDES inter-area, top states: {states}")
    print(f"ANDES {version}; ours: emulator.modes on TwoAreaPlant(None, 'none')")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

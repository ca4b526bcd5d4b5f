"""The UPFC on a branch: its constants and PI gains, the series node it inserts, its
injections in the power flow, its operating point and the kernel's parameter record.

One piece of code for the Kundur plant's UPFC on tie circuit 7-8a (``emulator.two_area``) and
a UPFC on any branch of a case (``emulator.grid``): the series converter sits at the branch's
from end, between the bus and a new series node that takes the branch's place there; the
shunt converter at the same bus.
"""

import functools
from dataclasses import asdict, dataclass, replace

import numpy as np

from bridge.records import make_record
from emulator import dynamics as dyn
from emulator.network import S_BASE_MVA, SERIES_NODE, Branch, Network
from emulator.power_flow import PowerFlowError, PowerFlowResult, solve_power_flow

TABLE_IV_GAINS = {"kp_p": 0.05, "ki_p": 1.0 / 0.32, "kp_q": 0.08, "ki_q": 1.0 / 0.44,
                  "kp_v": 10.0, "ki_v": 1.0 / 0.01, "kp_dc": 0.2, "ki_dc": 1.0 / 0.1}
"""The paper's Table IV PI parameters (tuned for operating condition I), read as PSCAD's PI
block (Kp + 1/(s Ti): EMTDC's PI3 adds Kp x to the integral of x over Ti) with every
quantity per unit on the UPFC's own 100 MVA (this model's base), 230 kV and 42.4 kV DC,
angles in radians: series d loop (Q error -> in-phase v_d) Kp 0.08, Ti 0.44 s; series q loop
(P error -> quadrature v_q) Kp 0.05, Ti 0.32 s; shunt AC bus (|V7| error -> m_sh) Kp 10,
Ti 0.01 s; shunt DC link (v_dc error -> delta_sh) Kp 0.2, Ti 0.1 s. docs/ARCHITECTURE.md
("PI controls") has the mapping and what these gains do to this model, measured."""
SOFT_GAINS = {"kp_p": 0.01, "ki_p": 1.0, "kp_q": 0.01, "ki_q": 2.0, "kp_v": 0.0, "ki_v": 0.2,
              "kp_dc": 0.05, "ki_dc": 1.0}
"""The gains this project chose before it read Table IV (the ``pi-soft`` setting): stable and
5.4-7.1 % inter-area damping over conditions I-IV, most of it through the DC link (a slow
DC loop lets v_dc swing with the series converter's power, and v_dc scales the shunt
converter's voltage: a reactive modulation at bus 7)."""


@dataclass(frozen=True)
class UpfcModel:
    """UPFC constants (pu on 100 MVA, v_dc on its 42.4 kV base) and PI gains (default: the
    paper's Table IV, ``TABLE_IV_GAINS``).

    Table IV: both coupling transformers 100 MVA with 0.1 pu leakage; DC link 10 mF at
    42.4 kV, so H_dc = C V_dc^2 / (2 S_base) = 0.090 s. The operating point injects ``v_q0`` in
    quadrature with V7 (a leading series voltage that raises the transfer) at the paper's
    steady-state m_se = 0.475, which fixes k_se = v_q0 / 0.475: m_se = 1 is a 0.105 pu
    injection. k_sh = 2 puts the shunt converter near m_sh = 0.48.
    """

    x_se: float = 0.1
    x_sh: float = 0.1
    v_q0: float = 0.05
    m_se0: float = 0.475
    k_sh: float = 2.0
    c_dc_f: float = 0.010
    v_dc_kv: float = 42.4
    g_loss: float = 0.001
    t_meas: float = 0.01
    kp_p: float = TABLE_IV_GAINS["kp_p"]
    ki_p: float = TABLE_IV_GAINS["ki_p"]
    kp_q: float = TABLE_IV_GAINS["kp_q"]
    ki_q: float = TABLE_IV_GAINS["ki_q"]
    kp_v: float = TABLE_IV_GAINS["kp_v"]
    ki_v: float = TABLE_IV_GAINS["ki_v"]
    kp_dc: float = TABLE_IV_GAINS["kp_dc"]
    ki_dc: float = TABLE_IV_GAINS["ki_dc"]
    m_se_max: float = 1.0
    m_sh_max: float = 1.0
    u_limit: float = 0.55
    """|delta m_se| the add-on may apply (the paper's limit)."""

    @property
    def k_se(self) -> float:
        return self.v_q0 / self.m_se0

    @property
    def h_dc(self) -> float:
        return 0.5 * self.c_dc_f * (self.v_dc_kv * 1e3) ** 2 / (S_BASE_MVA * 1e6)


def with_series_node(net: Network, branch: str, x_se: float, node: int | None = None
                     ) -> tuple[Network, int]:
    """(``net`` with the UPFC's series transformer inserted at ``branch``'s from end, the
    series node's bus number): bus --Tse (x_se)-- node --the branch-- its to bus. The branch
    keeps its name (an event that opens it opens the line beyond the converter); ``node``
    (default: one past the largest bus number) numbers the new bus."""
    try:
        br = net.branch(branch)
    except KeyError:
        raise ValueError(f"--upfc {branch}: no in-service branch of that name") from None
    if br.from_bus == br.to_bus:
        raise ValueError(f"--upfc {branch}: the branch has one bus at both ends")
    node = max(net.buses) + 1 if node is None else node
    branches = []
    for b in net.branches:
        if b.name == branch:
            branches += [Branch(f"Tse_{branch}", b.from_bus, node, 0.0, x_se),
                         replace(b, from_bus=node)]
        else:
            branches.append(b)
    return replace(net, buses=(*net.buses, node), branches=tuple(branches)), node


def upfc_injection(net: Network, upfc: UpfcModel, p_shunt: float, bus: int, node: int):
    """Current injections of the UPFC at its operating point, for the power flow: the series
    converter's ``v_q0`` in quadrature with the bus voltage (behind x_se, between ``bus`` and
    its series ``node``), the shunt converter drawing ``p_shunt`` at ``bus``."""
    r_bus = net.index(bus)
    r_node = net.index(node)
    y_se = 1.0 / (1j * upfc.x_se)

    def inject(V: np.ndarray) -> np.ndarray:
        out = np.zeros_like(V)
        unit = V[r_bus] / abs(V[r_bus])
        i_s = 1j * upfc.v_q0 * unit * y_se
        out[r_bus] -= i_s
        out[r_node] += i_s
        out[r_bus] -= np.conj(p_shunt / V[r_bus])  # the shunt converter draws the series power
        return out

    return inject


def upfc_powers(pf: PowerFlowResult, upfc: UpfcModel, bus: int, node: int, line: str
                ) -> tuple[complex, complex, float]:
    """(current into the series converter at ``bus``, S of the ``line`` at the series
    ``node``, P delivered by the series converter) at the operating point."""
    v = pf.bus_voltage(bus)
    v_se = 1j * upfc.v_q0 * v / abs(v)
    i_series = (v + v_se - pf.bus_voltage(node)) / (1j * upfc.x_se)
    s_line = pf.branch_flow(line)[0] / S_BASE_MVA
    return i_series, s_line, float((v_se * np.conj(i_series)).real)


def branch_operating_point(net: Network, upfc: UpfcModel, bus: int, node: int, line: str
                           ) -> tuple[PowerFlowResult, float]:
    """The power flow of ``net`` (with its series node) with the UPFC's injections, the
    dispatch as given (the slack takes the converters' losses); returns it and the series
    converter's real power (pu). The shunt converter's draw follows the series power (fixed
    point, as ``two_area.operating_point`` iterates it)."""
    p_shunt = 0.0
    for _ in range(30):
        pf = solve_power_flow(net, injection=upfc_injection(net, upfc, p_shunt, bus, node),
                              injection_rows=(net.index(bus), net.index(node)))
        p_se = upfc_powers(pf, upfc, bus, node, line)[2]
        p_new = p_se + upfc.g_loss
        if abs(p_new - p_shunt) < 1e-10:
            return pf, p_se
        p_shunt = p_new
    raise PowerFlowError(f"UPFC on {line}: the shunt converter's draw did not settle")


def upfc_parameters(u: UpfcModel, v_bus: complex, s_line: complex, p_se: float,
                    controls_on: bool) -> tuple[np.ndarray, np.ndarray]:
    """The UPFC's parameter record (``dynamics.UPFC_PARAMS``) and initial state at an
    operating point: the bus voltage at the converters, the line's power at the series node
    (the series loops' references) and the series converter's real power (which the shunt
    converter draws, with the losses). ``controls_on``: the Fig. 2 loops act (False: every
    injection held at the operating point's, the DC link's loop still feeding the
    capacitor)."""
    p_shunt = p_se + u.g_loss
    i_shunt = np.conj(p_shunt / v_bus)  # from the bus into the shunt converter
    rho_sh = (v_bus - 1j * u.x_sh * i_shunt) / (v_bus / abs(v_bus))
    params = dyn.UpfcParams(
        **hardware(u), present=True, series_on=controls_on, voltage_on=controls_on,
        g_loss=u.g_loss, p_ref=s_line.real, q_ref=s_line.imag, v_ref=abs(v_bus), v_dc_ref=1.0,
        kp_p=u.kp_p, ki_p=u.ki_p, kp_q=u.kp_q, ki_q=u.ki_q, kp_v=u.kp_v, ki_v=u.ki_v,
        kp_dc=u.kp_dc, ki_dc=u.ki_dc, v_d0=0.0, v_q0=u.v_q0, m_sh0=abs(rho_sh) / u.k_sh,
        delta_sh0=np.angle(rho_sh), m_se_min=0.0, m_se_max=u.m_se_max,
        m_sh_max=u.m_sh_max, u_limit=u.u_limit)
    x0 = np.zeros(dyn.N_UPFC)
    x0[dyn.U_VDC] = 1.0
    x0[[dyn.U_PM, dyn.U_QM, dyn.U_VM]] = [s_line.real, s_line.imag, abs(v_bus)]
    return make_record(dyn.UPFC_PARAMS, asdict(params)), x0


def hardware(u: UpfcModel) -> dict[str, float]:
    """The constants of the UPFC's record that hold with or without its controls."""
    return {"x_se": u.x_se, "x_sh": u.x_sh, "k_se": u.k_se, "k_sh": u.k_sh, "h_dc": u.h_dc,
            "t_meas": u.t_meas}


def absent(u: UpfcModel) -> tuple[np.ndarray, np.ndarray]:
    """The record and states of no UPFC: every loop, reference and limit 0, ``u``'s hardware
    constants kept (the series law is still evaluated), v_dc 1."""
    x0 = np.zeros(dyn.N_UPFC)
    x0[dyn.U_VDC] = 1.0
    return make_record(dyn.UPFC_PARAMS,
                       dict.fromkeys(dyn.UPFC_PARAMS.names or (), 0.0) | hardware(u)), x0


PER_RATING = ("x_se", "x_sh", "kp_p", "ki_p", "kp_q", "ki_q", "kp_v", "ki_v")
"""What falls as the rating grows (on the system base): the coupling transformers'
reactances, and so the gains of the loops that drive the injections through them."""


def scaled_to_branch(u: UpfcModel, s_line: complex, s_reference: complex) -> UpfcModel:
    """``u`` as the same UPFC in per unit of its own rating, the rating scaled to the branch
    it sits on: r = |S_line| / |S_reference| (the reference tie's circuit, which Table IV's
    100 MVA UPFC serves), so on the system base its reactances fall to x / r, the DC link's
    capacitance and losses grow to r times, and the loops whose injections act through the
    reactances (series P and Q, shunt |V|) take 1 / r of Table IV's gains: each loop's gain
    in per unit of the branch's flow is Table IV's on Kundur's tie. The DC link's loop keeps
    its gains (both its power in and its energy scale with r). m_se, m_sh and the add-on's
    limit are per unit of modulation and stay."""
    r = max(abs(s_line), 1e-3) / abs(s_reference)
    return replace(u, c_dc_f=u.c_dc_f * r, g_loss=u.g_loss * r,
                   **{name: float(getattr(u, name)) / r for name in PER_RATING})


@functools.cache
def kundur_tie_flow() -> complex:
    """The Kundur plant's circuit 7-8a flow at the series node at Condition I (pu), the
    tie Table IV's gains were tuned on: the reference ``scaled_to_branch`` scales from."""
    from emulator.scenarios import CONDITIONS
    from emulator.two_area import KUNDUR_LINE, operating_point  # it imports this module

    u = UpfcModel()
    pf, _ = operating_point(CONDITIONS["I"], u)
    return upfc_powers(pf, u, 7, SERIES_NODE, KUNDUR_LINE)[1]

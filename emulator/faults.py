"""Unbalanced faults in a positive-sequence model: the fault as a shunt admittance.

Kundur (1994) ch. 13: at the faulted bus add Y_D = 1 / Z_D with Z_D from the negative- and
zero-sequence Thevenin impedances Z2, Z0 there and the fault impedance Zf:
3ph: Zf; SLG: Z2 + Z0 + 3 Zf; LL: Z2 + Zf; LLG: Z2 (Z0 + 3 Zf) / (Z2 + Z0 + 3 Zf).

Sequence data (stated, since Kundur's example gives no zero-sequence data):
- negative sequence = the positive-sequence network with machines behind
  x2 = (x''d + x''q) / 2 = x'' (so the same matrix as the positive-sequence one), loads as
  impedances, the UPFC's converters as shorts behind their transformer reactances;
- zero sequence: lines r0 = 3 r1, x0 = 3 x1, b0 = 0.6 b1 (typical overhead-line ratios);
  generator step-up transformers delta (machine side) / grounded wye (230 kV side), i.e. x_t
  from the 230 kV bus to ground, machines isolated; the UPFC shunt transformer grounded wye
  (230 kV) / delta, i.e. x_sh from bus 7 to ground; the series transformer x_se in series;
  loads and capacitors ungrounded (no zero-sequence path).
"""

import numpy as np

from emulator.network import Network

FAULT_TYPES = ("3ph", "slg", "ll", "llg")
LINE_R0_X0_B0 = (3.0, 3.0, 0.6)
BOLTED_OHM_PU = 1e-5
"""Zf of a bolted fault (pu on 100 MVA): keeps the 3-phase shunt finite."""


def zero_sequence_impedance(net: Network, bus: int, x_sh: float | None = None,
                            isolated: tuple[int, ...] | list[int] = ()) -> complex:
    """Z0 Thevenin impedance at ``bus`` (pu on 100 MVA); ``isolated`` buses (cut off by
    branches out of service) are tied to ground so that the network stays solvable."""
    network_buses = [b for b in net.buses if b not in {g.bus for g in net.generators}]
    index = {b: i for i, b in enumerate(network_buses)}
    n = len(network_buses)
    Y0 = np.zeros((n, n), dtype=complex)
    kr, kx, kb = LINE_R0_X0_B0
    for br in net.branches:
        gen_end = br.from_bus not in index or br.to_bus not in index
        if gen_end:  # a step-up transformer: x_t to ground on its 230 kV side
            hv = br.to_bus if br.to_bus in index else br.from_bus
            Y0[index[hv], index[hv]] += 1.0 / complex(br.r, br.x)
            continue
        line = br.b > 0.0
        z0 = complex(kr * br.r, kx * br.x) if line else complex(br.r, br.x)
        y = 1.0 / z0
        b0 = kb * br.b if line else 0.0
        i, j = index[br.from_bus], index[br.to_bus]
        Y0[i, i] += y + 0.5j * b0
        Y0[j, j] += y + 0.5j * b0
        Y0[i, j] -= y
        Y0[j, i] -= y
    if x_sh is not None:
        Y0[index[7], index[7]] += 1.0 / (1j * x_sh)
    for b in isolated:
        if b in index:
            Y0[index[b], index[b]] += 1.0
    return complex(np.linalg.inv(Y0)[index[bus], index[bus]])


def fault_admittance(kind: str, z2: complex, z0: complex, zf: complex = BOLTED_OHM_PU) -> complex:
    """Y_D of a fault of ``kind`` (FAULT_TYPES) in the positive-sequence network."""
    if kind == "3ph":
        z_d = zf
    elif kind == "slg":
        z_d = z2 + z0 + 3.0 * zf
    elif kind == "ll":
        z_d = z2 + zf
    elif kind == "llg":
        z_d = z2 * (z0 + 3.0 * zf) / (z2 + z0 + 3.0 * zf)
    else:
        raise ValueError(f"fault type must be one of {FAULT_TYPES}, got {kind!r}")
    return 1.0 / z_d

"""The textbook power flow against the published solution (ANDES, cross-checked by OpenIPSL)."""

import numpy as np
import pytest

from emulator.network import (
    Branch,
    NetworkDataError,
    kundur_network,
    load_reference_data,
)
from emulator.power_flow import PowerFlowError, solve_power_flow


@pytest.fixture(scope="module")
def textbook():
    return solve_power_flow(kundur_network())


@pytest.fixture(scope="module")
def published():
    return load_reference_data()["power_flow_solution"]["capacitors_as_constant_susceptance"]


def test_every_bus_matches_the_published_solution(textbook, published):
    for bus, ref in published["buses"].items():
        v = textbook.bus_voltage(int(bus))
        assert abs(abs(v) - ref["v_pu"]) < 0.001, bus
        assert abs(np.degrees(np.angle(v)) - ref["a_deg"]) < 0.1, bus


def test_tie_line_transfer_and_generators(textbook, published):
    tie = textbook.branch_flow("L7_8a")[0] + textbook.branch_flow("L7_12b")[0]
    assert abs(tie.real - 400.34) < 1.0
    for name, ref in (("G1", "1"), ("G2", "2"), ("G3", "3"), ("G4", "4")):
        s = textbook.s_gen[name] * 100
        assert abs(s.real - published["gens"][ref]["P_MW"]) < 1.0
        assert abs(s.imag - published["gens"][ref]["Q_Mvar"]) < 1.0


def test_non_physical_data_is_named():
    net = kundur_network()
    with pytest.raises(NetworkDataError, match="L5_6a: non-physical impedance"):
        type(net)(net.buses, (Branch("L5_6a", 5, 6, -0.0025, 0.025, 0.04),), net.generators)
    with pytest.raises(NetworkDataError, match="bus 99 does not exist"):
        type(net)(net.buses, (Branch("L5_99", 5, 99, 0.0025, 0.025, 0.04),), net.generators)
    with pytest.raises(NetworkDataError, match="tie_km must be a positive length"):
        kundur_network(tie_km=-5.0)


def test_impossible_transfer_does_not_converge():
    net = kundur_network(tie_km=2000.0)
    with pytest.raises(PowerFlowError, match="did not converge"):
        solve_power_flow(net)


def test_the_injection_is_differentiated_only_where_it_acts():
    """The UPFC's injection touches buses 7 and 13 only: differentiating those two columns
    gives the same Newton iterates as every column, bit for bit."""
    from emulator.two_area import SERIES_NODE
    from emulator.upfc import UpfcModel, upfc_injection

    upfc = UpfcModel()
    net = kundur_network(300.0, x_series=upfc.x_se, area1_mw=1400.0)
    inject = upfc_injection(net, upfc, 0.01, 7, SERIES_NODE)
    every = solve_power_flow(net, injection=inject)
    touched = solve_power_flow(net, injection=inject,
                               injection_rows=(net.index(7), net.index(SERIES_NODE)))
    assert np.array_equal(every.voltage, touched.voltage)
    assert every.iterations == touched.iterations

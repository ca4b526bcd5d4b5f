"""Acceptance tests of your own damping law, written as pytest tests with the bench's
``upfc_case`` fixture (the plugin comes with the package): ``pytest examples/test_my_law.py``.

Each call runs one campaign case (tools.campaigns.testing.run_case: batch by default;
``mode="lockstep"`` or ``"realtime"`` runs the two processes) and gives its figures by the
names the campaign criteria use, the P78 and u signals, and a figure."""

GAIN_LAW = "examples/gain_law.py:make"


def test_the_gain_law_is_no_worse_than_pi_alone_at_condition_ii(upfc_case, tmp_path):
    result = upfc_case(GAIN_LAW, law_params={"k": 2.0}, point="II", disturbance="A")
    assert result.rms_ratio < 1.0          # P78's oscillation RMS over pi's, same case
    assert result.law_failures == 0
    assert result.saturated_share < 0.25
    assert result.figure(tmp_path / "gain-II-A.png").stat().st_size > 0


def test_the_pod_damps_fault_a_at_condition_i_with_50_ms_of_delay(upfc_case):
    result = upfc_case("pod", point="I", disturbance="A", impairment={"delay_ms": 50})
    assert result.damping_ratio > 0.05
    assert result.signals["u"].max() <= 0.55  # the add-on input's limit

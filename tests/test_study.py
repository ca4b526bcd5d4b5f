"""Studies: Table II over batch runs, the PI simplex, and the ringdown against the model."""

import json
from dataclasses import asdict

import numpy as np
import pytest

from bridge.wire import LAYOUT_TWO_AREA
from controller.profiles import (
    ADDON_CONDITIONING,
    SPEC_ST_ADDON,
    addon_profile,
    commissioned_model,
)
from emulator import dynamics as dyn
from emulator.modes import electromechanical_modes, jacobian
from emulator.scenarios import CONDITIONS, load_scenario
from emulator.two_area import TwoAreaPlant
from tools.analysis.ringdown import analyse, dominant_mode
from tools.cli import main
from tools.drivers.batch import SimulationResult
from tools.studies.commission import commission, fit_arx
from tools.studies.delay import delay_margin
from tools.studies.engine import EngineSpec
from tools.studies.runs import ORDER_MARGIN, analysis_window
from tools.studies.table2 import assess, table2
from tools.studies.tune_pi import itae, load_tuned_gains, tune_pi


@pytest.mark.parametrize("condition", ["I", "III"])
def test_ringdown_of_a_small_disturbance_agrees_with_the_linearised_modes(condition):
    """A 1e-4 pu speed kick on G1 under pi, 15 s of P78: the matrix pencil's inter-area mode
    against the eigenvalue of the same plant's Jacobian. Tolerance: 0.5 % in frequency and
    0.2 percentage point in damping (measured: 0.01 % and 0.01 pp)."""
    plant = TwoAreaPlant(CONDITIONS[condition], "pi")
    names = [g.name for g in plant.network.generators]
    model = min(electromechanical_modes(jacobian(plant.f, plant.x0), names),
                key=lambda m: m.freq_hz)
    plant.reset()
    plant.x[dyn.OMEGA] += 1e-4
    n = 15000
    t = np.empty(n)
    p78 = np.empty(n)
    for k in range(n):
        plant.step()
        t[k] = plant.time
        p78[k] = plant.alg[dyn.A_P78]
    mode = dominant_mode(analyse(t, p78, start=0.5), 0.2, 0.8)
    assert mode.freq_hz == pytest.approx(model.freq_hz, rel=0.005)
    assert mode.damping_ratio == pytest.approx(model.damping_ratio, abs=0.002)


def test_table2_smoke_writes_every_output(tmp_path):
    result = table2(tmp_path, scenarios=["II-C"], duration_s=10.0,
                    engine=EngineSpec(workers=2, progress=False))
    rows = json.loads((tmp_path / "table2.json").read_text())
    assert [r["setting"] for r in rows] == ["none", "pi", "pi+st", "pi-soft", "pi+st-frozen",
                                            "pi+st-fixed", "pi+st-spec", "pi+pod"]
    for row in rows:
        assert {"condition", "disturbance", "setting", "freq_hz", "damping_ratio", "fig13",
                "control_effort"} <= set(row)
        assert row["condition"] == "II" and row["disturbance"] == "C"
        assert 0.4 < row["freq_hz"] < 0.55
        assert (tmp_path / "runs" / "II-C" / row["setting"] / "run.rrd").exists()
    by = {r["setting"]: r for r in rows}
    z = {s: r["damping_ratio"] for s, r in by.items()}
    assert z["pi"] > z["none"] + 0.03  # Table IV's PI controls damp II (measured: +3.5 pp)
    # and the self-tuning add-on in service (warm) more, as the frozen, fixed and POD do
    for setting in ("pi+st", "pi+st-frozen", "pi+st-fixed", "pi+pod"):
        assert z[setting] > z["pi"] + 0.03, setting
    # each law with a small-signal form, closed with the linearised plant at its end-of-run
    # design, has the damping the matrix pencil finds in the run (within 1 point here)
    for setting in ("pi+st", "pi+st-frozen", "pi+pod"):
        assert by[setting]["closed_loop"]["max_abs_z"] < 1.0
        assert by[setting]["closed_loop"]["damping_ratio"] == pytest.approx(z[setting],
                                                                           abs=0.01), setting
    assert by["pi"]["closed_loop"] is None and by["pi+st-fixed"]["closed_loop"] is None
    effort = by["pi+st"]["control_effort"]
    assert 0.0 < effort["u_rms"] <= effort["u_max_abs"] <= 0.55
    assert by["pi"]["fig13"]["v7_max_dev_after_pu"] < 0.05  # the paper's |dV7| <= 0.05 pu
    csv_lines = (tmp_path / "table2.csv").read_text().splitlines()
    assert len(csv_lines) == 9 and csv_lines[0].startswith("condition,disturbance,setting")
    text = (tmp_path / "table2.md").read_text()
    assert "| II | II-C |" in text and "0.44 / 5.1" in text and "## Targets" in text
    assert "Fig. 13 and control effort" in text and "eig / Prony" in text
    names = sorted(p.name for p in result.figures)
    assert names == ["fig17-II-C.png"]
    assert all(p.stat().st_size > 10_000 for p in result.figures)


def _rows(z: dict[str, tuple[float, float, float]]) -> list[dict]:
    rows = []
    for name, values in z.items():
        cond, _, dist = name.partition("-")
        for setting, value in zip(("none", "pi", "pi+st"), values, strict=True):
            rows.append({"condition": cond, "disturbance": dist, "setting": setting,
                         "damping_ratio": value})
    return rows


def test_assess_counts_the_targets():
    met = assess(_rows({"I-A": (0.02, 0.07, 0.20), "I-B": (0.02, 0.07, 0.14),
                        "II-C": (0.05, 0.10, 0.16), "III-E": (0.05, 0.06, 0.18),
                        "IV-G": (0.04, 0.06, 0.07)}))
    assert met["ordered_in_every_run"]
    assert met["conditions_st_gain_at_least_pi_gain"] == 3  # I, II, III; not IV
    assert met["target_met"]
    assert met["conditions"]["I"]["st_gain_pp"] == pytest.approx(10.0)
    tied = assess(_rows({"I-A": (0.02, 0.07, 0.07 + ORDER_MARGIN / 2)}))
    assert not tied["ordered"]["I-A"] and not tied["target_met"]
    missing = assess(_rows({"I-A": (0.02, None, 0.2)}))
    assert not missing["ordered_in_every_run"]
    assert missing["conditions"]["I"]["st_gain_pp"] is None


def test_itae_of_a_held_step_is_half_the_window_squared():
    dt = 1e-3
    t = np.arange(0.0, 5.0, dt)
    data = np.zeros((t.size, 16))
    data[:, 0] = t
    data[:, 1] = np.where(t >= 1.0, 500.0, 400.0)  # P78: a 1 pu step held from 1 s
    result = SimulationResult(load_scenario("I-A"), "pi", dt, data, 0.0, {})
    assert itae(result, 1.0) == pytest.approx(4.0 ** 2 / 2, rel=1e-3)


def test_analysis_window_opens_after_the_fault_is_cleared():
    start, end = analysis_window(load_scenario("II-D"), 19.999)  # 8 cycles from 1.0 s
    assert start == pytest.approx(1.0 + 8 / 60 + 0.5)
    assert end == 19.999


def test_tune_pi_improves_its_objective(tmp_path):
    seen = []
    result = tune_pi("II", ["kp_p", "ki_p"], duration_s=4.0, max_evals=6,
                     progress=lambda n, value, gains: seen.append(value))
    assert result.runs == ["II-C", "II-D"]
    assert result.evaluations == len(seen) >= 6
    assert result.tuned_objective <= result.initial_objective
    assert result.initial_objective == seen[0]
    assert set(result.tuned_gains) == {"kp_p", "ki_p"}
    path = tmp_path / "tune-pi.json"
    path.write_text(json.dumps(asdict(result)))
    assert load_tuned_gains(path) == result.tuned_gains


def test_bad_study_input_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="no Table I run at condition"):
        tune_pi("V")
    with pytest.raises(ValueError, match="cannot tune"):
        tune_pi("II", ["x_se"])
    bad = tmp_path / "gains.json"
    bad.write_text('{"kp_p": -1}')
    with pytest.raises(ValueError, match="positive finite gains"):
        load_tuned_gains(bad)
    bad.write_text('{"kp_z": 1}')
    with pytest.raises(ValueError, match="unknown UPFC parameters"):
        load_tuned_gains(bad)
    assert main(["study", "table2", "--runs", "I-Z", "--out", str(tmp_path / "t")]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["study", "table2", "--st-params", "[1]", "--out", str(tmp_path / "t")])


def test_the_packaged_commissioned_model_reproduces():
    """controller/data/two_area_model.json is what ``upfc-hil study commission`` makes."""
    packaged = commissioned_model()
    made = commission()
    np.testing.assert_allclose(made["theta"], packaged["theta"], rtol=1e-9, atol=1e-12)
    assert made["conditioning"] == packaged["conditioning"] == ADDON_CONDITIONING
    # the probe sees one oscillatory mode in the band; an ARX(4, 4) at 20 ms puts it at
    # 0.39 Hz / 30 % on the Table IV plant, whose inter-area mode is at 0.498 Hz / 3.0 %
    # (why the self-tuning add-on identifies with 100 ms lags: docs/CONTROLLER-SPEC.md 13)
    (mode,) = [m for m in made["modes"] if 0.2 < m["freq_hz"] < 0.8]
    assert 0.3 < mode["freq_hz"] < 0.6 and 0.0 < mode["damping_ratio"] < 0.4
    assert made["fit_residual_rms"] < 1e-3 * made["signal_rms"]


def test_fit_arx_recovers_a_known_model():
    rng = np.random.default_rng(2)
    theta = np.array([-1.6, 0.8, -0.1, 0.05, 0.5, 0.2, -0.1, 0.02])
    u = rng.choice([-1.0, 1.0], 500)
    y = np.zeros(500)
    for t in range(4, 500):
        y[t] = -theta[:4] @ y[t - 4:t][::-1] + theta[4:] @ u[t - 3:t + 1][::-1]
    fitted, rms = fit_arx(y, u, 4, 4, 10)
    np.testing.assert_allclose(fitted, theta, atol=1e-9)
    assert rms < 1e-9


def test_the_spec_column_replaces_the_whole_profile():
    assert set(addon_profile(LAYOUT_TWO_AREA)) <= set(SPEC_ST_ADDON)


def test_delay_margin_study_smoke(tmp_path):
    result = delay_margin(tmp_path, "I-A", [0.0, 0.02], duration_s=10.0,
                          engine=EngineSpec(workers=2, progress=False))
    assert [r["delay_s"] for r in result.rows] == [0.0, 0.02]
    undelayed = result.rows[0]
    assert undelayed["damping_ratio"] > result.pi_damping_ratio + 0.03
    assert result.margin_s in (0.0, 0.02)
    assert json.loads((tmp_path / "delay-margin.json").read_text()) == asdict(result)
    assert (tmp_path / "delay-margin.md").read_text().count("| 20 |") == 1
    assert (tmp_path / "delay-margin.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="non-negative"):
        delay_margin(tmp_path, "I-A", [-0.1])

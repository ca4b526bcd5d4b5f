"""Matrix-pencil ringdown analysis against signals whose modes are known exactly."""

import json
import math

import numpy as np
import pytest

from tools.analysis.ringdown import (
    RingdownError,
    RingdownFit,
    RingdownMode,
    analyse,
    dominant_mode,
    format_table,
    load_csv_column,
    require_oscillation,
)


def damped(t: np.ndarray, freq_hz: float, zeta: float, amplitude: float,
           phase: float = 0.0) -> np.ndarray:
    """amplitude e^{sigma t} cos(omega t + phase): freq_hz is the damped frequency |Im s| / 2 pi
    and zeta = -sigma / |s|, the definitions analyse reports."""
    omega = 2.0 * math.pi * freq_hz
    sigma = -zeta * omega / math.sqrt(1.0 - zeta**2)
    return amplitude * np.exp(sigma * t) * np.cos(omega * t + phase)


def with_noise(x: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """x plus white noise of standard deviation ``fraction`` times the RMS of x about its mean."""
    rms = float(np.sqrt(np.mean((x - x.mean()) ** 2)))
    return x + fraction * rms * np.random.default_rng(seed).standard_normal(x.size)


def nearest(fit: RingdownFit, freq_hz: float) -> RingdownMode:
    return min(fit.modes, key=lambda m: abs(m.freq_hz - freq_hz))


T50 = np.arange(500) / 50.0  # 50 Hz over 10 s


@pytest.mark.parametrize("seed", range(5))
def test_two_damped_modes_in_one_percent_noise(seed):
    clean = damped(T50, 0.5, 0.05, 1.0) + damped(T50, 1.1, 0.08, 0.6, phase=1.0)
    fit = analyse(T50, with_noise(clean, 0.01, seed))
    for freq, zeta, amplitude in ((0.5, 0.05, 1.0), (1.1, 0.08, 0.6)):
        mode = nearest(fit, freq)
        assert mode.freq_hz == pytest.approx(freq, rel=0.01)
        assert abs(mode.damping_ratio - zeta) < 0.01
        assert mode.amplitude == pytest.approx(amplitude, rel=0.05)
    assert dominant_mode(fit).freq_hz == pytest.approx(0.5, rel=0.01)
    assert [m.freq_hz for m in fit.modes] == sorted(m.freq_hz for m in fit.modes)
    assert fit.by_amplitude()[0].amplitude == max(m.amplitude for m in fit.modes)
    assert 35.0 < fit.snr_db < 45.0  # the noise is 40 dB below the signal


@pytest.mark.parametrize("noise", [0.0, 0.01, 0.1])
def test_decaying_exponential_has_no_oscillation(noise):
    x = with_noise(2.0 * np.exp(-0.5 * T50) + 3.0, noise, seed=1)
    fit = analyse(T50, x)
    assert fit.modes == []
    rate = min(fit.aperiodic, key=lambda a: abs(a["rate_per_s"] + 0.5))["rate_per_s"]
    assert rate == pytest.approx(-0.5, rel=0.02)
    with pytest.raises(RingdownError, match="no oscillation"):
        dominant_mode(fit)
    with pytest.raises(RingdownError, match="no oscillation"):
        require_oscillation(fit)
    assert "no oscillatory mode" in format_table(fit)


@pytest.mark.parametrize("seed", range(3))
def test_white_noise_alone_gives_no_mode(seed):
    fit = analyse(T50, np.random.default_rng(seed).standard_normal(T50.size))
    assert fit.order == 0 and fit.modes == [] and fit.aperiodic == []


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_undamped_tone(noise):
    fit = analyse(T50, with_noise(np.sin(2.0 * math.pi * 0.8 * T50), noise, seed=2))
    mode = dominant_mode(fit)
    assert mode.freq_hz == pytest.approx(0.8, rel=0.005)
    assert abs(mode.damping_ratio) < 0.005
    assert mode.amplitude == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("rate_hz", [50.0, 1000.0])
def test_amplitude_and_phase_refer_to_the_window_start(rate_hz):
    t = np.arange(round(12.0 * rate_hz)) / rate_hz
    sigma, omega, amplitude, phase = -0.3, 2.0 * math.pi * 0.7, 1.5, 0.9
    x = amplitude * np.exp(sigma * t) * np.cos(omega * t + phase) + 10.0
    fit = analyse(t, with_noise(x, 0.01, seed=3), start=2.0)
    mode = dominant_mode(fit)
    t0 = fit.t_start_s
    assert t0 == pytest.approx(2.0)
    assert mode.amplitude == pytest.approx(amplitude * math.exp(sigma * t0), rel=0.02)
    expected = phase + omega * t0
    assert abs(math.remainder(mode.phase_rad - expected, 2.0 * math.pi)) < 0.05
    assert mode.damping_ratio == pytest.approx(-sigma / math.hypot(sigma, omega), abs=0.005)


def test_plant_rate_record_is_decimated_and_accurate():
    t = np.arange(15_000) / 1000.0  # 1 kHz over 15 s, like run.csv
    x = with_noise(400.0 + damped(t, 0.5, 0.06, 50.0, phase=-0.4) + damped(t, 1.2, 0.1, 5.0),
                   0.01, seed=4)
    fit = analyse(t, x)
    assert fit.decimation == 20 and fit.n_samples == 15_000
    assert fit.sample_time_s == pytest.approx(1e-3)
    mode = dominant_mode(fit)
    assert mode.freq_hz == pytest.approx(0.5, rel=0.01)
    assert abs(mode.damping_ratio - 0.06) < 0.005
    assert mode.amplitude == pytest.approx(50.0, rel=0.02)
    assert nearest(fit, 1.2).freq_hz == pytest.approx(1.2, rel=0.01)


def test_offset_is_modelled_as_a_rate_zero_term_without_detrend():
    fit = analyse(T50, damped(T50, 0.5, 0.05, 1.0) + 3.0, detrend=False)
    offset = max(fit.aperiodic, key=lambda a: abs(a["amplitude"]))
    assert offset["amplitude"] == pytest.approx(3.0, rel=1e-6)
    assert abs(offset["rate_per_s"]) < 1e-6
    assert dominant_mode(fit).freq_hz == pytest.approx(0.5, rel=1e-6)


def test_dominant_mode_only_looks_in_the_band():
    fit = analyse(T50, damped(T50, 4.0, 0.02, 1.0) + damped(T50, 0.6, 0.05, 0.1))
    assert dominant_mode(fit).freq_hz == pytest.approx(0.6, rel=0.01)
    assert dominant_mode(fit, f_min=3.0, f_max=5.0).freq_hz == pytest.approx(4.0, rel=0.01)
    with pytest.raises(RingdownError, match=r"between 1\.5 and 2\.5 Hz"):
        dominant_mode(fit, f_min=1.5)


def test_as_dict_is_json_and_the_table_reads():
    fit = analyse(T50, damped(T50, 0.5, 0.05, 1.0) + 0.5 * np.exp(-T50))
    out = json.loads(json.dumps(fit.as_dict()))
    assert set(out) == {"modes", "fit"}
    assert set(out["modes"][0]) == {"freq_hz", "damping_ratio", "amplitude", "phase_rad"}
    assert {"order", "snr_db", "singular_values", "n_samples", "sample_time_s", "t_start_s",
            "t_end_s", "aperiodic"} <= set(out["fit"])
    assert out["fit"]["singular_values"][0] == 1.0 and len(out["fit"]["singular_values"]) <= 20
    assert set(out["fit"]["aperiodic"][0]) == {"rate_per_s", "time_constant_s", "amplitude"}
    table = format_table(fit)
    assert "0.500" in table and "5.00" in table and "fit: order" in table and "SNR" in table


def _bad_inputs() -> list:
    x = damped(T50, 0.5, 0.05, 1.0)
    jittered = T50.copy()
    jittered[100] += 0.005
    backwards = T50.copy()
    backwards[[100, 101]] = backwards[[101, 100]]
    nan = x.copy()
    nan[42] = np.nan
    return [
        pytest.param(T50[:5], x[:5], {}, "too short", id="five-samples"),
        pytest.param(T50, np.full(T50.size, 2.5), {}, "no variation", id="constant"),
        pytest.param(T50, nan, {}, "non-finite", id="nan"),
        pytest.param(jittered, x, {}, "non-uniform", id="non-uniform"),
        pytest.param(backwards, x, {}, "not strictly increasing", id="not-increasing"),
        pytest.param(T50, x, {"start": 12.0, "end": 15.0}, "outside", id="window-outside"),
        pytest.param(T50, x, {"start": 2.0, "end": 2.2}, "too short", id="window-few"),
        pytest.param(T50, x, {"start": 5.0, "end": 4.0}, "empty window", id="window-empty"),
        pytest.param(T50, x[:-1], {}, "differ in length", id="lengths"),
        pytest.param(np.c_[T50, T50], x, {}, "1-D", id="2-d"),
        pytest.param(T50, x, {"sv_threshold": 0.0}, "sv_threshold", id="threshold"),
        pytest.param(T50, x, {"max_order": 0}, "max_order", id="max-order"),
    ]


@pytest.mark.parametrize(("t", "x", "options", "word"), _bad_inputs())
def test_bad_input_is_a_clear_error(t, x, options, word):
    with pytest.raises(RingdownError, match=word):
        analyse(t, x, **options)


def _write(path, header: str, rows: list[str]):
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_load_csv_column_reads_run_csv_layout(tmp_path):
    t = np.arange(200) / 1000.0
    data = np.column_stack([t, 400.0 + np.sin(2 * np.pi * 5 * t), np.cos(t)])
    path = tmp_path / "run.csv"
    np.savetxt(path, data, delimiter=",", header="t,p78_mw,q78_mvar", comments="", fmt="%.9g")
    tt, x = load_csv_column(path, "p78_mw")
    np.testing.assert_allclose(tt, t)
    np.testing.assert_allclose(x, data[:, 1], rtol=1e-8)
    fit = analyse(tt, x)
    assert dominant_mode(fit, f_max=10.0).freq_hz == pytest.approx(5.0, rel=1e-4)


def test_load_csv_column_time_column_choice(tmp_path):
    rows = [f"{2.0 * k:g},{0.1 * k:g},{k}" for k in range(5)]
    path = _write(tmp_path / "a.csv", " y , time ,k", rows)
    t, y = load_csv_column(path, "y")
    np.testing.assert_allclose(t, 0.1 * np.arange(5))  # "time", not the first column
    np.testing.assert_allclose(y, 2.0 * np.arange(5))
    path = _write(tmp_path / "b.csv", "seconds,y", [f"{k}e-2,{k}" for k in range(5)])
    np.testing.assert_allclose(load_csv_column(path, "y")[0], 0.01 * np.arange(5))


@pytest.mark.parametrize(("header", "rows", "column", "word"), [
    ("t,p78_mw", ["0,1", "0.1,2", "0.2,3"], "p_line_mw", "available: t, p78_mw"),
    ("t,p78_mw", ["0,1", "0.1,oops", "0.2,3"], "p78_mw", "line 3, column 'p78_mw'.*'oops'"),
    ("t,p78_mw", ["0,1", "0.1,nan", "0.2,3"], "p78_mw", "not finite"),
    ("t,p78_mw", ["0,1", "0.1,2", "0.25,3", "0.3,4"], "p78_mw", "non-uniform"),
    ("t,p78_mw", ["0,1", "0.2,2", "0.1,3"], "p78_mw", "not strictly increasing"),
    ("t,p78_mw", ["0,1", "0.1"], "p78_mw", "line 3 has 1 fields"),
    ("t,p78_mw", ["0,1"], "p78_mw", "too short"),
])
def test_load_csv_column_errors(tmp_path, header, rows, column, word):
    path = _write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(RingdownError, match=word):
        load_csv_column(path, column)


def test_load_csv_column_missing_file(tmp_path):
    with pytest.raises(RingdownError, match="no such file"):
        load_csv_column(tmp_path / "absent.csv", "p78_mw")


def test_sample_alternation_is_a_mode_at_the_nyquist_frequency():
    alternation = 0.3 * (-1.0) ** np.arange(T50.size)
    fit = analyse(T50, damped(T50, 0.5, 0.05, 1.0) + alternation)
    top = max(fit.modes, key=lambda m: m.freq_hz)
    assert top.freq_hz == pytest.approx(25.0) and top.amplitude == pytest.approx(0.3, rel=1e-6)
    assert abs(top.damping_ratio) < 1e-9
    assert dominant_mode(fit).freq_hz == pytest.approx(0.5, rel=1e-6)


def test_spike_at_the_window_start_is_an_instant_decay_not_a_crash():
    spike = np.zeros(T50.size)
    spike[0] = 1.0
    fit = analyse(T50, spike)
    assert fit.modes == [] and fit.snr_db > 200.0
    assert min(a["rate_per_s"] for a in fit.aperiodic) < -1000.0


def test_variation_only_at_the_block_rate_is_an_error():
    t = np.arange(4000) / 1000.0
    with pytest.raises(RingdownError, match="after averaging blocks of 20"):
        analyse(t, (-1.0) ** np.arange(t.size))


def test_dominant_mode_is_the_one_that_lasts_not_the_largest_start():
    t = np.arange(0.0, 15.0, 0.02)
    fit = analyse(t, damped(t, 0.8, 0.6, 3.0) + damped(t, 0.45, 0.05, 1.0))
    assert fit.by_amplitude()[0].freq_hz == pytest.approx(0.8, rel=0.02)
    mode = dominant_mode(fit)
    assert mode.freq_hz == pytest.approx(0.45, rel=0.01)
    assert mode.damping_ratio == pytest.approx(0.05, abs=0.005)


def test_prony_command_prints_json_and_rejects_bad_input(tmp_path, capsys):
    from tools.cli import main

    t = np.arange(0.0, 10.0, 0.02)
    path = tmp_path / "ringdown.csv"
    np.savetxt(path, np.column_stack([t, 400 + damped(t, 0.5, 0.05, 20.0)]), delimiter=",",
               header="t,p78_mw", comments="")
    assert main(["prony", str(path), "--column", "p78_mw", "--start", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"modes", "fit"}
    (mode,) = out["modes"]
    assert set(mode) == {"freq_hz", "damping_ratio", "amplitude", "phase_rad"}
    assert mode["freq_hz"] == pytest.approx(0.5, rel=1e-3)
    assert main(["prony", str(path), "--column", "p78_mw"]) == 0
    assert "0.500" in capsys.readouterr().out
    assert main(["prony", str(path), "--column", "q78"]) == 2
    assert "p78_mw" in capsys.readouterr().err  # the message lists the columns there are
    assert main(["prony", str(path), "--column", "p78_mw", "--start", "50"]) == 2
    assert "outside" in capsys.readouterr().err
    np.savetxt(path, np.column_stack([t, 1.0 + 0.0 * t]), delimiter=",", header="t,flat",
               comments="")
    assert main(["prony", str(path), "--column", "flat"]) == 2
    assert capsys.readouterr().err.startswith("upfc-hil: ")

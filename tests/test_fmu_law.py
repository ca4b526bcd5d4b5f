"""FMU laws (``--law fmu:PATH.fmu``): the lead-lag FMU built from source (FMI 2.0 and 3.0)
damps I-A as the same lead-lag in Python does, lockstep equals batch with it, the guard counts
its failures, bad FMUs and mappings are refused, and it can be made many times."""

import gc
import math
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import lockstep_equals_batch

from controller.laws import GuardedLaw, LawError, guarded, make_law
from emulator.scenarios import load_scenario
from tools.analysis.ringdown import INTER_AREA_BAND_HZ, analyse, dominant_mode
from tools.bench.fmu_build import build_fmu, compiler
from tools.drivers.batch import simulate
from tools.studies.runs import analysis_window

pytestmark = pytest.mark.skipif(compiler() is None,
                                reason="no C compiler (cc or $CC) to build the test FMU")

GAINS = {"K": 2.7, "T_w": 10.0, "T_1": 0.42, "T_2": 0.24}
"""The packaged POD's gain, washout and lead-lag (controller/data/pod_condition_II.json,
rounded), with one lead-lag stage instead of two."""


class LeadLag:
    """The FMU's equations in Python: washout and one lead-lag stage by the bilinear
    transform in transposed direct form II, times K (tools/bench/fmu/leadlag.c)."""

    def __init__(self, K: float, T_w: float, T_1: float, T_2: float, ts: float = 0.02) -> None:
        c = 2.0 / ts
        self.k = K
        self.coef = ((c * T_w / (1 + c * T_w), -c * T_w / (1 + c * T_w),
                      (1 - c * T_w) / (1 + c * T_w)),
                     ((1 + c * T_1) / (1 + c * T_2), (1 - c * T_1) / (1 + c * T_2),
                      (1 - c * T_2) / (1 + c * T_2)))
        self.reset()

    def reset(self) -> None:
        self.state = [0.0, 0.0]

    def step(self, y, y_ref, u_applied, measurement) -> float:
        x = y
        for i, (b0, b1, a1) in enumerate(self.coef):
            out = b0 * x + self.state[i]
            self.state[i] = b1 * x - a1 * out
            x = out
        return self.k * x


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[int, Path]:
    out = tmp_path_factory.mktemp("fmu")
    return {version: build_fmu(out, version) for version in (2, 3)}


def inter_area_damping(result) -> float:
    """The damping ratio (%) of P78's inter-area mode over the Table II window."""
    t = result.column("t")
    start, end = analysis_window(result.scenario, float(t[-1]))
    mode = dominant_mode(analyse(t, result.column("p78_mw"), start=start, end=end),
                         *INTER_AREA_BAND_HZ)
    return 100.0 * mode.damping_ratio


@pytest.fixture(scope="module")
def python_run():
    return simulate(load_scenario("I-A"), "pi", duration=20.0,
                    law=GuardedLaw(LeadLag(**GAINS), "leadlag.py"))


@pytest.mark.parametrize("version", [2, 3])
def test_the_fmu_damps_i_a_as_the_same_law_in_python(fmus, python_run, version):
    params = " ".join(f"{k}={v}" for k, v in GAINS.items())
    fmu = simulate(load_scenario("I-A"), "pi", duration=20.0,
                   law=guarded(f"fmu:{fmus[version]}", dict(GAINS)))
    alone = inter_area_damping(simulate(load_scenario("I-A"), "pi", duration=20.0))
    with_python, with_fmu = inter_area_damping(python_run), inter_area_damping(fmu)
    u_fmu, u_python = fmu.column("delta_m_se"), python_run.column("delta_m_se")
    print(f"FMI {version}, {params}: pi {alone:.3f} %, pi + Python lead-lag {with_python:.4f} "
          f"%, pi + FMU {with_fmu:.4f} %, max |u difference| "
          f"{np.abs(u_fmu - u_python).max():.3g}")
    assert fmu.summary["completed"] and python_run.summary["completed"]
    assert with_python > alone + 1.0, "the lead-lag damps the inter-area mode"
    assert abs(with_fmu - with_python) < 0.1
    assert np.abs(u_python).max() > 0.05, "the law acted"
    assert np.abs(u_fmu - u_python).max() < 1e-9


def test_the_setting_pi_plus_fmu_is_the_fmu_law(fmus):
    by_setting = simulate(load_scenario("I-A"), f"pi+fmu:{fmus[2]}", duration=2.0)
    by_law = simulate(load_scenario("I-A"), "pi", duration=2.0, law=guarded(f"fmu:{fmus[2]}"))
    np.testing.assert_array_equal(by_setting.column("delta_m_se"), by_law.column("delta_m_se"))
    assert np.abs(by_law.column("delta_m_se")).max() > 0.01


def test_a_mapping_file_names_the_variables_sets_parameters_and_limits(fmus, tmp_path):
    mapping = tmp_path / "map.toml"
    mapping.write_text('limits = [-0.1, 0.1]\n[inputs]\ny = "y"\n[outputs]\nu = "u"\n'
                       '[parameters]\nK = 100.0\n')
    law = guarded(f"fmu:{fmus[2]}", {"map": str(mapping)})
    assert law.limits == (-0.1, 0.1)
    assert law.step(0.01) == 0.1, "K = 100 from the file, clipped at its limit"
    weaker = make_law(f"fmu:{fmus[2]}", {"map": str(mapping), "K": 1.0})
    python = LeadLag(**{**GAINS, "K": 1.0})
    assert weaker.step(0.01, 0.0, 0.0, np.empty(0)) == python.step(0.01, 0.0, 0.0, None), \
        "K = 1 from --law-param over the file's"


def test_reset_restarts_the_fmu_from_its_initial_state(fmus):
    for version in (2, 3):
        law = make_law(f"fmu:{fmus[version]}", {"K": 1.5})
        first = [law.step(y, 0.0, 0.0, np.empty(0)) for y in (0.1, 0.2, -0.1, 0.0)]
        law.reset()
        again = [law.step(y, 0.0, 0.0, np.empty(0)) for y in (0.1, 0.2, -0.1, 0.0)]
        assert first == again and first[0] != 0.0, f"FMI {version}"


def test_lockstep_with_an_fmu_law_equals_batch_bit_for_bit(fmus, tmp_path):
    lockstep_equals_batch(tmp_path, f"fmu:{fmus[2]}", {"K": 1.5}, acts_above=0.01)


def test_the_guard_counts_the_fmus_failures_and_the_run_goes_on(fmus):
    """doStep returns an error at samples 11-15 and u is NaN at 31-35: raised and non_finite
    5 each, held 3 + 3, zeroed 2 + 2, and the law answers again in between."""
    for version in (2, 3):
        messages: list[str] = []
        law = GuardedLaw(make_law(f"fmu:{fmus[version]}", {"fail_at": 11, "nan_at": 31}),
                         "leadlag", report=messages.append)
        result = simulate(load_scenario("I-A"), "pi", duration=2.0, law=law)
        counters = result.summary["st_counters"]
        assert result.summary["completed"]
        assert counters["law_failures"] == {"raised": 5, "non_finite": 5, "slow": 0}
        assert (counters["held"], counters["zeroed"]) == (6, 4)
        assert counters["samples"] == 100
        assert [m.split(" (")[0] for m in messages] == [
            "law leadlag: raised at sample 11", "law leadlag: non_finite at sample 31"]
        assert f"fmi{version}DoStep failed" in messages[0]


def _rewritten(source: Path, target: Path, edit) -> Path:
    """``source`` with each member passed through ``edit(name, data)`` (None: left out)."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for name in old.namelist():
            data = edit(name, old.read(name))
            if data is not None:
                new.writestr(name, data)
    return target


def test_bad_fmus_mappings_and_parameters_are_refused_clearly(fmus, tmp_path):
    not_zip = tmp_path / "text.fmu"
    not_zip.write_text("not a zip")
    model_exchange = _rewritten(fmus[2], tmp_path / "me.fmu", lambda name, data: re.sub(
        rb"<CoSimulation[^>]*>", b'<ModelExchange modelIdentifier="leadlag"/>', data)
        if name == "modelDescription.xml" else data)
    no_binary = _rewritten(fmus[3], tmp_path / "nobin.fmu",
                           lambda name, data: None if name.startswith("binaries/") else data)
    bad_xml = _rewritten(fmus[2], tmp_path / "badxml.fmu", lambda name, data: data[:50]
                         if name == "modelDescription.xml" else data)
    missing = tmp_path / "missing.toml"
    missing.write_text('[inputs]\ny = "dP"\n')
    wrong_key = tmp_path / "wrong.toml"
    wrong_key.write_text('[outputs]\nv = "u"\n')
    cases = [
        (f"fmu:{tmp_path / 'absent.fmu'}", {}, "no file"),
        (f"fmu:{not_zip}", {}, "is not an FMU"),
        (f"fmu:{bad_xml}", {}, "is not an FMU"),
        (f"fmu:{model_exchange}", {}, "model exchange only"),
        (f"fmu:{no_binary}", {}, r"no binary for this platform \(binaries/x86_64-linux/"),
        (f"fmu:{fmus[2]}", {"map": str(missing)}, r"no variable 'dP' \(its inputs: \['y'\]\)"),
        (f"fmu:{fmus[2]}", {"map": str(wrong_key)}, r"\[outputs\] \['v'\]"),
        (f"fmu:{fmus[2]}", {"gain": 3}, r"no parameter \['gain'\]; its parameters: \['K', "),
        (f"fmu:{fmus[3]}", {"fail_at": 1.5}, "fail_at is Int32, got 1.5"),
    ]
    for spec, params, message in cases:
        with pytest.raises(LawError, match=message):
            make_law(spec, params)


def _mapped_fmus() -> int:
    return sum("leadlag" in line for line in Path("/proc/self/maps").read_text().splitlines())


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc/self/maps")
def test_an_fmu_law_made_many_times_frees_its_instances_and_files(fmus):
    gc.collect()
    before = _mapped_fmus()
    directories = []
    for k in range(40):
        law = make_law(f"fmu:{fmus[2 + k % 2]}")
        directories.append(Path(law._fmu.unzipDirectory))
        assert math.isfinite(law.step(0.1, 0.0, 0.0, np.empty(0)))
        if k % 4 == 0:
            law.close()
        del law
    gc.collect()
    assert _mapped_fmus() == before, "every library unloaded"
    assert not any(d.exists() for d in directories), "every extracted FMU removed"

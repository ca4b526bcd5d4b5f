"""The study engine's cluster: a sweep on a TLS scheduler with the certificates ``upfc-hil keys``
makes, a client without them refused with a clear error, the flags that do not go together,
and an IPv6 scheduler address."""

import logging

import pyarrow.parquet as pq
import pytest
from conftest import needs_ipv6
from distributed import LocalCluster
from distributed.security import Security

from tools.cli import main
from tools.studies.engine import Engine, EngineError, EngineSpec, make_dask_certificates
from tools.studies.sweep import evaluate_point
from tools.studies.sweep_spec import parse_spec, points

ONE_POINT = {"axes": {"p78_mw": [210], "tie_km": [250], "setting": ["pi"]},
             "run": {"window_s": 2.0}}
ONE_POINT_TOML = ("[axes]\np78_mw = [210]\ntie_km = [250]\nsetting = ['pi']\n"
                  "[run]\nwindow_s = 2.0\n")


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    """``upfc-hil keys``'s folder: the run's credentials and certificates and the Dask ones."""
    folder = tmp_path_factory.mktemp("keys") / "keys"
    assert main(["keys", "--out", str(folder)]) == 0
    return folder


@pytest.fixture(scope="module")
def tls_cluster(keys):
    """A scheduler and one worker on 127.0.0.1 that speak TLS only, with the keys' Dask
    certificate (as ``dask scheduler --protocol tls --tls-ca-file ...`` would)."""
    ca, cert, key = (str(keys / "dask" / n) for n in ("ca.pem", "dask.pem", "dask.key"))
    security = Security(tls_ca_file=ca, tls_scheduler_cert=cert, tls_scheduler_key=key,
                        tls_worker_cert=cert, tls_worker_key=key, tls_client_cert=cert,
                        tls_client_key=key, require_encryption=True)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      protocol="tls://", security=security, dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster:
        assert cluster.scheduler_address.startswith("tls://127.0.0.1:")
        yield cluster.scheduler_address


def test_a_sweep_on_a_tls_scheduler(tls_cluster, keys, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(ONE_POINT_TOML)
    out = tmp_path / "out"
    assert main(["study", "sweep", "--spec", str(spec), "--out", str(out), "--scheduler",
                 tls_cluster, "--scheduler-tls", str(keys / "dask"), "--quiet"]) == 0
    assert "1 points (1 run now, 0 failed" in capsys.readouterr().out
    (row,) = pq.read_table(out / "sweep.parquet").to_pylist()
    (point,) = points(parse_spec(ONE_POINT), row["version"])
    here = evaluate_point(point)
    assert row["status"] == here["status"] == "ok"
    assert (row["freq_hz"], row["damping_ratio"]) == (here["freq_hz"], here["damping_ratio"])


def test_a_client_without_the_clusters_certificate_is_refused(tls_cluster, tmp_path):
    stranger = make_dask_certificates(tmp_path / "other", ("127.0.0.1",))
    with pytest.raises(EngineError, match=r"cannot reach the Dask scheduler at tls://.*"
                                          r"TLS certificate does not match"):
        Engine(EngineSpec(scheduler=tls_cluster, tls=stranger, progress=False)).__enter__()
    plain = tls_cluster.replace("tls://", "tcp://")
    with pytest.raises(EngineError, match=f"cannot reach the Dask scheduler at {plain}"):
        Engine(EngineSpec(scheduler=plain, progress=False)).__enter__()


def test_tls_without_certificates_and_certificates_without_tls_are_refused(keys, tmp_path,
                                                                          capsys):
    with pytest.raises(EngineError, match="takes TLS: give its certificates with "
                                          "--scheduler-tls DIR"):
        EngineSpec(scheduler="tls://127.0.0.1:8786")
    tls = make_dask_certificates(tmp_path / "dask", ("127.0.0.1",))
    with pytest.raises(EngineError, match="are for a tls:// scheduler, not tcp://"):
        EngineSpec(scheduler="tcp://127.0.0.1:8786", tls=tls)
    with pytest.raises(EngineError, match="not the embedded cluster"):
        EngineSpec(tls=tls)
    spec = tmp_path / "spec.toml"
    spec.write_text(ONE_POINT_TOML)
    sweep = ["study", "sweep", "--spec", str(spec), "--out", str(tmp_path / "o")]
    assert main([*sweep, "--scheduler", "tls://127.0.0.1:8786"]) == 2
    assert "--scheduler-tls DIR" in capsys.readouterr().err
    assert main([*sweep, "--scheduler", "tls://127.0.0.1:8786", "--scheduler-tls",
                 str(tmp_path / "nothing")]) == 2
    assert "nothing/ca.pem is missing" in capsys.readouterr().err


@needs_ipv6
def test_an_ipv6_scheduler_address():
    """``--scheduler tcp://[::1]:PORT``: Dask takes the bracketed address as it is."""
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, host="[::1]",
                      protocol="tcp://", dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster:
        assert cluster.scheduler_address.startswith("tcp://[::1]:")
        with Engine(EngineSpec(scheduler=cluster.scheduler_address, progress=False)) as engine:
            assert engine.map(abs, [-1, -2], "two") == [1, 2]

"""Where the studies' batch runs run: Dask distributed, on an embedded LocalCluster (one
single-threaded worker process per core) or on an existing cluster (``--scheduler``).

One code path for every study (Table II, the delay margin, the adaptive study, tune-pi's
evaluations, the sweeps): ``Engine.map`` runs a picklable function over picklable items and
gives the results back in the items' order, with a progress bar and its ETA. A study is
given one ``EngineSpec`` (where its runs run: the embedded cluster's size, or the scheduler
and its TLS certificates, and whether to draw the progress bar) and opens its ``Engine``
from it. Workers are checked before the first task: a worker with another version of this
package is refused (its results would not be this version's), and each worker loads every
numba kernel a batch run calls before its first task (``WarmKernels``), so no task pays for
that. The numba cache is each worker host's own: workers inherit ``NUMBA_CACHE_DIR`` where one
is set, or numba caches beside the installed sources on that host."""

import functools
import importlib.metadata
import logging
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import dask.config
from distributed import WorkerPlugin
from distributed.security import Security

from bridge.security import TlsFiles, make_pki, pki_files
from bridge.settings import PLANT_WITH_ADDON

PACKAGE = "upfc-hil"
DASK_IDENTITY = "dask"
"""The file stem of the Dask cluster's certificate (``upfc-hil keys`` makes DIR/dask/)."""


class EngineError(RuntimeError):
    """The cluster cannot run this package's tasks (unreachable, or workers of another
    version)."""


class VersionMismatchError(EngineError):
    """A worker runs another version of this package than the client."""


def package_version() -> str:
    """This package's installed version: what a worker must match and what a sweep point's
    identity includes."""
    return importlib.metadata.version(PACKAGE)


def check_version(expected: str) -> None:
    """Raise VersionMismatchError when this process's package is not ``expected``."""
    found = package_version()
    if found != expected:
        raise VersionMismatchError(
            f"a worker has {PACKAGE} {found}, the client {expected}: install the client's "
            f"version on every worker (pip install {PACKAGE}=={expected}) and restart them")


def warm_kernels() -> None:
    """Load (or compile) every kernel a batch run calls: the plant's step and run kernels,
    its measurement, both add-on kinds, the POD."""
    from bridge.wire import LAYOUT_TWO_AREA
    from controller import pod
    from controller.profiles import make_addon, warm_model
    from emulator.scenarios import CONDITIONS
    from emulator.two_area import TwoAreaPlant
    from tools.drivers.stepping import Recorder, advance

    pod.warm_up()
    plant = TwoAreaPlant(CONDITIONS["II"], PLANT_WITH_ADDON, 1e-3)
    plant.reset()
    plant.step()
    for variant, model in (("pi+st", warm_model()), ("pi+st-fixed", None)):
        plant.reset()
        advance(plant, make_addon(LAYOUT_TWO_AREA, variant, model=model), 0.05,
                Recorder(60, plant.dt, 0.0))


class WarmKernels(WorkerPlugin):
    """Dask worker plugin: refuse a worker of another package version, warm its kernels."""

    name = "upfc-hil-warm-kernels"

    def __init__(self, version: str) -> None:
        self.version = version

    def setup(self, worker: Any) -> None:
        check_version(self.version)
        warm_kernels()


def _checked(fn: Callable[[Any], Any], version: str, item: Any) -> Any:
    """``fn(item)`` on a worker of the client's version (a worker that joined after the
    check is refused here)."""
    check_version(version)
    return fn(item)


def make_dask_certificates(folder: Path | str, hosts: tuple[str, ...]) -> TlsFiles:
    """A CA of the Dask cluster's own and one certificate the scheduler, its workers and the
    clients all use (Dask checks the CA, not the host name): ``ca.pem``, ``dask.pem``,
    ``dask.key`` in ``folder``. Not the run's CA: a cluster certificate copied to every
    worker host must not be a run's identity."""
    make_pki(folder, hosts, {DASK_IDENTITY: "upfc-hil-dask"})
    return dask_tls_files(folder)


def dask_tls_files(folder: Path | str) -> TlsFiles:
    """The Dask certificate files in ``folder`` (``make_dask_certificates``)."""
    return pki_files(folder, DASK_IDENTITY)


@dataclass(frozen=True)
class EngineSpec:
    """Where a study's batch runs run, given once and passed to every study: the embedded
    LocalCluster of ``workers`` processes (default: one per core), or the cluster at
    ``scheduler`` (a ``tls://`` one with ``tls``'s certificates, or with Dask's own
    ``distributed.comm.tls`` configuration); ``progress`` draws the progress bar."""

    workers: int | None = None
    scheduler: str | None = None
    tls: TlsFiles | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        if self.workers is not None and self.scheduler is not None:
            raise EngineError("--workers sizes the embedded cluster; an existing cluster "
                              "(--scheduler) has the workers it has")
        encrypted = (self.scheduler or "").startswith("tls://")
        if self.tls is not None and not encrypted:
            raise EngineError(f"certificates (--scheduler-tls) are for a tls:// scheduler, "
                              f"not {self.scheduler or 'the embedded cluster'}")
        if (encrypted and self.tls is None
                and not dask.config.get("distributed.comm.tls.ca-file", None)):
            raise EngineError(f"the scheduler at {self.scheduler} takes TLS: give its "
                              f"certificates with --scheduler-tls DIR (upfc-hil keys --out "
                              f"KEYS makes them in KEYS/dask) or in Dask's "
                              f"distributed.comm.tls configuration")

    def security(self) -> Security | None:
        """The client's Dask security: TLS with ``tls``'s certificates, encryption required;
        None leaves Dask's configuration in charge."""
        if self.tls is None:
            return None
        return Security(tls_ca_file=str(self.tls.ca), tls_client_cert=str(self.tls.certificate),
                        tls_client_key=str(self.tls.private_key), require_encryption=True)


EMBEDDED = EngineSpec()
"""The default engine: the embedded cluster, one worker per core, with a progress bar."""


class Engine:
    """A Dask client on the cluster ``spec`` names; use it as a context manager."""

    def __init__(self, spec: EngineSpec = EMBEDDED) -> None:
        self.spec = spec
        self.version = package_version()
        self._cluster: Any = None
        self._client: Any = None

    def __enter__(self) -> "Engine":
        from distributed import Client, LocalCluster

        try:
            if self.spec.scheduler is None:
                with warnings.catch_warnings():
                    # another cluster on the host has the default HTTP port: Dask takes another
                    warnings.filterwarnings("ignore", "Port .* is already in use")
                    self._cluster = LocalCluster(
                        n_workers=self.spec.workers or os.cpu_count() or 1,
                        threads_per_worker=1, processes=True,
                        host="127.0.0.1", dashboard_address=None,
                        silence_logs=logging.CRITICAL)
                self._client = Client(self._cluster)
            else:
                self._client = Client(self.spec.scheduler, timeout="20s",
                                      security=self.spec.security())
        except OSError as exc:  # refused TLS too: a certificate of another CA, or none
            self.close()
            raise EngineError(f"cannot reach the Dask scheduler at {self.spec.scheduler}: "
                              f"{exc}") from None
        try:
            versions = self._client.run(package_version)
            other = {w: v for w, v in versions.items() if v != self.version}
            if other:
                raise VersionMismatchError(
                    f"{len(other)} of {len(versions)} workers run another {PACKAGE} version "
                    f"({', '.join(f'{w}: {v}' for w, v in sorted(other.items()))}) than this "
                    f"client ({self.version}): install {PACKAGE}=={self.version} on them "
                    f"and restart them")
            if not versions:
                raise EngineError(f"the cluster at {self.spec.scheduler} has no workers")
            self._client.register_plugin(WarmKernels(self.version))
        except BaseException:
            self.close()
            raise
        return self

    @property
    def n_workers(self) -> int:
        return len(self._client.scheduler_info(n_workers=-1)["workers"])

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], description: str,
            on_result: Callable[[int, Any], None] | None = None,
            errors: str = "raise") -> list[Any]:
        """``fn`` over ``items`` on the workers, results in the items' order. ``on_result``
        (index, result) is called as each one arrives. ``errors="raise"`` re-raises a task's
        exception (cancelling the rest); ``"return"`` gives the exception as its result
        (a worker of another version still stops the map).
        Ctrl-C cancels what has not finished and re-raises: what ``on_result`` was given is
        kept by the caller."""
        from distributed import as_completed
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        if not items:
            return []
        task = functools.partial(_checked, fn, self.version)
        futures = self._client.map(task, list(items), pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        results: list[Any] = [None] * len(items)
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
        try:
            with Progress(*columns, disable=not self.spec.progress) as bar:
                job = bar.add_task(f"{description} on {self.n_workers} workers",
                                   total=len(items))
                for future in as_completed(futures):
                    k = index[future.key]
                    try:
                        results[k] = future.result()
                    except Exception as exc:
                        if errors == "raise" or isinstance(exc, VersionMismatchError):
                            raise
                        results[k] = exc
                    if on_result is not None:
                        on_result(k, results[k])
                    bar.advance(job)
        except BaseException:
            self._client.cancel(futures)
            raise
        return results

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


def run_on_engine(fn: Callable[[Any], Any], items: Sequence[Any], description: str,
                  engine: EngineSpec = EMBEDDED) -> list[Any]:
    """``Engine.map`` on an engine of its own: the studies that map once."""
    with Engine(engine) as running:
        return running.map(fn, items, description)

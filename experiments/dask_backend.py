"""Run units of work on Dask: a LocalCluster of worker processes, or an existing cluster.

Dask is the optional extra `elegant-mj[dask]`; it is imported only when this backend is used.
Each unit builds its MuJoCo model inside the worker (`run_unit` does), so only the plain-dict
spec travels. Results are files in the unit's directory, so the workers of a remote cluster
must see the client's output directory at the same (absolute) path, e.g. a shared filesystem.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from elegant_mj.experiments.units import UnitFn, is_finished, run_unit

from elegant_mj.errors import ConfigError, SimulationError

RETRIES = 2
"""Extra attempts of a unit whose task raised. A unit whose worker *died* is rescheduled by
the scheduler itself (`distributed.scheduler.allowed-failures`, 3 by default)."""
_LOG_ENV = "DASK_LOGGING__DISTRIBUTED"


def _import_dask() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError("--backend dask needs Dask: pip install 'elegant-mj[dask]'") from None
    return distributed


@contextlib.contextmanager
def _quiet_dask() -> Iterator[None]:
    """Keep Dask's INFO chatter off the progress bar, here and in the workers.

    A dependency installs a root log handler, so `silence_logs` alone does not stop the
    `distributed` INFO records from propagating; spawned workers read the level from the env.
    """
    log = logging.getLogger("distributed")
    level, env = log.level, os.environ.get(_LOG_ENV)
    log.setLevel(logging.WARNING)
    os.environ[_LOG_ENV] = "warning"
    try:
        yield
    finally:
        log.setLevel(level)
        if env is None:
            os.environ.pop(_LOG_ENV, None)
        else:
            os.environ[_LOG_ENV] = env


@contextlib.contextmanager
def _client(dd: Any, workers: int | None, address: str | None) -> Iterator[Any]:
    if address:
        try:
            client = dd.Client(address, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    # One thread per worker process: a unit is single-threaded, CPU-bound Python + MuJoCo.
    # A random dashboard port, so that clusters of several users on one machine don't clash.
    with dd.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                         processes=True, dashboard_address=":0",
                         silence_logs=logging.WARNING) as cluster, dd.Client(cluster) as client:
        yield client


def _absolute(spec: dict[str, Any]) -> dict[str, Any]:
    # Workers may run in another working directory (or on another machine).
    return {**spec, "dir": str(Path(spec["dir"]).resolve())}


def run_on_dask(todo: list[dict[str, Any]], workers: int | None = None,
                address: str | None = None, desc: str = "runs", progress: bool = True,
                fn: UnitFn = run_unit, retries: int = RETRIES) -> None:
    """Run every spec of `todo` as one Dask task; return when all have finished.

    Every unit is waited for even after one fails, so that all that can finish are saved
    for `--resume`; then the first failure is raised.
    """
    dd = _import_dask()
    from tqdm import tqdm

    specs = [_absolute(s) for s in todo]
    failures: list[tuple[str, BaseException]] = []
    with _quiet_dask(), _client(dd, workers, address) as client:
        bar = tqdm(total=len(specs), desc=f"{desc} (dask)", unit="run", disable=not progress,
                   dynamic_ncols=True)
        try:
            futures = {client.submit(fn, s, pure=False, retries=retries): s for s in specs}
            for fut in dd.as_completed(futures):
                name = futures[fut]["name"]
                try:
                    fut.result()
                except dd.KilledWorker:
                    failures.append((name, SimulationError(
                        f"Dask workers died repeatedly while running {name}; finished runs are "
                        "saved, continue with --resume")))
                except Exception as exc:  # the unit's own error, after its retries
                    failures.append((name, exc))
                bar.update(1)
        finally:
            bar.close()
    if failures:
        name, exc = failures[0]
        if isinstance(exc, SimulationError | ConfigError):
            raise exc
        raise SimulationError(f"{len(failures)} of {len(specs)} runs failed; first, {name}: "
                              f"{type(exc).__name__}: {exc}; finished runs are saved, "
                              "continue with --resume") from exc
    missing = [s["dir"] for s in specs if not is_finished(s)]
    if missing:
        raise ConfigError(f"the Dask workers finished but {missing[0]} (and {len(missing) - 1} "
                          "more) is not on this machine: a remote cluster needs the output "
                          "directory on a filesystem shared at the same path")

"""Run units of work on Dask: a LocalCluster of worker processes, or an existing cluster.

Dask is the optional extra `elegant-mj[dask]`; it is imported only when this backend is used.
Each unit builds its MuJoCo model inside the worker (`run_unit` does), so only the plain-dict
spec (with the client's calibration) travels there.

Results are shipped back to the client: a worker runs its unit in a scratch directory of its
own machine and returns the unit's files, which the client writes into the output directory.
So the workers need no shared filesystem, and the client is the only writer of the output
directory (a worker that dies, or outlives a killed client, cannot touch it). A retried unit
on the same machine resumes from its scratch directory; on another machine it starts over,
which gives the same result (runs are deterministic).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tempfile
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from elegant_mj.errors import ConfigError, SimulationError
from elegant_mj.experiments.units import Unit, WireFn, is_finished, run_shipped_unit
from elegant_mj.files import remove_tree, write_bytes_atomic
from elegant_mj.sim.cancel import Cancelled, stop_when

_RUNNING = frozenset({"executing", "long-running", "resumed"})
"""A worker's states of a task that is still wanted while it runs ("resumed": cancelled, then
asked for again)."""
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
    """Keep Dask's chatter off the progress bar, here and in the workers: a failure is told
    by the one error line. Warnings too: a cancelled unit's worker logs one per task
    ("Async instruction ... ended with CancelledError"), the nanny one per worker slow to
    close.

    A dependency installs a root log handler, so `silence_logs` alone does not stop the
    `distributed` records from propagating; spawned workers read the level from the env.
    """
    log = logging.getLogger("distributed")
    level, env = log.level, os.environ.get(_LOG_ENV)
    log.setLevel(logging.ERROR)
    os.environ[_LOG_ENV] = "error"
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
                         silence_logs=logging.ERROR) as cluster, dd.Client(cluster) as client:
        # Its worker processes end with this process, also after a kill -9: Dask sees to that
        # itself (tests/test_worker_lifetime.py checks it), unlike a ProcessPoolExecutor.
        yield client


def scratch_dir(spec: dict[str, Any], token: str) -> Path:
    """A unit's directory on the worker's machine, the same for every retry of one batch."""
    key = hashlib.sha256(f"{token}\0{spec['dir']}".encode()).hexdigest()[:20]
    return Path(tempfile.gettempdir()) / "elegant_mj-units" / key


def _released() -> Callable[[], bool]:
    """On a Dask worker: true once the scheduler no longer wants the task this thread runs.

    A cancelled future (`client.cancel`), or every future of a client that closed or died,
    is released by the scheduler, which tells the worker; the running task's state then
    leaves "executing", but Dask cannot stop its thread: the unit checks before each trial
    (`sim.cancel`) and stops itself."""
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:  # not on a worker (run_shipped called directly)
        return lambda: False
    key = worker.get_current_task()

    def released() -> bool:
        ts = worker.state.tasks.get(key)
        return ts is None or ts.state not in _RUNNING

    return released


_frozen: list[bool] = []


def _freeze_once() -> None:
    """Once per worker process, the objects of its imports (numba, scipy, MuJoCo: about a
    million) leave the garbage collector's care. A worker holding them took 3.3 s to exit on
    a cluster's close, the interpreter's last collections going over them (the nanny kills
    a worker after 4 s, with a warning); frozen, the close took 0.34 s. What a unit allocates
    afterwards is collected as usual."""
    if not _frozen:
        import gc

        gc.freeze()
        _frozen.append(True)


def run_shipped(spec: dict[str, Any], fn: WireFn, token: str) -> dict[str, Any]:
    """On a worker: run the unit in a scratch directory; return its result and its files."""
    _freeze_once()
    scratch = scratch_dir(spec, token)
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        with stop_when(_released()):
            result = fn({**spec, "dir": str(scratch)})
    except Cancelled:
        # Nobody waits for it (its client was interrupted or is gone). A new batch has a new
        # token, so nothing would resume from this scratch directory.
        remove_tree(scratch)
        raise
    files = {p.relative_to(scratch).as_posix(): p.read_bytes()
             for p in sorted(scratch.rglob("*")) if p.is_file()}
    remove_tree(scratch)
    return {"result": result, "files": files}


def write_back(spec: dict[str, Any], files: dict[str, bytes]) -> None:
    """Write a unit's shipped files into its directory, each atomically, `unit.json` (which
    marks the unit finished) last."""
    d = Path(spec["dir"])
    for name in sorted(files, key=lambda n: n == "unit.json"):
        path = d / name
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, files[name])


def _absolute(spec: dict[str, Any]) -> dict[str, Any]:
    # Workers may run in another working directory (or on another machine).
    return {**spec, "dir": str(Path(spec["dir"]).resolve())}


def run_on_dask(todo: list[dict[str, Any]], workers: int | None = None,
                address: str | None = None, desc: str = "runs", progress: bool = True,
                fn: WireFn = run_shipped_unit, retries: int = RETRIES
                ) -> list[dict[str, Any]]:
    """Run every spec of `todo` (a unit's wire form, `Unit.to_dict()`) as one Dask task; return
    what `fn` returned, in order of completion, when all have finished (their files written
    into their directories).

    Every unit is waited for even after one fails, so that all that can finish are saved
    for `--resume`; then the first failure is raised.
    """
    dd = _import_dask()
    from tqdm import tqdm

    specs = [_absolute(s) for s in todo]
    token = uuid.uuid4().hex
    failures: list[tuple[str, BaseException]] = []
    done: list[dict[str, Any]] = []
    with _quiet_dask(), _client(dd, workers, address) as client:
        bar = tqdm(total=len(specs), desc=f"{desc} (dask)", unit="run", disable=not progress,
                   dynamic_ncols=True)
        futures: dict[Any, dict[str, Any]] = {}
        try:
            for i, s in enumerate(specs):
                futures[client.submit(run_shipped, s, fn, token, pure=False, retries=retries,
                                      key=f"unit-{s['name']}-{token[:8]}-{i}")] = s
            for fut in dd.as_completed(futures):
                spec = futures[fut]
                name = spec["name"]
                try:
                    shipped = fut.result()
                    write_back(spec, shipped["files"])
                    done.append(shipped["result"])
                except dd.KilledWorker:
                    failures.append((name, SimulationError(
                        f"Dask workers died repeatedly while running {name}; finished runs are "
                        "saved, continue with --resume")))
                except Exception as exc:  # the unit's own error, after its retries
                    failures.append((name, exc))
                bar.update(1)
        except BaseException:
            # Interrupted (or an error of ours): nobody will wait for the rest. Cancelled, the
            # running units stop before their next trial, on our cluster or on another one.
            with contextlib.suppress(Exception):
                client.cancel(list(futures), force=True)
            raise
        finally:
            bar.close()
    if failures:
        name, exc = failures[0]
        if isinstance(exc, SimulationError | ConfigError):
            raise exc
        raise SimulationError(f"{len(failures)} of {len(specs)} runs failed; first, {name}: "
                              f"{type(exc).__name__}: {exc}; finished runs are saved, "
                              "continue with --resume") from exc
    missing = [s["dir"] for s in specs if not is_finished(Unit.from_dict(s))]
    if missing:
        raise SimulationError(f"the Dask workers finished but {missing[0]} (and "
                              f"{len(missing) - 1} more) holds no finished unit; continue "
                              "with --resume")
    return done

"""The process backend: one pool of worker processes for a whole batch of units.

The workers are forked once and live for the batch (the imports and the compiled loop come
with the fork; nothing is re-imported per unit), and they die with the process that started
them (`lifeline`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from elegant_mj.errors import SimulationError
from elegant_mj.experiments.lifeline import die_with_parent
from elegant_mj.experiments.units import UnitFn, run_unit


class StoppablePool(ProcessPoolExecutor):
    """A process pool whose workers are stopped at once when its block ends on an error or a
    signal. The default shutdown lets running units finish (146 s after a SIGTERM to
    `reproduce` in one test). A stopped worker exits at its next Python bytecode, never
    inside a held write (`files.signals_held`), so every finished trial is on disk and
    `--resume` continues from the last checkpoint."""

    def stop(self) -> None:
        # The executor keeps its worker processes here; there is no public call for this
        # before Python 3.14's terminate_workers().
        for proc in list((getattr(self, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                proc.terminate()

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool | None:
        if exc_type is not None:
            self.stop()
            self.shutdown(wait=True, cancel_futures=True)
            return None
        return super().__exit__(exc_type, exc, tb)


def run_on_processes(todo: list[dict[str, Any]], workers: int | None, desc: str = "runs",
                     progress: bool = True, fn: UnitFn = run_unit,
                     on_started: Callable[[], None] | None = None) -> list[dict[str, Any]]:
    """Run every spec of `todo` on a process pool; return what `fn` returned, in order of
    completion. Raises SimulationError if a worker process dies. `on_started` is called once
    every unit is submitted: a fork-context pool has forked all its workers by then."""
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc=desc, unit="run", disable=not progress, dynamic_ncols=True)
    done: list[dict[str, Any]] = []
    ex = StoppablePool(max_workers=workers, initializer=die_with_parent,
                       initargs=(os.getpid(),))
    try:
        futures: dict[Future[dict[str, Any]], dict[str, Any]] = {
            ex.submit(fn, s): s for s in todo}
        if on_started is not None:
            on_started()
        for fut in as_completed(futures):
            try:
                done.append(fut.result())
            except BrokenProcessPool:
                # The pool cannot tell which unit's process died; every unfinished unit
                # fails with it, so name the count, not a culprit.
                raise SimulationError(
                    f"a worker process died (killed, out of memory or a crash in native "
                    f"code) with {len(todo) - len(done)} of {len(todo)} runs unfinished; "
                    f"finished runs are saved, continue with --resume") from None
            bar.update(1)
    except BaseException:
        # On an error or an interrupt, drop the queued units and stop the running ones at
        # once; what they finished is saved for --resume.
        ex.stop()
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        ex.shutdown(wait=True)
        bar.close()
    return done

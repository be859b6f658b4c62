"""The process backend: one pool of worker processes for a whole batch of units.

The workers are forked once and live for the batch (the imports and the compiled loop come
with the fork; nothing is re-imported per unit), and they die with the process that started
them (`lifeline`).
"""

from __future__ import annotations

import contextlib
import os
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from elegant_mj.errors import SimulationError
from elegant_mj.experiments.lifeline import die_with_parent
from elegant_mj.experiments.units import WireFn, run_shipped_unit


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


def _worlds(todo: list[dict[str, Any]]) -> tuple[str, ...]:
    """The worlds (`world.kind`) of a batch's units, each once (a sweep may mix both): from
    an experiment unit's saved "config", or a learner unit's `Config` ("cfg")."""
    kinds = {s["cfg"].world.kind if "cfg" in s
             else str(s.get("config", {}).get("world", {}).get("kind", "physical"))
             for s in todo}
    return tuple(sorted(kinds)) or ("physical",)


def _start_worker(parent: int, worlds: tuple[str, ...]) -> None:
    """A worker's start: it dies with `parent`, and has the compiled loop of each of the
    batch's worlds (inherited from a parent that prepared it; otherwise loaded or compiled
    here, once, before its first unit)."""
    from elegant_mj.config import Config
    from elegant_mj.sim.world import prepare_loop

    die_with_parent(parent)
    for kind in worlds:
        cfg = Config()
        cfg.world.kind = kind
        prepare_loop(cfg)


def run_on_processes(todo: list[dict[str, Any]], workers: int | None, desc: str = "runs",
                     progress: bool = True, fn: WireFn = run_shipped_unit
                     ) -> list[dict[str, Any]]:
    """Run every spec of `todo` on a process pool; return what `fn` returned, in order of
    completion. Raises SimulationError if a worker process dies."""
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc=desc, unit="run", disable=not progress, dynamic_ncols=True)
    done: list[dict[str, Any]] = []
    ex = StoppablePool(max_workers=workers, initializer=_start_worker,
                       initargs=(os.getpid(), _worlds(todo)))
    try:
        futures: dict[Future[dict[str, Any]], dict[str, Any]] = {
            ex.submit(fn, s): s for s in todo}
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

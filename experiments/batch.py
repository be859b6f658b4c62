"""Run a batch of units on a backend: the process pool or Dask.

`units` defines what a unit is; `pool` and `dask_backend` run them; this module chooses
between the two, so that neither backend imports the other or this dispatcher (no cycle).
"""

from __future__ import annotations

import functools
from typing import Any

from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.units import (
    Unit,
    UnitFn,
    check_finished_files,
    check_unit_files,
    clear_stale,
    is_finished,
    load_unit,
    on_wire,
    run_unit,
    with_calibrations,
)


def run_units(specs: list[Unit], backend: Backend = Backend(resume=True), *,
              desc: str = "runs", fn: UnitFn = run_unit,
              timings: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Run every unfinished unit (every unit without `backend.resume`) on `backend`; return
    all units' results in the order of `specs`.

    `fn` runs one unit (default `run_unit`; the studies pass `run_study_unit`). Every unit
    carries its configuration's calibration, computed here once per physics key.
    `timings`, if given, receives the "timing" entry of each unit run now.
    """
    resume = backend.resume
    todo = [s for s in specs if not (resume and is_finished(s))]
    for s in specs:  # all checked before any unit is cleared or run
        if s in todo:
            check_unit_files(s)
        else:
            check_finished_files(s)
    for s in todo:
        clear_stale(s, resume)
    # On the wire as plain dicts (Unit.to_dict), rebuilt and checked by the worker.
    wire = [u.to_dict() for u in with_calibrations(todo)]
    shipped = functools.partial(on_wire, fn)
    done: list[dict[str, Any]] = []
    if wire and backend.kind == "dask":
        from elegant_mj.experiments.dask_backend import run_on_dask

        done = run_on_dask(wire, workers=backend.workers, address=backend.address, desc=desc,
                           progress=backend.progress, fn=shipped)
    elif wire:
        from elegant_mj.experiments.pool import run_on_processes

        done = run_on_processes(wire, backend.workers, desc, backend.progress, shipped)
    if timings is not None:
        timings.extend(r["timing"] for r in done if isinstance(r, dict) and "timing" in r)
    return [load_unit(s) for s in specs]

"""The executors of the reproduction's analysis: two forked processes, or inline calls with
`--workers 1`."""

from __future__ import annotations

import os
from typing import Any


class _Inline:
    """An executor that runs each call when submitted (`--workers 1`)."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Any, *args: Any) -> Any:
        from concurrent.futures import Future

        f: Future[Any] = Future()
        f.set_result(fn(*args))
        return f


def analysis_pool(workers: int | None) -> Any:
    """Two forked processes for the analyses and replays, or inline ones with `--workers 1`."""
    if workers == 1 or (os.cpu_count() or 1) < 2:
        return _Inline()
    import multiprocessing

    from elegant_mj.experiments.lifeline import die_with_parent
    from elegant_mj.experiments.pool import StoppablePool

    # Stoppable: a signal stops the analyses at once instead of waiting for them.
    return StoppablePool(max_workers=2, mp_context=multiprocessing.get_context("fork"),
                         initializer=die_with_parent, initargs=(os.getpid(),))

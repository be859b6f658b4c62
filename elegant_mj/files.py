"""Writing files so that a failure (disk full, file too large, a kill) leaves the old file intact.

Each writer goes to a temporary file beside the target and renames it over the target only when
the write has succeeded; a failed write removes its temporary file.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

_HELD = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Defer SIGINT/SIGTERM to the end of the block. An interrupt raised inside a library's
    writer (numpy's zip writer, say) can be masked by the error its own clean-up then raises,
    which turned a Ctrl-C during a checkpoint into exit 2 instead of 130; held, it arrives
    once the file is whole, at a point where the CLI turns it into its exit code."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def write_atomic(path: Path, write: Callable[[IO[bytes]], None], suffix: str = ".tmp") -> None:
    """Call `write(fh)` on a temporary file, then replace `path` with it, signals held."""
    with signals_held():
        _write_atomic(path, write, suffix)


def _write_atomic(path: Path, write: Callable[[IO[bytes]], None], suffix: str) -> None:
    tmp = path.with_name(path.name + suffix)
    try:
        with open(tmp, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def write_text_atomic(path: Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))

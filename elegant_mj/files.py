"""Writing files so that a failure (disk full, file too large, a kill) leaves the old file intact.

Each writer goes to a temporary file beside the target and renames it over the target only when
the write has succeeded; a failed write removes its temporary file.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

_HELD = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Defer SIGINT/SIGTERM to the end of the block. An interrupt raised inside a library's
    writer (numpy's zip writer, say) can be masked by the error its own clean-up then raises,
    which turned a Ctrl-C during a checkpoint into exit 2 instead of 130; held, it arrives
    once the file is whole, at a point where the CLI turns it into its exit code.

    In the main thread the Python-level handlers are swapped for one that only notes the
    signal, which is raised again after the block. Blocking the signal with a thread mask is
    not enough there: the kernel then hands a process-directed signal to any other thread
    (tqdm's monitor, a pool's manager), and Python still runs the handler in the main thread,
    inside the block. Other threads never run Python signal handlers; they mask."""
    if threading.current_thread() is not threading.main_thread():
        if not hasattr(signal, "pthread_sigmask"):
            yield
            return
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        return
    caught: list[int] = []

    def note(signum: int, _frame: object) -> None:
        if signum not in caught:
            caught.append(signum)

    old = {s: signal.getsignal(s) for s in _HELD}
    held = [s for s, h in old.items() if h is not None]  # None: set outside Python; left be
    for s in held:
        signal.signal(s, note)
    try:
        yield
    finally:
        for s in held:
            signal.signal(s, old[s])
        for s in caught:
            signal.raise_signal(s)  # handled now, by the handler the block found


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

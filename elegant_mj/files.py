"""The one writer: every file the project writes goes through this module.

- Whole files (`write_atomic`, `write_text_atomic`, `write_bytes_atomic`, `save_figure`,
  `atomic_path`) go to a temporary file made by `tempfile` in the target's directory, under a
  name no user's file has, and are renamed over the target only when the write has succeeded;
  a failed write removes its temporary file, so a full disk, a file-size limit or a kill leaves
  the old file intact (a hard kill can leave a hidden `.NAME.*.tmp*` file, never a torn target).
- Files that grow as a run goes (`trials.jsonl`, `rollouts.jsonl`) are opened with
  `open_append`/`open_stream`; the readers drop a line torn by a kill.
- `move` and `remove` are for the project's own files only.

ruff's banned-api rule (pyproject.toml) refuses the raw calls (os.replace, numpy.save, ...)
everywhere else, and tests/test_one_writer.py the methods and builtins ruff cannot see
(Path.write_text, open(..., "w"), savefig).
"""

from __future__ import annotations

import _signal
import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

_HELD = (int(signal.SIGINT), int(signal.SIGTERM))


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()
"""What `open(path, "w")` would give a new file; `mkstemp` makes its files 0600."""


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

    # `_signal`, the C module `signal` wraps: its `signal`/`getsignal` convert every handler to
    # and from enums, 27 us for this block against 4 us here. Every trial holds signals twice
    # (its line, its log), which is a tenth of a kinematic trial's Python. Same handlers.
    old = {s: _signal.getsignal(s) for s in _HELD}
    held = [s for s, h in old.items() if h is not None]  # None: set outside Python; left be
    for s in held:
        _signal.signal(s, note)
    try:
        yield
    finally:
        for s in held:
            _signal.signal(s, old[s])
        for s in caught:
            signal.raise_signal(s)  # handled now, by the handler the block found


def _temp_beside(path: Path) -> tuple[int, Path]:
    """A new file in `path`'s directory whose name no other file has (O_EXCL, random part);
    it keeps `path`'s suffix for writers that choose a format by it (imageio, matplotlib)."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                suffix=f".tmp{path.suffix}")
    os.fchmod(fd, _MODE)
    return fd, Path(name)


def _discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside `path` for a writer that opens files itself (the MCAP SDK, a
    video encoder); renamed over `path` when the block ends without an error, removed
    otherwise. Signals are held only around the rename (the block may run for long)."""
    path = Path(path)
    fd, tmp = _temp_beside(path)
    os.close(fd)
    try:
        yield tmp
        with signals_held():
            os.replace(tmp, path)
    except BaseException:
        _discard(tmp)
        raise


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], None], *,
                 hold_signals: bool = True) -> None:
    """Call `write(fh)` on a temporary file, then replace `path` with it, signals held (a
    long write, e.g. `log recover`, passes hold_signals=False: an interrupt then discards
    the temporary file and leaves `path` as it was)."""
    path = Path(path)
    with signals_held() if hold_signals else contextlib.nullcontext():
        fd, tmp = _temp_beside(path)
        try:
            with os.fdopen(fd, "wb") as fh:
                write(fh)
            os.replace(tmp, path)
        except BaseException:
            _discard(tmp)
            raise


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    write_atomic(path, lambda fh: fh.write(data))


def write_text_atomic(path: str | Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))


def write_text_in_place(path: str | Path, text: str) -> None:
    """Write to an existing device or pipe (/dev/stdout, a FIFO the user named), which must
    not be renamed over; regular files go through `write_text_atomic`."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


def save_npy(path: str | Path, array: Any) -> None:
    """numpy.save, atomically (numpy writes to the open file, adding no suffix)."""
    import numpy as np

    write_atomic(path, lambda fh: np.save(fh, array))


def save_npz(path: str | Path, **arrays: Any) -> None:
    import numpy as np

    write_atomic(path, lambda fh: np.savez(fh, **arrays))


def save_figure(fig: Any, path: str | Path, **savefig_kw: Any) -> None:
    """`fig.savefig`, atomically; the format is the path's suffix, as matplotlib picks it."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or None
    write_atomic(path, lambda fh: fig.savefig(fh, format=fmt, **savefig_kw))


def open_append(path: str | Path) -> IO[str]:
    """A file that grows by whole lines (trials.jsonl); created if missing."""
    return open(path, "a", encoding="utf-8")


def open_stream(path: str | Path) -> IO[str]:
    """A new text file written as a command goes (rollouts.jsonl); replaces an old one."""
    return open(path, "w", encoding="utf-8")


def open_binary_stream(path: str | Path) -> IO[bytes]:
    """A new binary file written as a command goes (log.mcap, record by record); replaces an
    old one."""
    return open(path, "wb")


def truncate(path: str | Path, size: int) -> None:
    """Cut one of the project's growing files back to its checked prefix."""
    os.truncate(path, size)


def move(src: str | Path, dst: str | Path) -> None:
    """Rename one of the project's own files (e.g. log.mcap -> log.mcap.prev)."""
    os.replace(src, dst)


def remove(path: str | Path) -> None:
    """Delete one of the project's own files, if it is there."""
    Path(path).unlink(missing_ok=True)


def remove_tree(path: str | Path) -> None:
    """Delete a scratch directory the project made (a Dask unit's, a benchmark's)."""
    import shutil

    shutil.rmtree(path, ignore_errors=True)


def probe_writable(directory: str | Path) -> None:
    """Create and remove one temporary file in `directory`; raises the OSError if it cannot."""
    fd, name = tempfile.mkstemp(dir=directory, prefix=".elegant-mj-probe-")
    os.close(fd)
    os.unlink(name)

"""Output paths checked before any simulation starts, so that a bad one costs nothing.

A path is refused when it is empty, is the wrong kind of file, lies under a file, has a name
longer than the filesystem allows, or sits where nothing can be written (a read-only
filesystem, /proc, ...). Writability is probed by creating and removing one temporary file in
the nearest existing directory; nothing else is created (`--out` and its missing parents are
made when the run starts).
"""

from __future__ import annotations

import os
from pathlib import Path

from elegant_mj.errors import OutputPathError
from elegant_mj.files import probe_writable


def _nearest_existing(p: Path) -> Path:
    for anc in (p, *p.parents):
        if os.path.lexists(anc):
            return anc
    return Path(".")  # pragma: no cover - "/" or "." always exists


def _check_names(p: Path, flag: str, base: Path) -> None:
    try:
        name_max = os.pathconf(base if base.is_dir() else base.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    for part in p.parts:
        if len(os.fsencode(part)) > name_max:
            raise OutputPathError(f"{flag} {_show(p)}: the name {_show(Path(part))} is longer "
                                  f"than the {name_max} bytes the filesystem allows")
    if len(os.fsencode(os.path.abspath(p))) >= 4096:
        raise OutputPathError(f"{flag} {_show(p)}: the path is longer than 4096 bytes")


def _show(p: Path) -> str:
    s = str(p)
    return s if len(s) <= 80 else s[:38] + "..." + s[-38:]


def _probe(d: Path, flag: str, p: Path) -> None:
    try:
        probe_writable(d)
    except OSError as exc:
        raise OutputPathError(f"{flag} {_show(p)}: cannot write in {_show(d)} "
                              f"({exc.strerror or exc})") from None


def check_out_dir(text: str, flag: str = "--out") -> Path:
    """The directory `text`, if it is or can become a writable directory."""
    if not text.strip():
        raise OutputPathError(f"{flag} is empty; give a directory")
    p = Path(text)
    try:
        anc = _nearest_existing(p)
        _check_names(p, flag, anc)
        if anc == p:
            if not p.is_dir():
                raise OutputPathError(f"{flag} {_show(p)} exists and is not a directory")
        elif not anc.is_dir():
            raise OutputPathError(f"{flag} {_show(p)} lies under {_show(anc)}, which is not "
                                  f"a directory")
        _probe(anc, flag, p)
    except OSError as exc:
        raise OutputPathError(f"{flag} {_show(p)}: {exc.strerror or exc}") from None
    return p


def check_out_file(text: str, flag: str) -> Path:
    """The file `text`, if it can be written: not a directory, and its directory is (or can be
    made, like `--out`) a writable directory. An existing special file (/dev/null, a pipe) is
    written as it is."""
    if not text.strip():
        raise OutputPathError(f"{flag} is empty; give a file name")
    p = Path(text)
    try:
        anc = _nearest_existing(p)
        _check_names(p, flag, anc)
        if anc == p:
            if p.is_dir():
                raise OutputPathError(f"{flag} {_show(p)} is a directory")
            if not p.is_file():
                return p  # a device or pipe: no temporary file beside it
            _probe(p.parent, flag, p)
            return p
        if not anc.is_dir():
            raise OutputPathError(f"{flag} {_show(p)} lies under {_show(anc)}, which is not "
                                  f"a directory")
        _probe(anc, flag, p)
    except OSError as exc:
        raise OutputPathError(f"{flag} {_show(p)}: {exc.strerror or exc}") from None
    return p


def check_run_file(out: Path, name: str, flag: str) -> None:
    """A file the run writes inside `out` (e.g. log.mcap) must be a regular file if it exists
    (a directory cannot be written, a device or FIFO must not be renamed over)."""
    p = out / name
    if p.is_dir():
        raise OutputPathError(f"{flag}: {_show(p)} is a directory")
    if os.path.lexists(p) and not p.is_file():
        raise OutputPathError(f"{flag}: {_show(p)} is not a regular file")

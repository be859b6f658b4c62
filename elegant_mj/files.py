"""Writing files so that a failure (disk full, file too large, a kill) leaves the old file intact.

Each writer goes to a temporary file beside the target and renames it over the target only when
the write has succeeded; a failed write removes its temporary file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import IO


def write_atomic(path: Path, write: Callable[[IO[bytes]], None], suffix: str = ".tmp") -> None:
    """Call `write(fh)` on a temporary file, then replace `path` with it."""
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

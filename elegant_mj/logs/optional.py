"""A run's MCAP log when its configuration asks for one (`log.mcap`), and nothing otherwise.

Light to import: the log's own modules (mcap, protobuf, the 3D scene built from the MuJoCo
model) load only when a log is written, so a unit without one, in either world, never pays for
them (0.14-0.17 s in each worker before; the kinematic world's workers then imported MuJoCo
for nothing).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from elegant_mj.config import Config


@contextlib.contextmanager
def optional_logger(cfg: Config, path: str | Path, **kwargs: Any) -> Iterator[Any]:
    """`run_logger(cfg, path)` if `cfg.log.mcap`, else None; closed on leaving the block."""
    if not cfg.log.mcap:
        yield None
        return
    from elegant_mj.logs.run_logger import run_logger

    logger = run_logger(cfg, path, **kwargs)
    try:
        yield logger
    finally:
        logger.close()

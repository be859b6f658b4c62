"""How a batch of units runs: one frozen value that every experiment, study, sweep and
comparison takes, instead of five arguments threaded through each of them: where (`kind`,
`workers`, `address`), whether it continues a directory's finished units (`resume`), and
whether it shows progress. The command line builds one per command (`cli.commands._backend`).
"""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass, replace

from elegant_mj.errors import ConfigError

KINDS = ("process", "dask")

# tcp only: tls://, ucx:// and ws:// need a security or transport configuration this package
# does not take, and ended in "internal error" inside Dask's client.
_ADDRESS = re.compile(r"(tcp://)?([A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})")


@dataclass(frozen=True)
class Backend:
    kind: str = "process"
    """"process": a local process pool; "dask": a Dask cluster (`address`, else a local one)."""
    workers: int | None = None
    """Worker processes (default: all cores)."""
    address: str | None = None
    """The Dask scheduler, tcp://HOST:PORT (kind "dask" only)."""
    resume: bool = False
    """Keep the finished units of the output directory and run only the missing ones."""
    progress: bool = True
    """Progress bars on stderr."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"unknown backend {self.kind!r} (choose {' or '.join(KINDS)})")
        w = self.workers
        if w is not None:
            if isinstance(w, bool) or not isinstance(w, numbers.Integral) or w < 1:
                raise ConfigError(f"--workers must be an integer of at least 1, got {w!r}")
            object.__setattr__(self, "workers", int(w))  # a numpy integer, say: plain int
        for name in ("resume", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"Backend.{name} must be True or False, "
                                  f"got {getattr(self, name)!r}")
        a = self.address
        if a is None:
            return
        if self.kind != "dask":
            raise ConfigError("--address is a Dask scheduler address; it needs --backend dask")
        m = _ADDRESS.fullmatch(a) if isinstance(a, str) else None
        if m is None or not 1 <= int(m.group(3)) <= 65535:
            raise ConfigError(f"--address {a!r} is not a tcp:// Dask scheduler address "
                              f"(e.g. tcp://host:8786; other schemes are not supported)")

    def with_(self, **changes: object) -> Backend:
        """A copy with `changes` (e.g. `resume=True`), checked again."""
        return replace(self, **changes)  # type: ignore[arg-type]

"""Disk faults under the foxglove SDK's writer, as one OSError.

When a write fails (file too large, disk full, an I/O error) the SDK does not raise: it logs
one warning per message it could not write, through Python's `logging` ("error logging
message: McapError(Io(Os { code: 27, ... }))", hundreds per trial), and from then on raises a
RuntimeError ("attempted another write after a write method failed") at the next flush.
`WriteFailures` holds those warnings back, keeps the first one's errno, and `check()` raises
it as an OSError naming the log, which the command line reports in one line (exit 2). What
is in the file up to the failure stays readable by `elegant-mj log recover`.
"""

from __future__ import annotations

import errno
import logging
import os
import re
from pathlib import Path

SDK_LOGGER = "foxglove.log_sink_set"
"""The logger the SDK's sinks report write errors to (foxglove-sdk 0.30)."""
_CODE = re.compile(r"\bcode: (\d+)")


class WriteFailures(logging.Filter):
    """A filter on the SDK's logger that swallows its write-error warnings, keeping the first."""

    def __init__(self, path: str | Path) -> None:
        super().__init__()
        self.path = str(path)
        self.first: OSError | None = None

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if "McapError" not in text and "error logging message" not in text:
            return True
        if self.first is None:
            m = _CODE.search(text)
            code = int(m.group(1)) if m else errno.EIO
            self.first = OSError(code, os.strerror(code), self.path)
        return False

    def install(self) -> WriteFailures:
        logging.getLogger(SDK_LOGGER).addFilter(self)
        return self

    def remove(self) -> None:
        logging.getLogger(SDK_LOGGER).removeFilter(self)

    def check(self) -> None:
        """Raise the first write failure, if there was one."""
        if self.first is not None:
            raise OSError(self.first.errno, self.first.strerror, self.path)

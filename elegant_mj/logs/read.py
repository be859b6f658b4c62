"""Reading MCAP files tolerantly, with the mcap library's reader: a file cut short by a kill (no
summary, no footer, a torn last chunk) is read up to its last whole record."""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from elegant_mj.errors import ElegantError

MAGIC = b"\x89MCAP0\r\n"
RECORD_LIMIT = 1 << 30
"""Largest record read: a corrupt length must not allocate gigabytes."""
READ_ERRORS = (McapError, ValueError, struct.error, EOFError, KeyError, IndexError,
               zstandard.ZstdError, RuntimeError, MemoryError)
"""What the mcap reader raises on a damaged or truncated record."""


class LogFileError(ElegantError):
    """An MCAP log is missing, is not MCAP, or cannot be read or written."""


def check_file(path: str | Path) -> Path:
    """The path, if it names a readable file that starts like MCAP; else LogFileError."""
    p = Path(path)
    if p.exists() and not p.is_dir() and not p.is_file():  # a FIFO would block the read
        raise LogFileError(f"{p} is not a regular file, not an MCAP file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(len(MAGIC))
    except FileNotFoundError:
        raise LogFileError(f"MCAP file {p} does not exist") from None
    except IsADirectoryError:
        raise LogFileError(f"{p} is a directory, not an MCAP file") from None
    except OSError as exc:
        raise LogFileError(f"cannot read {p}: {exc.strerror or exc}") from None
    if head != MAGIC:
        if not head:
            raise LogFileError(f"{p} is empty")
        if MAGIC.startswith(head):
            raise LogFileError(f"{p} is {len(head)} bytes long, shorter than the MCAP magic")
        raise LogFileError(f"{p} is not an MCAP file (bad magic)")
    return p


@dataclass
class Scan:
    """What a tolerant pass over a file found besides its messages."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    footer: bool = False
    stopped: str | None = None
    """Why reading stopped before the footer, or None."""
    good_bytes: int = 0
    """Bytes up to the end of the last record that could be read."""

    def topic(self, channel_id: int) -> str | None:
        c = self.channels.get(channel_id)
        return c.topic if c is not None else None


def scan_messages(path: str | Path, scan: Scan) -> Iterator[Message]:
    """Messages in file order, reading until the footer or the first damaged record (a file cut
    short by a kill, or corrupt). Everything else found is put in `scan`."""
    p = check_file(path)
    with open(p, "rb") as fh:
        records = StreamReader(fh, validate_crcs=True, record_size_limit=RECORD_LIMIT).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except READ_ERRORS as exc:
                scan.stopped = _reason(exc, os.fstat(fh.fileno()).st_size, scan.good_bytes)
                break
            scan.good_bytes = fh.tell()
            if isinstance(rec, Message):
                yield rec
            elif isinstance(rec, Schema):
                scan.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                scan.channels.setdefault(rec.id, rec)
            elif isinstance(rec, Header):
                scan.header = rec
            elif isinstance(rec, Metadata):
                scan.metadata.append(rec)
            elif isinstance(rec, Attachment):
                scan.attachments.append(rec)
            elif isinstance(rec, Footer):
                scan.footer = True


def _reason(exc: BaseException, size: int, good: int) -> str:
    if isinstance(exc, EOFError) or type(exc).__name__ == "EndOfFile" or good >= size:
        return (f"file ends without a footer; records readable up to byte {good} of {size} "
                f"(not closed: killed?)")
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return f"damaged or cut-off record after byte {good} of {size}: {text}"

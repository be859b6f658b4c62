"""Reading MCAP files tolerantly, with the mcap library's reader: a file cut short by a kill (no
summary, no footer, a torn last chunk) is read up to its last whole record."""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import zstandard
from mcap.exceptions import McapError
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk

from elegant_mj.errors import ElegantError

MAGIC = b"\x89MCAP0\r\n"
RECORD_LIMIT = 256 << 20
"""Largest record, field or decompressed chunk read (bytes): a corrupt or foreign length must
not allocate gigabytes. This project's chunks are about 1 MB."""
READ_ERRORS = (McapError, ValueError, struct.error, EOFError, KeyError, IndexError,
               zstandard.ZstdError, RuntimeError, MemoryError, OverflowError)
"""What the mcap reader raises on a damaged or truncated record."""


class BoundedFile:
    """A binary file whose reads never allocate more than it has left, nor more than
    RECORD_LIMIT: the mcap reader reads whatever length a record declares (a 2.6 kB file
    that declares a 2**60-byte field), and skips unknown records with no end in sight (a
    sparse file's holes read as records of opcode 0 and length 0, a billion of them). A
    zero opcode, which MCAP reserves and no writer emits, stops the read as damage."""

    def __init__(self, fh: BinaryIO) -> None:
        self._fh = fh
        self._size = os.fstat(fh.fileno()).st_size

    def read(self, n: int | None = -1) -> bytes:
        left = max(0, self._size - self._fh.tell())
        want = left if n is None or n < 0 else min(n, left)
        if want > RECORD_LIMIT:
            raise McapError(f"a record declares {want} bytes, more than the {RECORD_LIMIT} "
                            f"this reader takes")
        data = self._fh.read(want)
        if n == 1 and data == b"\x00":
            raise McapError("record opcode 0 (a zero-filled or sparse region, not MCAP)")
        return data

    def __getattr__(self, name: str) -> Any:
        return getattr(self._fh, name)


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
    with open(p, "rb") as raw:
        fh = BoundedFile(raw)
        records = _records(StreamReader(fh, validate_crcs=True, emit_chunks=True,  # type: ignore[arg-type]
                                        record_size_limit=RECORD_LIMIT).records)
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


def _records(records: Iterator[Any]) -> Iterator[Any]:
    """The records, each chunk's opened here after its declared sizes are checked: the mcap
    library decompresses a zstd chunk to the size its frame declares, whatever that is."""
    for rec in records:
        if isinstance(rec, Chunk):
            yield from breakup_chunk(_checked_chunk(rec), validate_crc=True)
        else:
            yield rec


def _checked_chunk(chunk: Chunk) -> Chunk:
    size = chunk.uncompressed_size
    if size > RECORD_LIMIT:
        raise McapError(f"a chunk declares {size} bytes uncompressed, more than the "
                        f"{RECORD_LIMIT} this reader takes")
    if chunk.compression == "zstd":
        declared = zstandard.frame_content_size(chunk.data)
        if declared > size:
            raise McapError(f"a zstd chunk's frame declares {declared} bytes, its chunk "
                            f"{size}")
    elif chunk.compression not in ("", "zstd"):
        raise McapError(f"chunk compression {chunk.compression!r} is not read here "
                        f"(zstd or none)")
    return chunk

"""MCAP file plumbing: a fast chunked writer, a tolerant reader, `log info` and `log recover`.

Why a writer of our own. `mcap.writer.Writer.add_message` costs about 10 us per message in
Python (the foxglove-sdk's `Channel.log`, 1-2 us). A logged frame has four messages and the
closed loop spends about 40 us per frame at 100 Hz, so either would cost 25-100 % of a run.
`ChunkWriter` instead takes a whole trial of ready-made Message records as one numpy byte array
(`Block`, built by `mcap_log` from fixed-layout templates) and writes it as complete, compressed
chunks plus their message indexes, in one system call. Every other record is serialised by
`mcap.records`, so the file is standard MCAP (chunk and message indexes, statistics, summary
offsets, CRCs) and opens in Foxglove and any MCAP reader.

Crash safety.
- Each `write` call (one trial) is one `write(2)` and a flush, with SIGINT and SIGTERM held so
  that Ctrl-C cannot cut a batch in half; what the OS has is recoverable after `kill -9`.
- `close` first truncates anything past the last complete batch, then writes the summary and
  the footer, so a file closed after an exception or an interrupt is valid.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import struct
import sys
import threading
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader

from elegant_mj.errors import ElegantError

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 512 * 1024
"""Target uncompressed chunk size, bytes. Small enough that Foxglove decompresses little to seek,
large enough that zstd compresses the repetitive frames well."""
ZSTD_LEVEL = -1
"""A fast zstd setting: about 7:1 on these frames, a few percent less than level 3 at 1.5 to 2
times the speed."""
_MSG_HDR_STRUCT = struct.Struct("<BQHIQQ")
_MSG_INDEX_HDR = struct.Struct("<BQHI")
_RECORD_LIMIT = 1 << 30
"""Largest record the tolerant reader will load: a corrupt length must not allocate gigabytes."""


class LogFileError(ElegantError):
    """An MCAP log is missing, is not MCAP, or cannot be read or written."""


# ---- writing ----------------------------------------------------------------------------------
MESSAGE_HEADER = 31
"""Bytes of a Message record before its payload: opcode, length, channel, sequence, two times."""
LOG_TIME_AT = 15
PUBLISH_TIME_AT = 23


def message_record(channel: int, log_time: int, data: bytes, sequence: int = 0,
                   publish_time: int | None = None) -> bytes:
    """One complete Message record."""
    return _MSG_HDR_STRUCT.pack(int(Opcode.MESSAGE), 22 + len(data), channel, sequence, log_time,
                                log_time if publish_time is None else publish_time) + data


@dataclass
class Block:
    """`n` rows of complete Message records (see `message_record`). Row i holds one message per
    entry: entry j is on channel `channels[j]` at byte `offsets[j]` of the row. Every message of
    row i is logged at `times[i]` ns; times ascend. A trial's frames are one block."""

    rows: np.ndarray
    channels: list[int]
    offsets: list[int]
    times: np.ndarray

    @classmethod
    def message(cls, channel: int, time_ns: int, data: bytes) -> Block:
        rec = np.frombuffer(message_record(channel, time_ns, data), np.uint8).reshape(1, -1)
        return cls(rec, [channel], [0], np.array([time_ns], np.int64))

    def __len__(self) -> int:
        return len(self.times)

    def slice(self, a: int, b: int) -> Block:
        return Block(self.rows[a:b], self.channels, self.offsets, self.times[a:b])


class _Chunk:
    """Message records collected for one chunk; message index entries are made at the end."""

    def __init__(self) -> None:
        self.parts: list[Any] = []
        self.size = 0
        self.count = 0
        self.t0 = 2**64 - 1
        self.t1 = 0
        self.pieces: list[tuple[int, Block]] = []
        self.raw: dict[int, tuple[list[int], list[int]]] = {}

    def add_block(self, block: Block) -> None:
        self.pieces.append((self.size, block))
        self.parts.append(block.rows)
        self.size += block.rows.size
        self.count += len(block) * len(block.channels)
        self.t0 = min(self.t0, int(block.times[0]))
        self.t1 = max(self.t1, int(block.times[-1]))

    def add_record(self, record: bytes, channel: int, log_time: int) -> None:
        times, offs = self.raw.setdefault(channel, ([], []))
        times.append(log_time)
        offs.append(self.size)
        self.parts.append(record)
        self.size += len(record)
        self.count += 1
        self.t0 = min(self.t0, log_time)
        self.t1 = max(self.t1, log_time)

    def index(self) -> dict[int, np.ndarray]:
        """Per channel, (k, 2) little-endian uint64 (log time, offset) pairs in time order."""
        times: dict[int, list[np.ndarray]] = {}
        offs: dict[int, list[np.ndarray]] = {}
        for base, b in self.pieces:
            rows = base + np.arange(len(b), dtype=np.int64) * b.rows.shape[1]
            for ch, off in zip(b.channels, b.offsets, strict=True):
                times.setdefault(ch, []).append(b.times)
                offs.setdefault(ch, []).append(rows + off)
        for ch, (t, o) in self.raw.items():
            times.setdefault(ch, []).append(np.asarray(t, np.int64))
            offs.setdefault(ch, []).append(np.asarray(o, np.int64))
        out = {}
        for ch in sorted(times):
            t = np.concatenate(times[ch])
            o = np.concatenate(offs[ch])
            pairs = np.empty((len(t), 2), "<u8")
            if len(t) > 1 and np.any(t[1:] < t[:-1]):
                order = np.argsort(t, kind="stable")
                t, o = t[order], o[order]
            pairs[:, 0] = t
            pairs[:, 1] = o
            out[ch] = pairs
        return out


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the duration: they are delivered (and raise) right after, so a
    batch of records is either all in the file or not at all."""
    if (not hasattr(signal, "pthread_sigmask")
            or threading.current_thread() is not threading.main_thread()):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class ChunkWriter:
    """A chunked, zstd-compressed MCAP writer for batches of messages. See the module docstring."""

    def __init__(self, path: str | Path, *, profile: str = "", library: str = "elegant-mj",
                 chunk_size: int = CHUNK_SIZE, zstd_level: int = ZSTD_LEVEL) -> None:
        self.path = Path(path)
        try:
            self._f = open(self.path, "wb")
        except OSError as exc:
            raise LogFileError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        self._chunk_size = int(chunk_size)
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._counts: dict[int, int] = {}
        self._pending: dict[int, int] = {}
        self._pending_t = (2**64 - 1, 0)
        self._t0: int | None = None
        self._t1 = 0
        self._pos = 0
        """Size of the file up to the end of the last complete batch."""
        self.closed = False
        rb = RecordBuilder()
        Header(profile=profile, library=library).write(rb)
        self._commit(MAGIC + rb.end())

    # -- records written at once -----------------------------------------------------------
    def _commit(self, data: bytes | bytearray) -> None:
        with signals_deferred():
            if self._f.tell() != self._pos:  # a batch that failed half-way is dropped first
                self._f.seek(self._pos)
                self._f.truncate()
            self._f.write(data)
            self._f.flush()
            self._pos += len(data)

    def _record(self, record: Any) -> tuple[int, int]:
        rb = RecordBuilder()
        record.write(rb)
        data = rb.end()
        offset = self._pos
        self._commit(data)
        return offset, len(data)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._record(self._schemas[sid])
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                      schema_id=schema_id, metadata=dict(metadata or {}))
        self._record(self._channels[cid])
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, length = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0,
                       create_time: int = 0) -> None:
        offset, length = self._record(Attachment(create_time=create_time, log_time=log_time,
                                                 name=name, media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=length, log_time=log_time, create_time=create_time,
            data_size=len(data), name=name, media_type=media_type))

    # -- messages ----------------------------------------------------------------------------
    def _finish_chunk(self, chunk: _Chunk, out: bytearray, indexes: list[ChunkIndex]) -> None:
        if chunk.count == 0:
            return
        data = b"".join(chunk.parts)
        compressed = self._zstd.compress(data)
        start = self._pos + len(out)
        rb = RecordBuilder()
        Chunk(compression="zstd", data=compressed, message_start_time=chunk.t0,
              message_end_time=chunk.t1, uncompressed_crc=zlib.crc32(data),
              uncompressed_size=len(data)).write(rb)
        record = rb.end()
        out += record
        index_start = self._pos + len(out)
        offsets: dict[int, int] = {}
        for ch, pairs in chunk.index().items():
            offsets[ch] = self._pos + len(out)
            out += _MSG_INDEX_HDR.pack(int(Opcode.MESSAGE_INDEX), 6 + pairs.nbytes, ch,
                                       pairs.nbytes)
            out += pairs.tobytes()
            self._count(ch, len(pairs), pairs[0, 0], pairs[-1, 0])
        indexes.append(ChunkIndex(
            message_start_time=chunk.t0, message_end_time=chunk.t1, chunk_start_offset=start,
            chunk_length=len(record), message_index_offsets=offsets,
            message_index_length=self._pos + len(out) - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))

    def _count(self, channel: int, n: int, lo: int, hi: int) -> None:
        self._pending[channel] = self._pending.get(channel, 0) + n
        self._pending_t = (min(self._pending_t[0], int(lo)), max(self._pending_t[1], int(hi)))

    def _settle(self, indexes: list[ChunkIndex], committed: bool) -> None:
        """Statistics and chunk indexes count a batch only once it is in the file."""
        if committed:
            self._chunk_indexes.extend(indexes)
            for ch, n in self._pending.items():
                self._counts[ch] = self._counts.get(ch, 0) + n
            if self._pending:
                lo, hi = self._pending_t
                self._t0 = lo if self._t0 is None else min(self._t0, lo)
                self._t1 = max(self._t1, hi)
        self._pending = {}
        self._pending_t = (2**64 - 1, 0)

    def write(self, blocks: Iterable[Block]) -> None:
        """Write the blocks, in order, as whole chunks of at most about `chunk_size` bytes, in
        one batch (see the module docstring). Give each channel's messages in log-time order."""
        self._check_open()
        out = bytearray()
        indexes: list[ChunkIndex] = []
        chunk = _Chunk()
        for block in blocks:
            n = len(block)
            width = block.rows.shape[1] if n else 0
            a = 0
            while a < n:
                if chunk.size >= self._chunk_size:
                    self._finish_chunk(chunk, out, indexes)
                    chunk = _Chunk()
                b = min(n, a + max(1, (self._chunk_size - chunk.size) // width))
                chunk.add_block(block.slice(a, b) if (a, b) != (0, n) else block)
                a = b
        self._finish_chunk(chunk, out, indexes)
        self._commit_settled(out, indexes)

    def write_raw(self, messages: Iterable[tuple[int, int, int, int, bytes]]) -> int:
        """Write (channel, sequence, log_time, publish_time, data) messages one by one, each chunk
        committed as it fills. For copying a file; returns the number of messages."""
        self._check_open()
        chunk = _Chunk()
        n = 0
        for ch, seq, log_time, publish_time, data in messages:
            chunk.add_record(message_record(ch, log_time, data, seq, publish_time), ch, log_time)
            n += 1
            if chunk.size >= self._chunk_size:
                self._flush_raw(chunk)
                chunk = _Chunk()
        self._flush_raw(chunk)
        return n

    def _flush_raw(self, chunk: _Chunk) -> None:
        out = bytearray()
        indexes: list[ChunkIndex] = []
        self._finish_chunk(chunk, out, indexes)
        self._commit_settled(out, indexes)

    def _commit_settled(self, out: bytearray, indexes: list[ChunkIndex]) -> None:
        """Write finished chunks in one go; the indexes count only if the write went through."""
        committed = False
        try:
            if out:
                self._commit(out)
            committed = True
        finally:
            self._settle(indexes, committed)

    def _check_open(self) -> None:
        if self.closed:
            raise LogFileError(f"MCAP file {self.path} is already closed")

    # -- end -----------------------------------------------------------------------------------
    def _summary(self, summary_start: int) -> bytes:
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Iterable[Any]) -> None:
            begin = rb.count
            for r in records:
                r.write(rb)
            if rb.count > begin:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                             group_length=rb.count - begin))

        stats = Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._t0 or 0, message_end_time=self._t1,
            channel_message_counts=dict(sorted(self._counts.items())))
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + rb.count
        for off in offsets:
            off.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", int(Opcode.FOOTER), 20, summary_start,
                                     offset_start), crc)
        rb = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offset_start,
               summary_crc=crc).write(rb)
        return summary + rb.end() + MAGIC

    def close(self) -> None:
        """Finish the file: drop any torn batch, write the summary and footer. Idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            with signals_deferred():
                self._f.seek(self._pos)
                self._f.truncate()
                rb = RecordBuilder()
                DataEnd(data_section_crc=0).write(rb)
                data_end = rb.end()
                tail = data_end + self._summary(self._pos + len(data_end))
                self._f.write(tail)
                self._f.flush()
        except OSError as exc:
            raise LogFileError(f"cannot finish MCAP file {self.path}: {exc.strerror or exc}") \
                from None
        finally:
            self._f.close()

    def __enter__(self) -> ChunkWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- tolerant reading -------------------------------------------------------------------------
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


_READ_ERRORS = (McapError, ValueError, struct.error, EOFError, KeyError, IndexError,
                zstandard.ZstdError, RuntimeError, MemoryError)


def check_file(path: str | Path) -> Path:
    """The path, if it names a readable file that starts like MCAP; else LogFileError."""
    p = Path(path)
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
        what = "is empty" if not head else "is not an MCAP file (bad magic)"
        raise LogFileError(f"{p} {what}")
    return p


def scan_messages(path: str | Path, scan: Scan) -> Iterator[Message]:
    """Messages in file order, reading until the footer or the first damaged record (a file cut
    short by a kill, or corrupt). Everything else found is put in `scan`."""
    p = check_file(path)
    with open(p, "rb") as fh:
        records = StreamReader(fh, validate_crcs=True, record_size_limit=_RECORD_LIMIT).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except _READ_ERRORS as exc:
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


# ---- log info ---------------------------------------------------------------------------------
REFLEX_TEXT = re.compile(r"trial (?P<trial>\d+), cycle (?P<cycle>-?\d+)")
"""Parses the trial and cycle out of a /reflex Log message (written by `mcap_log`)."""


@dataclass
class LogInfo:
    path: Path
    size: int
    complete: bool
    stopped: str | None
    library: str
    topics: list[dict[str, Any]]
    start_ns: int
    end_ns: int
    metadata: dict[str, dict[str, str]]
    attachments: list[tuple[str, int]]
    trials: list[dict[str, Any]]
    reflexes: list[dict[str, Any]]

    @property
    def messages(self) -> int:
        return sum(t["messages"] for t in self.topics)


def _decode_log(data: bytes) -> Any:
    from foxglove_schemas_protobuf.Log_pb2 import Log

    return Log.FromString(data)


class _Collector:
    """Trials from /trial markers and reflex events from /reflex, as messages stream by."""

    def __init__(self) -> None:
        self.trials: dict[int, dict[str, Any]] = {}
        self.reflexes: list[dict[str, Any]] = []
        self.starts: list[tuple[int, int]] = []

    def add(self, topic: str, log_time: int, data: bytes) -> None:
        if topic == "/trial":
            self._trial(log_time, data)
        elif topic == "/reflex":
            self._reflex(log_time, data)

    def _trial(self, log_time: int, data: bytes) -> None:
        try:
            msg = json.loads(data)
            k = int(msg["trial"])
        except (ValueError, KeyError, TypeError):
            return
        rec = self.trials.setdefault(k, {"trial": k, "start_ns": None, "end_ns": None})
        if msg.get("event") == "start":
            rec["start_ns"] = log_time
            rec["d0"] = msg.get("d0")
            self.starts.append((log_time, k))
        else:
            rec["end_ns"] = log_time
            for key in ("outcome", "error", "errors_total", "duration_s", "d0"):
                if key in msg:
                    rec[key] = msg[key]

    def _reflex(self, log_time: int, data: bytes) -> None:
        try:
            log = _decode_log(data)
        except Exception:  # a message that does not decode is skipped
            return
        m = REFLEX_TEXT.search(log.message)
        start, trial = max(((s, k) for s, k in self.starts if s <= log_time), default=(0, 0))
        self.reflexes.append({
            "kind": log.name.rsplit(".", 1)[-1], "time_ns": log_time,
            "trial": int(m["trial"]) if m else trial,
            "cycle": int(m["cycle"]) if m else None, "t": (log_time - start) / 1e9})

    def trial_list(self) -> list[dict[str, Any]]:
        out = []
        for k in sorted(self.trials):
            rec = dict(self.trials[k])
            rec["reflexes"] = [r for r in self.reflexes if r["trial"] == k]
            out.append(rec)
        return out


_INFO_TOPICS = ("/trial", "/reflex")


def _indexed_messages(fh: Any, summary: Any,
                      topics: tuple[str, ...]) -> list[tuple[int, str, bytes]]:
    """(log time, topic, data) of the messages on `topics`, found through the chunk and message
    indexes: only those records are parsed, not whole chunks."""
    want = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
    out: list[tuple[int, str, bytes]] = []
    for ci in summary.chunk_indexes:
        ids = [cid for cid in ci.message_index_offsets if cid in want]
        if not ids:
            continue
        fh.seek(ci.chunk_start_offset + 9)  # past the opcode and the record length
        chunk = Chunk.read(ReadDataStream(fh))
        if chunk.compression == "zstd":
            raw = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "":
            raw = chunk.data
        else:
            import lz4.frame

            raw = lz4.frame.decompress(chunk.data)
        for cid in ids:
            fh.seek(ci.message_index_offsets[cid] + 9)
            for log_time, off in MessageIndex.read(ReadDataStream(fh)).records:
                length = struct.unpack_from("<Q", raw, off + 1)[0]
                out.append((log_time, want[cid], raw[off + MESSAGE_HEADER:off + 9 + length]))
    out.sort(key=lambda m: m[0])
    return out


def _info_indexed(p: Path) -> LogInfo | None:
    """`info` of a complete file from its summary and indexes; None if it has none usable."""
    with open(p, "rb") as fh:
        try:
            reader = SeekingReader(fh, record_size_limit=_RECORD_LIMIT)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            header = reader.get_header()
            messages = _indexed_messages(fh, summary, _INFO_TOPICS)
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
            attachments = [(a.name, len(a.data)) for a in reader.iter_attachments()]
        except _READ_ERRORS:
            return None
    col = _Collector()
    for log_time, topic, data in messages:
        col.add(topic, log_time, data)
    st = summary.statistics
    topics = []
    for cid, ch in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
        schema = summary.schemas.get(ch.schema_id)
        topics.append({"topic": ch.topic, "schema": schema.name if schema else "",
                       "encoding": ch.message_encoding,
                       "messages": st.channel_message_counts.get(cid, 0)})
    return LogInfo(path=p, size=p.stat().st_size, complete=True, stopped=None,
                   library=header.library, topics=topics, start_ns=st.message_start_time,
                   end_ns=st.message_end_time, metadata=metadata, attachments=attachments,
                   trials=col.trial_list(), reflexes=col.reflexes)


def info(path: str | Path) -> LogInfo:
    """Summarise a log: through its indexes if it is complete, else by reading it through (a
    truncated file too)."""
    p = check_file(path)
    fast = _info_indexed(p)
    if fast is not None:
        return fast
    scan = Scan()
    counts: dict[int, int] = {}
    t0, t1 = None, 0
    col = _Collector()
    topic_of: dict[int, str] = {}
    for msg in scan_messages(p, scan):
        counts[msg.channel_id] = counts.get(msg.channel_id, 0) + 1
        t0 = msg.log_time if t0 is None else min(t0, msg.log_time)
        t1 = max(t1, msg.log_time)
        topic = topic_of.get(msg.channel_id)
        if topic is None and msg.channel_id in scan.channels:
            topic = topic_of[msg.channel_id] = scan.channels[msg.channel_id].topic
        if topic in _INFO_TOPICS:
            col.add(topic, msg.log_time, msg.data)
    topics = []
    for cid, ch in sorted(scan.channels.items(), key=lambda kv: kv[1].topic):
        schema = scan.schemas.get(ch.schema_id)
        topics.append({"topic": ch.topic, "schema": schema.name if schema else "",
                       "encoding": ch.message_encoding, "messages": counts.get(cid, 0)})
    return LogInfo(
        path=p, size=p.stat().st_size, complete=scan.footer, stopped=scan.stopped,
        library=scan.header.library if scan.header else "", topics=topics,
        start_ns=t0 or 0, end_ns=t1, metadata={m.name: m.metadata for m in scan.metadata},
        attachments=[(a.name, len(a.data)) for a in scan.attachments],
        trials=col.trial_list(), reflexes=col.reflexes)


def _fmt_bytes(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n} B"  # pragma: no cover


def format_info(li: LogInfo) -> str:
    lines = [f"file: {li.path} ({_fmt_bytes(li.size)}), written by {li.library or '?'}"]
    if li.complete:
        lines.append("state: complete (footer and summary present)")
    else:
        lines.append(f"state: INCOMPLETE - {li.stopped or 'no footer'}; "
                     f"repair with `elegant-mj log recover {li.path} OUT.mcap`")
    lines.append(f"time: {li.start_ns / 1e9:.3f} s to {li.end_ns / 1e9:.3f} s of simulation "
                 f"(trials laid end to end), {li.messages} messages")
    lines.append("topics:")
    for t in li.topics:
        lines.append(f"  {t['topic']:<12} {t['schema']:<28} {t['encoding']:<9} "
                     f"{t['messages']:>9} msgs")
    if li.metadata:
        run = li.metadata.get("run", {})
        lines.append("metadata: " + ", ".join(sorted(li.metadata)))
        if run:
            lines.append("  run: " + ", ".join(f"{k}={v}" for k, v in sorted(run.items())))
    if li.attachments:
        lines.append("attachments: " + ", ".join(f"{n} ({_fmt_bytes(s)})"
                                                  for n, s in li.attachments))
    lines.extend(_trial_lines(li))
    return "\n".join(lines)


def _trial_lines(li: LogInfo) -> list[str]:
    done = [t for t in li.trials if t["end_ns"] is not None]
    errors = sum(1 for t in done if t.get("error"))
    outcomes: dict[str, int] = {}
    for t in done:
        outcomes[str(t.get("outcome"))] = outcomes.get(str(t.get("outcome")), 0) + 1
    lines = [f"trials: {len(li.trials)} ({len(done)} complete), {errors} with errors; outcomes: "
             + (", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) or "none")]
    if li.trials:
        lines.append("  trial   start_s   dur_s  outcome   reflexes (kind@cycle)")
    for t in li.trials:
        start = t["start_ns"] / 1e9 if t["start_ns"] is not None else float("nan")
        ended = t["end_ns"] is not None and t["start_ns"] is not None
        dur = (t["end_ns"] - t["start_ns"]) / 1e9 if ended else float("nan")
        refl = " ".join(f"{r['kind']}@{r['cycle']}" for r in t["reflexes"]) or "-"
        lines.append(f"  {t['trial']:>5} {start:>9.3f} {dur:>7.3f}"
                     f"  {t.get('outcome', 'unfinished'):<9} {refl}")
    kinds: dict[str, int] = {}
    for r in li.reflexes:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    lines.append(f"reflex events: {len(li.reflexes)}"
                 + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())) + ")"
                    if kinds else ""))
    for r in li.reflexes:
        lines.append(f"  {r['time_ns'] / 1e9:>10.3f} s  trial {r['trial']:>4}  cycle "
                     f"{r['cycle'] if r['cycle'] is not None else '?':>3}  {r['kind']}  "
                     f"(t = {r['t']:.3f} s into the trial)")
    return lines


def print_info(path: str | Path) -> None:
    """`elegant-mj log info FILE`."""
    print(format_info(info(path)))


# ---- log recover ------------------------------------------------------------------------------
def _header_of(path: Path) -> Header:
    with open(path, "rb") as fh:
        try:
            rec = next(StreamReader(fh, record_size_limit=_RECORD_LIMIT).records)
        except (StopIteration, *_READ_ERRORS):
            rec = None
    if not isinstance(rec, Header):
        raise LogFileError(f"{path} has no readable MCAP header; nothing to recover")
    return rec


def copy_log(src: Path, writer: ChunkWriter, keep: Any = None,
             channels: dict[str, int] | None = None) -> Scan:
    """Copy what is readable of `src` into `writer`.

    keep(topic, log_time, data) -> bool, if given, selects the messages. channels maps topics to
    channels already registered in `writer`: messages on those topics go there, and `src`'s
    metadata and attachments are then left out (the writer has its own). Otherwise every
    schema, channel, metadata record and attachment is copied. Returns the scan of `src`.
    """
    scan = Scan()
    existing = dict(channels or {})
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    copied = {"metadata": 0, "attachments": 0}

    def sync() -> None:
        # Schemas, channels, metadata and attachments are registered as soon as they are read.
        for cid, c in scan.channels.items():
            if cid in channel_map:
                continue
            if c.topic in existing:
                channel_map[cid] = existing[c.topic]
                continue
            s = scan.schemas.get(c.schema_id)
            if s is not None and c.schema_id not in schema_map:
                schema_map[c.schema_id] = writer.add_schema(s.name, s.encoding, s.data)
            channel_map[cid] = writer.add_channel(c.topic, c.message_encoding,
                                                  schema_map.get(c.schema_id, 0), c.metadata)
        if channels is not None:
            return
        for m in scan.metadata[copied["metadata"]:]:
            writer.add_metadata(m.name, m.metadata)
        for a in scan.attachments[copied["attachments"]:]:
            writer.add_attachment(a.name, a.media_type, a.data, a.log_time, a.create_time)
        copied["metadata"] = len(scan.metadata)
        copied["attachments"] = len(scan.attachments)

    def messages() -> Iterator[tuple[int, int, int, int, bytes]]:
        for msg in scan_messages(src, scan):
            if msg.channel_id not in channel_map:
                sync()
            cid = channel_map.get(msg.channel_id)
            if cid is None:
                continue  # a message on an unknown channel cannot be decoded anyway
            topic = scan.channels[msg.channel_id].topic
            if keep is not None and not keep(topic, msg.log_time, msg.data):
                continue
            yield cid, msg.sequence, msg.log_time, msg.publish_time, msg.data
        sync()

    writer.write_raw(messages())
    return scan


def recover(inp: str | Path, out: str | Path, quiet: bool = False) -> dict[str, Any]:
    """`elegant-mj log recover IN OUT`: rewrite what is readable of IN into a valid OUT."""
    src = check_file(inp)
    dst = Path(out)
    if dst.exists() and dst.resolve() == src.resolve():
        raise LogFileError("log recover writes a new file: OUT must differ from IN")
    header = _header_of(src)
    tmp = dst.with_name(dst.name + ".partial")
    writer = ChunkWriter(tmp, profile=header.profile, library=header.library)
    try:
        scan = copy_log(src, writer)
        writer.add_metadata("recovery", {
            "source": str(src), "source_complete": str(scan.footer).lower(),
            "stopped": scan.stopped or "", "readable_bytes": str(scan.good_bytes)})
        writer.close()
        os.replace(tmp, dst)
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    li = info(dst)
    done = sum(1 for t in li.trials if t["end_ns"] is not None)
    result = {"messages": li.messages, "trials": len(li.trials), "complete_trials": done,
              "source_complete": scan.footer, "stopped": scan.stopped, "output": str(dst)}
    if not quiet:
        state = "was complete" if scan.footer else (scan.stopped or "had no footer")
        print(f"recovered {li.messages} messages, {len(li.trials)} trials ({done} complete) "
              f"into {dst}; {src} {state}", file=sys.stdout)
    return result

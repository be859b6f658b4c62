"""The log's MCAP writer: the mcap library's `Writer`, plus one call that adds a whole block of
message records built with numpy (`BlockWriter.add_records`).

Why. A 50 Hz frame is three messages (/tf, /leg/state, /controller), and the closed loop spends
about 33 us on a frame (10 physics steps at 3.3 us). Handing them to a writer one at a time
costs more than a tenth of that from Python: per frame, foxglove-sdk's `Channel.log` took
4.5 us (three calls), the mcap library's `Writer.add_message` 36 us, and building the same
three records for a whole trial at once with numpy 0.9 us (docs/FOXGLOVE.md, Cost, with the
commands). No library offers a batch call (foxglove-sdk 0.30's `BaseChannel.log` takes one
message, mcap's `Writer` one `Message`).

`add_records` appends to the chunk in progress exactly what `add_message` would append for
each message of the block, and counts them in the statistics and message indexes the same way
(a test checks that the two give the same file, byte for byte). Chunks, CRCs, indexes, the
summary and the footer all stay the library's. This reaches into the `Writer`'s private
chunk state (`_Writer__chunk_builder`, `_Writer__statistics`): a change of mcap's internals
fails that test rather than the logs.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

HEADER = struct.Struct("<BQHIQQ")
"""A Message record's opcode, record length, channel id, sequence, log time, publish time."""
_HEADER_DTYPE = np.dtype({"names": ["opcode", "length", "channel", "sequence", "log", "pub"],
                          "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"],
                          "offsets": [0, 1, 9, 11, 15, 23], "itemsize": HEADER.size})


def message_rows(payloads: np.ndarray, bounds: Sequence[tuple[int, int]],
                 channels: Sequence[int], sequences: Sequence[int],
                 log_ns: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Message records of n frames: row i holds frame i's message j (payload bytes
    `bounds[j]` of `payloads[i]`, on channel `channels[j]`, sequence `sequences[j] + i`, at
    `log_ns[i]`, published at the same time) as one complete record after another. Returns the
    (n, width) uint8 rows and each record's offset within a row."""
    n = len(payloads)
    widths = [HEADER.size + hi - lo for lo, hi in bounds]
    out = np.empty((n, sum(widths)), np.uint8)
    starts: list[int] = []
    pos = 0
    step = np.arange(n, dtype=np.uint32)
    for (lo, hi), channel, first, width in zip(bounds, channels, sequences, widths, strict=True):
        head = out[:, pos:pos + HEADER.size].view(_HEADER_DTYPE).reshape(n)
        head["opcode"] = Opcode.MESSAGE
        head["length"] = width - 9
        head["channel"] = channel
        head["sequence"] = step + np.uint32(first)
        head["log"] = log_ns
        head["pub"] = log_ns
        out[:, pos + HEADER.size:pos + width] = payloads[:, lo:hi]
        starts.append(pos)
        pos += width
    return out, starts


class Block:
    """Message records laid end to end, with each channel's (log time, offset) entries: the
    messages of one trial, handed to `BlockWriter.add_block` at once."""

    def __init__(self) -> None:
        self.parts: list[bytes | memoryview] = []
        self.size = 0
        self.index: dict[int, list[Any]] = {}
        """Per channel, in record order: (log time, offset) pairs or (n, 2) arrays of them."""
        self.start_ns: int | None = None
        self.end_ns: int | None = None

    def _span(self, lo: int, hi: int) -> None:
        self.start_ns = lo if self.start_ns is None else min(self.start_ns, lo)
        self.end_ns = hi if self.end_ns is None else max(self.end_ns, hi)

    def message(self, channel: int, sequence: int, log_ns: int, data: bytes) -> None:
        """One message, published at its log time."""
        record = HEADER.pack(Opcode.MESSAGE, HEADER.size - 9 + len(data), channel, sequence,
                             log_ns, log_ns) + data
        self.index.setdefault(channel, []).append((log_ns, self.size))
        self.parts.append(record)
        self.size += len(record)
        self._span(log_ns, log_ns)

    def rows(self, records: np.ndarray, starts: Sequence[int], channels: Sequence[int],
             log_ns: np.ndarray, inserts: Sequence[tuple[int, int, int, int, bytes]] = ()
             ) -> None:
        """Rows of `message_rows` (log times in increasing order), with single messages
        (row, channel, sequence, log time, data) inserted among them: each before that row
        (`len(records)`: after the last), in the order given."""
        n, width = records.shape
        singles = [HEADER.pack(Opcode.MESSAGE, HEADER.size - 9 + len(d), c, q, t, t) + d
                   for _, c, q, t, d in inserts]
        cuts = [k for k, *_ in inserts]
        # Each row's offset: its place among the rows plus the single records before it.
        before = np.zeros(n + 1, np.uint64)
        np.add.at(before, np.asarray(cuts, np.intp), np.asarray([len(r) for r in singles],
                                                               np.uint64))
        before = np.cumsum(before)
        base = np.arange(n, dtype=np.uint64) * np.uint64(width) + before[:n] + np.uint64(
            self.size)
        for channel, start in zip(channels, starts, strict=True):
            pairs = np.empty((n, 2), "<u8")
            pairs[:, 0] = log_ns
            pairs[:, 1] = base + np.uint64(start)
            self.index.setdefault(channel, []).append(pairs)
        if set(channels) & {c for _, c, *_ in inserts}:
            raise ValueError("a single message on a channel of the rows would be indexed "
                             "out of order")
        data = memoryview(records).cast("B")
        i = extra = 0
        for (k, channel, _, t, _), record in zip(inserts, singles, strict=True):
            if k < i:
                raise ValueError("inserts must come in order of their rows")
            if k > i:
                self.parts.append(data[i * width:k * width])
                i = k
            self.index.setdefault(channel, []).append((t, self.size + k * width + extra))
            self.parts.append(record)
            extra += len(record)
        if i < n:
            self.parts.append(data[i * width:])
        self.size += n * width + int(before[n])
        if n:
            self._span(int(log_ns[0]), int(log_ns[-1]))
        for _, _, _, t, _ in inserts:
            self._span(t, t)


def _pairs(entries: list[Any]) -> np.ndarray:
    """(n, 2) uint64 (log time, offset) of a list of pairs and (k, 2) arrays, in order."""
    parts: list[np.ndarray] = []
    run: list[tuple[int, int]] = []
    for e in entries:
        if isinstance(e, tuple):
            run.append(e)
            continue
        if run:
            parts.append(np.array(run, "<u8"))
            run = []
        parts.append(e)
    if run:
        parts.append(np.array(run, "<u8"))
    if not parts:
        return np.zeros((0, 2), "<u8")
    return np.concatenate(parts) if len(parts) > 1 else np.array(parts[0], "<u8")


class _Index(MessageIndex):
    """A chunk's message index of one channel whose `records` may hold, besides the (log time,
    offset) pairs `add_message` appends, whole (n, 2) arrays of them from `add_block`; written
    in one piece (the library's `MessageIndex.write` packs every entry with two calls, 3-4 us
    per message here). The bytes are the same."""

    def write(self, stream: Any) -> None:
        data = _pairs(self.records)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(data.nbytes)
        stream.write(data.tobytes())
        stream.finish_record()


class BlockWriter(Writer):
    """`mcap.writer.Writer` with `add_block`: see the module docstring."""

    def add_block(self, block: Block) -> None:
        """Append the block's records to the chunk in progress, and count and index them, as
        `add_message` would for each in turn. The chunk is finished afterwards if it has grown
        past the chunk size, but never inside a block."""
        chunk: Any = self._Writer__chunk_builder  # type: ignore[attr-defined]
        stats: Any = self._Writer__statistics  # type: ignore[attr-defined]
        if chunk is None:
            raise ValueError("add_block needs a chunked writer")
        if block.start_ns is None or block.end_ns is None:
            return
        lo, hi = block.start_ns, block.end_ns
        if stats.message_count == 0:
            stats.message_start_time = lo
        else:
            stats.message_start_time = min(lo, stats.message_start_time)
        stats.message_end_time = max(hi, stats.message_end_time)
        if chunk.num_messages == 0:
            chunk.message_start_time = lo
        else:
            chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        base = np.uint64(chunk.count)
        count = 0
        for channel, entries in block.index.items():
            pairs = _pairs(entries)
            pairs[:, 1] += base
            entry = chunk.message_indices.get(channel)
            if not isinstance(entry, _Index):
                entry = chunk.message_indices[channel] = _Index(
                    channel_id=channel, records=entry.records if entry else [])
            entry.records.append(pairs)
            stats.channel_message_counts[channel] += len(pairs)
            count += len(pairs)
        stats.message_count += count
        chunk.num_messages += count
        chunk.record_writer.write(b"".join(block.parts))
        self._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]

"""The log's writer (`elegant_mj.logs.writer`): the messages Foxglove shows are those of the
foxglove-sdk writer it replaced, and a block of records gives the file the mcap library's own
per-message calls give.

tests/data/log_digest_e1172cb.json.gz was made by commit e1172cb's logger (foxglove-sdk's MCAP
writer, one `Channel.log` per message) with `_digest(_write_log(...))` below: every message of
trials 1-3 of seed 0 at the default configuration and 50 Hz (topic, log time, publish time,
sequence, length and CRC-32 of its bytes, in file order), each channel's schema and metadata,
the metadata records (but the package versions) and the attachments. The configuration has
grown since, so its metadata and config.toml are compared as what they were then plus what
was added.
"""

from __future__ import annotations

import gzip
import io
import json
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_protobuf.decoder import DecoderFactory

from elegant_mj.config import Config
from elegant_mj.logs import metadata as meta
from elegant_mj.logs.run_logger import McapRunLogger, log_every_for
from elegant_mj.logs.writer import Block, BlockWriter, message_rows
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.trial import TrialRunner, d0_for_trial

DIGEST = Path(__file__).parent / "data" / "log_digest_e1172cb.json.gz"


def _write_log(path: Path, trials: int = 3) -> Path:
    cfg = Config()
    cal = calibrate(cfg)
    runner = TrialRunner(cfg, params_for(cfg, cal), seed=cfg.run.seed,
                         log_every=log_every_for(cfg))
    with McapRunLogger(path, cfg, calibration=cal, resume=False) as lg:
        for k in range(1, trials + 1):
            lg.trial(k, runner.run(d0_for_trial(cfg, cfg.run.seed, k - 1)), runner.weights)
    return path


def _digest(path: Path) -> dict[str, Any]:
    with open(path, "rb") as fh:
        r = make_reader(fh)
        s = r.get_summary()
        assert s is not None
        schemas = {c.topic: [s.schemas[c.schema_id].name, s.schemas[c.schema_id].encoding,
                             zlib.crc32(s.schemas[c.schema_id].data)]
                   for c in s.channels.values()}
        channels = {c.topic: [c.message_encoding, c.metadata] for c in s.channels.values()}
        msgs = [[ch.topic, m.log_time, m.publish_time, m.sequence, len(m.data),
                 zlib.crc32(m.data)] for _, ch, m in r.iter_messages(log_time_order=False)]
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        att = {a.name: [a.media_type, a.log_time, zlib.crc32(a.data)]
               for a in r.iter_attachments()}
    meta.pop("versions", None)
    return {"schemas": schemas, "channels": channels, "metadata": meta, "attachments": att,
            "messages": msgs}


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_log(tmp_path_factory.mktemp("writer") / "log.mcap")


def test_messages_are_those_of_the_sdk_writer(log_path: Path) -> None:
    """Message by message: the same topics, times, sequence numbers and bytes, in the same
    order, with the same schemas, channel metadata, metadata records and attachments."""
    before = json.loads(gzip.decompress(DIGEST.read_bytes()))
    after = _digest(log_path)
    for key in ("schemas", "channels"):
        assert after[key] == before[key], key
    # The configuration has grown since (the [world] section): every metadata entry of then is
    # there with its value, and the config.toml attachment is the configuration's.
    assert after["metadata"].keys() == before["metadata"].keys()
    for name, entries in before["metadata"].items():
        if name != "config":  # the configuration's fields change with the schema
            assert entries.items() <= after["metadata"][name].items(), name
    assert after["metadata"]["config"] == meta.flat_config(Config())
    assert after["attachments"].keys() == before["attachments"].keys()
    for name, (media, log_time, crc) in before["attachments"].items():
        assert after["attachments"][name][:2] == [media, log_time], name
        if name != "config.toml":
            assert after["attachments"][name][2] == crc, name
    assert after["attachments"]["config.toml"][2] == zlib.crc32(meta.config_toml(Config()))
    assert len(after["messages"]) == len(before["messages"])
    for i, (a, b) in enumerate(zip(after["messages"], before["messages"], strict=True)):
        assert a == b, f"message {i}: {a} != {b}"


def test_every_message_decodes(log_path: Path) -> None:
    """The mcap reader (CRCs checked, through the summary's indexes) decodes every protobuf
    message against the schema in the file (foxglove's well-known ones and ours), and every
    JSON message parses; the statistics count them all."""
    factory = DecoderFactory()
    with open(log_path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        n = 0
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            n += 1
            if channel.message_encoding == "json":
                assert isinstance(json.loads(msg.data), dict)
            else:
                decode = factory.decoder_for(channel.message_encoding, schema)
                assert decode is not None, channel.topic
                # Padded varints and explicit defaults: longer than the canonical encoding,
                # but every field parses.
                assert decode(msg.data).ListFields(), channel.topic
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == n > 3000


def _messages(n: int) -> list[tuple[int, int, int, bytes]]:
    """(channel, sequence, log time, data) of a made-up trial on three channels."""
    rng = np.random.default_rng(0)
    return [(1 + k % 3, 1 + k // 3, 1_000 * (k // 3), rng.bytes(5 + k % 7)) for k in range(n)]


def test_a_block_gives_the_bytes_add_message_gives() -> None:
    """The same messages added one by one with the library's `add_message` and as blocks
    (single messages, and rows with single messages inserted) give identical files: records,
    chunks, message indexes, statistics, summary and footer."""
    rows = np.frombuffer(np.random.default_rng(1).bytes(40 * 30), np.uint8).reshape(40, 30)
    bounds = [(0, 10), (10, 18), (18, 30)]
    ns = np.arange(40, dtype=np.int64) * 1_000 + 5_000
    singles = _messages(12)

    def start(fh: io.BytesIO) -> BlockWriter:
        w = BlockWriter(fh, compression=CompressionType.NONE)
        w.start()
        sid = w.register_schema("s", "protobuf", b"")
        for topic in ("/a", "/b", "/c", "/d"):
            w.register_channel(topic, "protobuf", sid)
        return w

    one = io.BytesIO()
    w = start(one)
    for c, q, t, d in singles[:6]:
        w.add_message(c, t, d, t, q)
    w.flush()
    inserted = {3: [(4, 1, int(ns[3]), b"x" * 9)], 20: [(4, 2, int(ns[19]), b"yy"),
                                                        (4, 3, int(ns[19]), b"z" * 4)]}
    for i in range(40):
        for c, q, t, d in inserted.get(i, []):
            w.add_message(c, t, d, t, q)
        for j, (lo, hi) in enumerate(bounds):
            w.add_message(1 + j, int(ns[i]), rows[i, lo:hi].tobytes(), int(ns[i]), 7 + i)
    w.flush()
    for c, q, t, d in singles[6:]:
        w.add_message(c, t, d, t, q)
    w.finish()

    blocks = io.BytesIO()
    w = start(blocks)
    b = Block()
    for c, q, t, d in singles[:6]:
        b.message(c, q, t, d)
    w.add_block(b)
    w.flush()
    records, starts = message_rows(rows, bounds, [1, 2, 3], [7, 7, 7], ns)
    b = Block()
    b.rows(records, starts, [1, 2, 3], ns, [(k, c, q, t, d) for k, ms in inserted.items()
                                             for c, q, t, d in ms])
    w.add_block(b)
    w.flush()
    b = Block()
    for c, q, t, d in singles[6:]:
        b.message(c, q, t, d)
    w.add_block(b)
    w.finish()
    assert blocks.getvalue() == one.getvalue()


def test_single_messages_on_a_row_channel_are_refused() -> None:
    rows = np.zeros((2, 4), np.uint8)
    records, starts = message_rows(rows, [(0, 4)], [1], [1], np.array([1, 2]))
    with pytest.raises(ValueError, match="out of order"):
        Block().rows(records, starts, [1], np.array([1, 2]), [(1, 1, 1, 1, b"")])


def test_padded_varints_are_five_byte_varints() -> None:
    """Both encoders of a 5-byte varint (one value, a column) give each 7-bit group, least
    significant first, with the continuation bit on all but the last, which protobuf reads
    back as the value."""
    from google.protobuf.internal.decoder import _DecodeVarint

    from elegant_mj.logs.wire import padded_varint, padded_varint_bytes

    rng = np.random.default_rng(1)
    values = [0, 1, 127, 128, 2**14, 2**21 - 1, 2**28, 999_999_999, 2**35 - 1,
              *rng.integers(0, 2**35, 2000).tolist()]
    column = padded_varint(np.array(values))
    for v, row in zip(values, column, strict=True):
        want = bytes([((v >> (7 * i)) & 0x7F) | (0x80 if i < 4 else 0) for i in range(5)])
        assert padded_varint_bytes(v) == row.tobytes() == want, v
        assert _DecodeVarint(want, 0) == (v, 5)

"""`elegant-mj log recover IN OUT`: what is readable of IN, re-written into a valid OUT.

IN is read with the mcap library's `StreamReader` up to its last whole record (a file killed
mid-write has no summary or footer and may end in a torn chunk); every schema, channel,
message, metadata record and attachment read is written again by the mcap library's `Writer`,
which adds the indexes, summary and footer. OUT is written as `OUT.partial` and renamed at the
end, so a failed recover leaves no file behind and IN is never touched.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from elegant_mj.files import write_atomic
from elegant_mj.logs.info import info
from elegant_mj.logs.read import LogFileError, Scan, check_file, scan_messages


def _check_output(src: Path, dst: Path) -> None:
    if dst.exists() and dst.resolve() == src.resolve():
        raise LogFileError("log recover writes a new file: OUT must differ from IN")
    if dst.is_dir():
        raise LogFileError(f"{dst} is a directory; give the recovered file's name")
    if dst.exists() and not dst.is_file():  # a device or FIFO: never renamed over
        raise LogFileError(f"{dst} is not a regular file; give the recovered file's name")
    if not dst.parent.exists():
        raise LogFileError(f"cannot write {dst}: folder {dst.parent} does not exist")
    if not dst.parent.is_dir():
        raise LogFileError(f"cannot write {dst}: {dst.parent} is not a folder")


def _copy(src: Path, writer: Writer, scan: Scan) -> int:
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    written = {"metadata": 0, "attachments": 0}

    def sync() -> None:
        # Records are registered as soon as the stream has shown them.
        for cid, c in scan.channels.items():
            if cid in channel_ids:
                continue
            s = scan.schemas.get(c.schema_id)
            if s is not None and c.schema_id not in schema_ids:
                schema_ids[c.schema_id] = writer.register_schema(s.name, s.encoding, s.data)
            channel_ids[cid] = writer.register_channel(c.topic, c.message_encoding,
                                                       schema_ids.get(c.schema_id, 0),
                                                       dict(c.metadata))
        for m in scan.metadata[written["metadata"]:]:
            writer.add_metadata(m.name, dict(m.metadata))
        for a in scan.attachments[written["attachments"]:]:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        written["metadata"], written["attachments"] = len(scan.metadata), len(scan.attachments)

    n = 0
    for msg in scan_messages(src, scan):
        if msg.channel_id not in channel_ids:
            sync()
        cid = channel_ids.get(msg.channel_id)
        if cid is None:
            continue  # a message on a channel never declared cannot be decoded anyway
        writer.add_message(cid, msg.log_time, msg.data, msg.publish_time, msg.sequence)
        n += 1
    sync()
    return n


def recover(inp: str | Path, out: str | Path, quiet: bool = False) -> dict[str, Any]:
    """Rewrite what is readable of `inp` into a valid `out`; returns what was recovered."""
    src = check_file(inp)
    dst = Path(out)
    _check_output(src, dst)
    scan = Scan()
    header = _peek_header(src)

    def write(fh: IO[bytes]) -> None:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile=header[0], library=header[1])
        _copy(src, writer, scan)
        if scan.header is None:
            raise LogFileError(f"{src} has no readable MCAP header; nothing to recover")
        writer.add_metadata("recovery", {
            "source": str(src), "source_complete": str(scan.footer).lower(),
            "stopped": scan.stopped or "", "readable_bytes": str(scan.good_bytes)})
        writer.finish()

    try:
        write_atomic(dst, write, hold_signals=False)  # a failure leaves no half a file
    except OSError as exc:
        raise LogFileError(f"cannot write {dst}: {exc.strerror or exc}") from None
    li = info(dst)
    done = sum(1 for t in li.trials if t["end_ns"] is not None)
    result = {"messages": li.messages, "trials": len(li.trials), "complete_trials": done,
              "missing": li.missing, "source_complete": scan.footer, "stopped": scan.stopped,
              "output": str(dst)}
    if not quiet:
        state = "was complete" if scan.footer else (scan.stopped or "had no footer")
        print(f"recovered {li.messages} messages, {len(li.trials)} trials ({done} complete) "
              f"into {dst}; {src} {state}", file=sys.stdout)
    return result


def _peek_header(src: Path) -> tuple[str, str]:
    """(profile, library) of the source's header record, or a LogFileError."""
    scan = Scan()
    for _ in scan_messages(src, scan):
        break
    if scan.header is None:
        raise LogFileError(f"{src} has no readable MCAP header; nothing to recover")
    return scan.header.profile, scan.header.library

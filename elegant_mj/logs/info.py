"""`elegant-mj log info`: what a log holds, read with the mcap library's readers.

A complete file is read through its summary and indexes (`SeekingReader`); a file without a
footer (killed) is streamed up to its last whole record. Either way the trials are listed from
the /trial markers, and every trial number missing from the sequence is named.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.Log_pb2 import Log
from mcap.reader import SeekingReader

from elegant_mj.logs.messages import REFLEX_TEXT
from elegant_mj.logs.read import (
    READ_ERRORS,
    RECORD_LIMIT,
    BoundedFile,
    Scan,
    check_file,
    scan_messages,
)

INFO_TOPICS = ("/trial", "/reflex")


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

    @property
    def missing(self) -> list[int]:
        """Trial numbers in 1..max that the file has no marker of."""
        have = {t["trial"] for t in self.trials}
        return [k for k in range(1, max(have, default=0) + 1) if k not in have]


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
        except (ValueError, KeyError, TypeError, OverflowError, RecursionError):
            return  # not one of this project's markers (another program's /trial topic)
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
            log = Log.FromString(data)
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


def _info_indexed(p: Path) -> LogInfo | None:
    """`info` of a complete file from its summary and indexes; None if it has none usable."""
    col = _Collector()
    with open(p, "rb") as raw:
        fh = BoundedFile(raw)
        try:
            reader = SeekingReader(fh, record_size_limit=RECORD_LIMIT)  # type: ignore[arg-type]
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            if any(c.compression or c.uncompressed_size > RECORD_LIMIT
                   for c in summary.chunk_indexes):
                # The library would decompress these to whatever size they declare; the
                # streaming read checks each chunk first.
                return None
            header = reader.get_header()
            for _, channel, msg in reader.iter_messages(topics=list(INFO_TOPICS)):
                col.add(channel.topic, msg.log_time, msg.data)
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
            attachments = [(a.name, len(a.data)) for a in reader.iter_attachments()]
        except (*READ_ERRORS, OSError):  # OSError: a file shorter than a footer cannot seek
            return None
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
    for msg in scan_messages(p, scan):
        counts[msg.channel_id] = counts.get(msg.channel_id, 0) + 1
        t0 = msg.log_time if t0 is None else min(t0, msg.log_time)
        t1 = max(t1, msg.log_time)
        topic = scan.topic(msg.channel_id)
        if topic in INFO_TOPICS:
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


def _fmt_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB"):
        if n < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def _ranges(ks: list[int]) -> str:
    out: list[str] = []
    for k in ks:
        if out and out[-1].split("-")[-1] == str(k - 1):
            out[-1] = f"{out[-1].split('-')[0]}-{k}"
        else:
            out.append(str(k))
    return ", ".join(out)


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
    missing = li.missing
    if missing:
        last = max(t["trial"] for t in li.trials)
        lines.append(f"MISSING trials: {_ranges(missing)} ({len(missing)} of 1..{last})")
    else:
        lines.append("missing trials: none")
    planned = li.metadata.get("run", {}).get("trials")
    if planned and planned.isdigit() and li.trials and int(planned) > li.trials[-1]["trial"]:
        lines.append(f"  (the run planned {planned} trials; the log ends at trial "
                     f"{li.trials[-1]['trial']})")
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
    """`elegant-mj log info FILE` (a reader that stops early, `| head`, is the CLI's to report
    as one line)."""
    print(format_info(info(path)))

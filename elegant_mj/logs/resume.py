"""Continuing a log when its run is resumed: the old file's trials are read back with the mcap
reader and copied into the new file, and trials that never reached the old file are rebuilt.

A run stopped by SIGTERM between writing a trial's line to trials.jsonl and logging it, or
killed with the log behind, or resumed with `--mcap` for the first time, has trials in
trials.jsonl that its log lacks. `catch_up` re-simulates them, from the first one missing on,
with the weights the log holds from just before it (or the run's initial weights): the closed
loop is deterministic, and each rebuilt trial is checked against its trials.jsonl line.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.files import move, remove
from elegant_mj.logs.messages import weights_from_message
from elegant_mj.logs.read import MAGIC, READ_ERRORS, LogFileError, Scan, scan_messages


def set_aside_previous(path: Path) -> Path | None:
    """Move an existing log to `<path>.prev` (kept until its trials are copied); None if there
    is none worth keeping."""
    prev = path.with_name(path.name + ".prev")
    if prev.exists():
        # A resume was interrupted while copying: `prev` is still the whole old log.
        remove(path)
        return prev
    if path.exists() and path.stat().st_size > len(MAGIC):
        move(path, prev)
        return prev
    return None


class PreviousLog:
    """What an old log holds, read through once: complete trials and the weights after them."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.complete: set[int] = set()
        self.weights: dict[int, np.ndarray] = {}
        try:
            for msg in _messages(path, {"/trial", "/weights"}):
                topic, _, data = msg
                body = json.loads(data)
                if topic == "/trial" and body.get("event") == "end":
                    self.complete.add(int(body["trial"]))
                elif topic == "/weights":
                    self.weights[int(body["trial"])] = weights_from_message(body)
        except (LogFileError, ValueError, KeyError, TypeError):
            pass  # what was read so far stands

    def first_missing(self, n: int) -> int | None:
        """The first of trials 1..n without a complete record in the old log, or None."""
        return next((k for k in range(1, n + 1) if k not in self.complete), None)

    def weights_after(self, k: int) -> np.ndarray | None:
        """The weights after trial k: the last /weights logged at or before it (they are logged
        only when they change)."""
        done = [j for j in self.weights if j <= k]
        return self.weights[max(done)] if done else None


def _messages(path: Path, topics: set[str]) -> Any:
    scan = Scan()
    for msg in scan_messages(path, scan):
        topic = scan.topic(msg.channel_id)
        if topic in topics:
            yield topic, msg.log_time, msg.data


def copy_before(prev: Path, log: Callable[[str, bytes, int], None], first: int | None,
                note: Callable[[dict[str, Any], int], None]) -> int:
    """Hand the old log's messages from before trial `first`'s start (None: all of them) to
    `log(topic, data, log_time)`, and each /trial message to `note(msg, log_time)`. Returns the
    last log time copied (0: none)."""
    cut: int | None = None
    last = 0
    scan = Scan()
    try:
        for msg in scan_messages(prev, scan):
            topic = scan.topic(msg.channel_id)
            if topic is None or (cut is not None and msg.log_time >= cut):
                continue
            if topic == "/trial":
                body = json.loads(msg.data)
                k = int(body["trial"])
                if body.get("event") == "start" and first is not None and k >= first:
                    cut = msg.log_time
                    continue
                note(body, msg.log_time)
            log(topic, msg.data, msg.log_time)
            last = max(last, msg.log_time)
    except (LogFileError, *READ_ERRORS):
        pass  # nothing (more) readable in the old log: keep what was copied
    return last


def catch_up(logger: Any, records: list[dict[str, Any]], calibration: Any,
             initial_weights: np.ndarray | None) -> int:
    """Log again, by re-simulating, the trials of `records` (trials.jsonl) from the first one
    the old log lacks. Returns how many trials were rebuilt."""
    from elegant_mj.sim.calibration import params_for
    from elegant_mj.sim.trial import d0_for_trial
    from elegant_mj.sim.world import make_runner

    prev = logger.previous()
    if prev is None:
        first = 1 if records else None
    else:
        first = prev.first_missing(len(records))
    if first is None:
        return 0
    cfg = logger.cfg
    w = initial_weights if first == 1 else (prev.weights_after(first - 1) if prev else None)
    if w is None and first > 1:
        first, w = 1, initial_weights  # no weights to start from: rebuild the whole log
    runner = make_runner(cfg, params_for(cfg, calibration), weights=w, seed=cfg.run.seed,
                         log_every=logger.log_every)
    runner.stepper.trials_started = first - 1
    for k in range(first, len(records) + 1):
        res = runner.run(d0_for_trial(cfg, cfg.run.seed, k - 1))
        again = json.loads(json.dumps(res.record(k)))
        if again != records[k - 1]:
            raise LogFileError(
                f"trial {k} re-simulated for the log differs from its line in trials.jsonl; "
                f"the log keeps trials 1..{k - 1} (was the configuration changed?)")
        logger.trial(k, res, runner.weights)
    return len(records) + 1 - first

"""Checkpoints every CHECKPOINT_EVERY_S seconds: a hard kill loses the trials after the last one,
and resume re-runs them with the same result; any other stop saves every flushed trial."""

from __future__ import annotations

import copy
import json
import shutil

import numpy as np
import pytest

from elegant_mj.sim import runner as R
from elegant_mj.sim.run_files import load_checkpoint


class _Stop(Exception):
    pass


def _full(tmp_path, cfg, calibration):
    c = copy.deepcopy(cfg)
    c.run.trials = 6
    R.learn(c, tmp_path / "full", calibration=calibration)
    return c, (tmp_path / "full" / "trials.jsonl").read_text(), \
        np.load(tmp_path / "full" / "weights.npy")


def test_hard_kill_between_checkpoints_resumes_identically(tmp_path, cfg, calibration,
                                                           monkeypatch):
    c, full, full_w = _full(tmp_path, cfg, calibration)
    monkeypatch.setattr(R, "CHECKPOINT_EVERY_S", float("inf"))  # only the start's checkpoint
    run, killed = tmp_path / "run", tmp_path / "killed"

    def snapshot(trial, _res, _w):
        if trial == 4:  # what a SIGKILL after trial 4 leaves on disk
            shutil.copytree(run, killed)

    R.learn(c, run, on_trial=snapshot, calibration=calibration)
    assert load_checkpoint(killed / "checkpoint.npz", c.controller.n_cells)[1] == 0
    assert len((killed / "trials.jsonl").read_text().splitlines()) == 4
    R.learn(c, killed, resume=True, calibration=calibration)
    assert (killed / "trials.jsonl").read_text() == full
    assert np.array_equal(np.load(killed / "weights.npy"), full_w)


def test_a_stopped_run_saves_every_flushed_trial(tmp_path, cfg, calibration, monkeypatch):
    c, full, full_w = _full(tmp_path, cfg, calibration)
    monkeypatch.setattr(R, "CHECKPOINT_EVERY_S", float("inf"))
    run = tmp_path / "run"

    def stop(trial, _res, _w):
        if trial == 3:
            raise _Stop

    with pytest.raises(_Stop):
        R.learn(c, run, on_trial=stop, calibration=calibration)
    w, done = load_checkpoint(run / "checkpoint.npz", c.controller.n_cells)
    assert done == 3
    assert np.array_equal(np.load(run / "weights.npy"), w)
    R.learn(c, run, resume=True, calibration=calibration)
    assert (run / "trials.jsonl").read_text() == full
    assert np.array_equal(np.load(run / "weights.npy"), full_w)


def test_checkpoints_follow_the_clock(tmp_path, cfg, calibration, monkeypatch):
    c = copy.deepcopy(cfg)
    c.run.trials = 5
    saves: list[int] = []
    real = R._save
    monkeypatch.setattr(R, "_save", lambda out, w, n: (saves.append(n), real(out, w, n)))
    monkeypatch.setattr(R, "CHECKPOINT_EVERY_S", 0.0)
    R.learn(c, tmp_path / "every", calibration=calibration)
    assert saves == [0, 1, 2, 3, 4, 5]
    saves.clear()
    monkeypatch.setattr(R, "CHECKPOINT_EVERY_S", float("inf"))
    R.learn(c, tmp_path / "ends", calibration=calibration)
    assert saves == [0, 5]


def test_an_interrupt_while_a_line_is_written_waits_for_it(tmp_path, cfg, calibration,
                                                          monkeypatch):
    import signal
    import threading
    import time

    c = copy.deepcopy(cfg)
    c.run.trials = 5
    run = tmp_path / "run"

    class Interrupting:
        """trials.jsonl, with a SIGTERM arriving just after its 2nd line is written."""

        def __init__(self, fh):
            self.fh, self.lines = fh, 0

        def write(self, text):
            self.lines += 1
            return self.fh.write(text)

        def flush(self):
            self.fh.flush()
            if self.lines == 2:
                # As the kernel may do with a signal sent to the process: hand it to another
                # thread, which blocks nothing; Python runs the handler in the main thread.
                signal.pthread_kill(other.ident, signal.SIGTERM)
                time.sleep(0.05)  # time for that thread to take it (and Python to see it)

        def close(self):
            self.fh.close()

    def stop(_signum, _frame):
        raise _Stop

    from elegant_mj import files

    monkeypatch.setattr(R, "open_append", lambda p: Interrupting(files.open_append(p)))
    # Another thread, as tqdm's monitor or a pool's manager.
    done = threading.Event()
    other = threading.Thread(target=done.wait, daemon=True)
    other.start()
    old = signal.signal(signal.SIGTERM, stop)
    try:
        with pytest.raises(_Stop):
            R.learn(c, run, calibration=calibration)
    finally:
        signal.signal(signal.SIGTERM, old)
        done.set()
    lines = (run / "trials.jsonl").read_text().splitlines()
    summary = json.loads((run / "summary.json").read_text())
    _, done = load_checkpoint(run / "checkpoint.npz", c.controller.n_cells)
    assert summary["trials"] == len(lines) == done == 2

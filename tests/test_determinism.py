"""Same seed and configuration: the same trials, bit for bit, in fresh processes."""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _learn_in(out: str) -> str:
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "elegant_mj", "learn", "--trials", "4",
                        "--seed", "7", "--out", out, "--quiet"], capture_output=True, text=True,
                       env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    with open(os.path.join(out, "trials.jsonl")) as fh:
        return fh.read()


def test_identical_trials_in_two_fresh_processes(tmp_path):
    a = _learn_in(str(tmp_path / "a"))
    b = _learn_in(str(tmp_path / "b"))
    assert a == b
    assert np.array_equal(np.load(tmp_path / "a" / "weights.npy"),
                          np.load(tmp_path / "b" / "weights.npy"))


def _trial_in_worker(args):
    from elegant_mj.config import Config
    from elegant_mj.sim.runner import learn

    cfg = Config()
    cfg.run.trials, cfg.run.seed = args
    records = []
    learn(cfg, on_trial=lambda i, r, w: records.append(r.record(i)))
    return records


def test_worker_process_matches_this_process():
    here = _trial_in_worker((3, 11))
    with ProcessPoolExecutor(1) as ex:
        there = ex.submit(_trial_in_worker, (3, 11)).result()
    assert here == there

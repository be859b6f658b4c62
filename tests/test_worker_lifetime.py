"""Workers die with their parent: a kill -9 of `reproduce` leaves no worker running (and
writing run directories behind the back of a later --resume), on either local backend."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from elegant_mj.experiments.reproduce import SIZES_ENV

# Long runs, so that the batch is surely still running when it is killed.
_SIZES = {"quick_learning": {"seeds": 2, "trials": 400},
          "footstep_variance": {"seeds": 1, "trials": 400, "post_trials": 1, "heights": [0.2],
                                "baseline_trials": 1, "baseline_seeds": 1},
          "weights_size": {"seeds": 1, "trials": 400, "scales": [0.6]}}


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            kids.setdefault(ppid, []).append(int(entry.name))
    return kids


def _descendants(pid: int) -> list[int]:
    kids, out, todo = _children(), [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended; only its exit status is left to collect


def _started_trials(*roots: Path) -> int:
    return sum(len(p.read_text().splitlines()) for r in roots for p in r.rglob("trials.jsonl"))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("backend", ["process", "dask"])
def test_kill_9_of_reproduce_leaves_no_live_worker(tmp_path, backend):
    if backend == "dask":
        pytest.importorskip("distributed")
    out, tmp = tmp_path / "rep", tmp_path / "tmp"  # Dask workers run units in TMPDIR
    tmp.mkdir()
    env = {**os.environ, SIZES_ENV: json.dumps(_SIZES), "TMPDIR": str(tmp)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "elegant_mj", "reproduce", "--quick", "--out", str(out),
         "--workers", "2", "--backend", backend], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 180
        while _started_trials(out, tmp) < 2 or len(workers) < 2:
            assert proc.poll() is None, "reproduce ended before it could be killed"
            assert time.monotonic() < deadline, "no trial finished within 180 s"
            time.sleep(0.2)
            workers = _descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        t_kill = time.monotonic()
        while any(_alive(p) for p in workers) and time.monotonic() - t_kill < 5.0:
            time.sleep(0.1)
        left = [p for p in workers if _alive(p)]
        assert not left, f"worker pids {left} outlived the killed reproduce by 5 s"
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in workers:  # only the processes this test started
            if _alive(p):
                os.kill(p, signal.SIGKILL)

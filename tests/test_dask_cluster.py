"""`reproduce --backend dask --address` on a real cluster: a `dask scheduler` and two
`dask worker` processes started as separate programs on 127.0.0.1 (not a LocalCluster)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from elegant_mj.experiments.reproduce import SIZES_ENV

distributed = pytest.importorskip("distributed")

SIZES = {"quick_learning": {"seeds": 2, "trials": 6},
         "footstep_variance": {"seeds": 1, "trials": 6, "post_trials": 4, "heights": [0.6, 1.2],
                               "baseline_trials": 4, "baseline_seeds": 1},
         "weights_size": {"seeds": 1, "trials": 6, "scales": [0.6, 1.4]}}


def _dask_cli() -> str:
    here = Path(sys.executable).parent / "dask"
    found = str(here) if here.exists() else shutil.which("dask")
    if not found:
        pytest.skip("the dask command is not installed")
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:  # each in its own process group: the nanny's worker goes with it
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory) -> Iterator[tuple[str, Path]]:
    """(scheduler address, the workers' TMPDIR, where their scratch directories go)."""
    dask = _dask_cli()
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    root = tmp_path_factory.mktemp("cluster")
    wtmp = root / "worker-tmp"
    wtmp.mkdir()
    env = {**os.environ, "TMPDIR": str(wtmp), "DASK_LOGGING__DISTRIBUTED": "warning"}
    procs: list[subprocess.Popen[bytes]] = []
    logs = []
    try:
        def start(args: list[str], name: str) -> None:
            log = open(root / f"{name}.log", "wb")
            logs.append(log)
            procs.append(subprocess.Popen([dask, *args], env=env, stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True))

        start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
              "scheduler")
        for i in range(2):
            start(["worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                   "--name", f"w{i}", "--local-directory", str(root / f"w{i}")], f"w{i}")
        with distributed.Client(address, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        yield address, wtmp
    finally:
        _stop(procs)
        for log in logs:
            log.close()


def _reproduce(out: Path, *extra: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, SIZES_ENV: json.dumps(SIZES)}
    return subprocess.Popen([sys.executable, "-m", "elegant_mj", "reproduce", "--quick",
                             "--out", str(out), "--workers", "2", *extra], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _finish(p: subprocess.Popen[bytes]) -> None:
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()[-2000:]


@pytest.fixture(scope="module")
def process_results(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("ref") / "process"
    _finish(_reproduce(out))
    return (out / "results.json").read_bytes()


def test_a_real_cluster_gives_the_process_backends_results(cluster, process_results, tmp_path):
    address, wtmp = cluster
    out = tmp_path / "dask"
    _finish(_reproduce(out, "--backend", "dask", "--address", address))
    assert (out / "results.json").read_bytes() == process_results
    # Shipped back: the workers' scratch directories are gone, the client holds every run.
    assert not list((wtmp / "elegant_mj-units").glob("*/trials.jsonl"))
    assert len(list(out.glob("*/*/unit.json"))) == 2 + 2 + 2 + 2


def _worker_pids(address: str) -> list[int]:
    with distributed.Client(address, timeout="30s") as c:
        return sorted(int(pid) for pid in c.run(os.getpid).values())


def test_a_worker_killed_mid_run_is_retried_and_results_stay_identical(
        cluster, process_results, tmp_path):
    address, wtmp = cluster
    before = _worker_pids(address)
    out = tmp_path / "dask-killed"
    p = _reproduce(out, "--backend", "dask", "--address", address)
    try:
        deadline = time.monotonic() + 300
        # Mid-run: a unit has written a trial in a worker's scratch directory.
        while not any(f.stat().st_size for f in wtmp.glob("elegant_mj-units/*/trials.jsonl")):
            assert p.poll() is None, "reproduce ended before a worker could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(before[0], signal.SIGKILL)  # a worker process this module started
        assert p.poll() is None, "the kill came after the run had ended"
    finally:
        _finish(p)
    assert (out / "results.json").read_bytes() == process_results
    assert before[0] not in _worker_pids(address)  # it died; its nanny started a new one

"""`reproduce --backend dask --address` on a real cluster: a `dask scheduler` and two
`dask worker` processes started as separate programs on 127.0.0.1 (not a LocalCluster); and
SIGTERM to a Dask batch's parent, on that cluster and on the command's own LocalCluster."""

from __future__ import annotations

import json
import os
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


def _dask_cli() -> list[str]:
    # The test's own interpreter: a `dask` script of a copied venv may start another one's.
    try:
        import dask.cli  # noqa: F401
    except ImportError:
        pytest.skip("the dask command is not installed")
    return [sys.executable, "-m", "dask"]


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
            procs.append(subprocess.Popen([*dask, *args], env=env, stdout=log,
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


# ---- SIGTERM to a Dask batch's parent (issue 23 item 10) -------------------------------------
# Its units stop within 2 s, on its own LocalCluster and on the scheduler above (someone
# else's), the parent exits 143 with one line, and `--resume` completes the batch.
TRIALS = "120"  # a few seconds per unit: still running when the signal comes
STOP_WITHIN_S = 2.0


def _experiment(out: Path, env: dict[str, str], *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "elegant_mj", "experiment", "quick-learning", "--out", str(out),
         "--seeds", "3", "--workers", "2", "--backend", "dask", "--trials", TRIALS, "--set",
         "trial.timeout_cycles=2", *extra],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True)


def _scratch_trials(tmp: Path) -> dict[Path, int]:
    out = {}
    for p in tmp.glob("elegant_mj-units/*/trials.jsonl"):
        try:
            out[p] = len(p.read_text().splitlines())
        except OSError:  # removed meanwhile
            pass
    return out


def _wait_until_running(tmp: Path, p: subprocess.Popen[str], lines: int = 2) -> None:
    deadline = time.monotonic() + 600
    while not any(n >= lines for n in _scratch_trials(tmp).values()):
        assert p.poll() is None, p.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "no unit started"
        time.sleep(0.05)


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln
             and not ln.startswith("quick-learning")]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert lines[0].startswith("elegant-mj: error: interrupted by SIGTERM"), err
    return lines[0]


def _resume_completes(out: Path, env: dict[str, str], *extra: str) -> None:
    p = _experiment(out, env, *extra, "--resume")
    err = p.communicate(timeout=900)[1]
    assert p.returncode == 0, err[-3000:]
    assert sorted(q.parent.name for q in out.glob("*/unit.json")) == [
        "seed-000", "seed-001", "seed-002"]
    assert (out / "summary.json").exists()


def _live_workers(session: int) -> list[int]:
    """The processes of the command's session that run a Dask worker (spawned by its
    LocalCluster), zombies excepted."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if os.getsid(int(d.name)) != session:
                continue
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes()
        except (OSError, ProcessLookupError):
            continue
        if stat.rsplit(")", 1)[1].split()[0] != "Z" and b"spawn_main" in cmd:
            found.append(int(d.name))
    return found


def test_sigterm_stops_a_local_dask_batch_within_2s_and_resume_completes(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}  # the local workers' scratch directories
    out = tmp_path / "e"
    p = _experiment(out, env)
    _wait_until_running(tmp, p)
    assert _live_workers(p.pid), "the LocalCluster's workers were not found"
    t_sig = time.monotonic()
    p.send_signal(signal.SIGTERM)
    # A stopped unit removes its scratch directory (a new batch would not resume from it):
    # none left means no unit runs. The worker processes then close with the cluster.
    while units := _scratch_trials(tmp):
        assert time.monotonic() - t_sig < STOP_WITHIN_S, (
            f"units still running {STOP_WITHIN_S} s after SIGTERM: {units}")
        time.sleep(0.02)
    err = p.communicate(timeout=60)[1]
    assert p.returncode == 143, err
    _one_line(err)
    deadline = time.monotonic() + 10
    while _live_workers(p.pid):  # they go with their parent, whatever its close did
        assert time.monotonic() < deadline, _live_workers(p.pid)
        time.sleep(0.05)
    _resume_completes(out, env)


def _our_tasks(client) -> list[str]:
    def running(dask_worker) -> list[str]:
        return [str(k) for k, ts in dask_worker.state.tasks.items()
                if str(k).startswith("unit-") and ts.state in
                ("executing", "long-running", "cancelled", "resumed")]

    return sorted(k for keys in client.run(running).values() for k in keys)


def test_sigterm_stops_our_units_on_someone_elses_scheduler_within_2s(cluster, tmp_path):
    address, wtmp = cluster
    env = dict(os.environ)
    out = tmp_path / "e"
    with distributed.Client(address, timeout="60s") as watcher:
        p = _experiment(out, env, "--address", address)
        _wait_until_running(wtmp, p)
        assert _our_tasks(watcher), "no unit of ours runs on the cluster"
        t_sig = time.monotonic()
        p.send_signal(signal.SIGTERM)
        # A cancelled task still "executing" in its worker's thread counts as running.
        while running := _our_tasks(watcher):
            assert time.monotonic() - t_sig < STOP_WITHIN_S, (
                f"the cluster still runs {running} {STOP_WITHIN_S} s after SIGTERM "
                f"({_scratch_trials(wtmp)})")
            time.sleep(0.02)
        err = p.communicate(timeout=60)[1]
        assert p.returncode == 143, err
        _one_line(err)
        left = _scratch_trials(wtmp)
        time.sleep(1.0)
        assert _scratch_trials(wtmp) == left == {}, "a cancelled unit kept or grew its scratch"
        assert len(watcher.scheduler_info()["workers"]) == 2  # the cluster itself lives on
    _resume_completes(out, env, "--address", address)

"""Faults from outside, in real processes (beside tests/test_bad_input.py): disk faults while
logging MCAP, corrupt caches, inputs the project did not write, and signals at any moment.
Each ends in one line (exit 2, or 130/143 for signals) and leaves what is on disk usable."""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

TINY = ["--set", "trial.timeout_cycles=2", "--quiet"]


def _run(args: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 180,
         preexec=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "elegant_mj", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})}, preexec_fn=preexec)


def _lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.strip()]


def _one_line(r: subprocess.CompletedProcess, needle: str, code: int = 2) -> str:
    """The one error line (a cold numba cache that cannot be written may add its warning)."""
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in _lines(r.stderr) if not ln.startswith("elegant-mj: warning: numba")]
    assert len(lines) == 1 and lines[0].startswith("elegant-mj: error:"), r.stderr
    assert needle in lines[0], lines[0]
    return lines[0]


# ---- disk faults while logging MCAP -------------------------------------------------------------
def _limit(nbytes: int):
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, resource.RLIM_INFINITY))
    return set_limit


def _check_log_fault(out: Path, r: subprocess.CompletedProcess, needle: str, tmp: Path) -> None:
    _one_line(r, needle)
    assert "foxglove" not in r.stderr  # not one of the SDK's per-message warnings
    # Every finished trial is kept, numbered from 1, and the log is recoverable.
    recs = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert recs and [x["trial"] for x in recs] == list(range(1, len(recs) + 1))
    rec = _run(["log", "recover", str(out / "log.mcap"), str(tmp / "fixed.mcap")], tmp)
    assert rec.returncode == 0, rec.stderr
    assert "recovered" in rec.stdout
    # ... and the run resumes (the log catches up on the trials it lacks).
    again = _run(["learn", "--out", str(out), "--resume", "--mcap", "--trials",
                  str(len(recs) + 1), *TINY], tmp)
    assert again.returncode == 0, again.stderr


def test_file_too_large_while_logging(tmp_path):
    out = tmp_path / "run"
    r = _run(["learn", "--out", str(out), "--mcap", "--trials", "40", *TINY], tmp_path,
             preexec=_limit(150_000))
    _check_log_fault(out, r, "file too large", tmp_path)


def test_disk_full_while_logging(tmp_path):
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        out = mnt / "run"
        r = _run(["learn", "--out", str(out), "--mcap", "--trials", "40", *TINY], tmp_path)
        assert r.returncode == 2, r.stderr
        _one_line(r, "no space left")
        assert "foxglove" not in r.stderr
        recs = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
        assert recs and [x["trial"] for x in recs] == list(range(1, len(recs) + 1))
        rec = _run(["log", "recover", str(out / "log.mcap"), str(tmp_path / "fixed.mcap")],
                   tmp_path)
        assert rec.returncode == 0, rec.stderr
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


# EIO: no way was found to make a regular file fail with EIO on this machine without root
# (a pty slave gives a real EIO once its master closes, but the MCAP writer needs a seekable
# file and the CLI refuses a device as log.mcap; a closed pipe gives EPIPE; /dev/full
# ENOSPC). So the error is injected at the real write(2) call, below every line of the
# project's code: an LD_PRELOAD library whose write() fails with EIO, as a failing disk's
# would, once log.mcap has taken its byte budget. Everything above it is the real command.
_EIO_SHIM = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
static ssize_t (*real_write)(int, const void *, size_t);
static long long budget = -1;
ssize_t write(int fd, const void *buf, size_t n) {
    if (!real_write) real_write = (ssize_t (*)(int, const void *, size_t))dlsym(RTLD_NEXT, "write");
    if (budget < 0) { const char *e = getenv("EIO_AFTER_BYTES"); budget = e ? atoll(e) : 0; }
    char link[64], path[4096];
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    ssize_t k = readlink(link, path, sizeof path - 1);
    if (k > 9) {
        path[k] = 0;
        if (strcmp(path + k - 9, "/log.mcap") == 0) {
            if ((long long)n > budget) { errno = EIO; return -1; }
            budget -= (long long)n;
        }
    }
    return real_write(fd, buf, n);
}
"""


def _eio_shim(tmp: Path) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if not cc:
        pytest.skip("needs a C compiler for the EIO write shim")
    src, lib = tmp / "eio.c", tmp / "eio.so"
    src.write_text(_EIO_SHIM)
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(lib), str(src), "-ldl"], check=True,
                   capture_output=True)
    return lib


def test_io_error_while_logging(tmp_path):
    lib = _eio_shim(tmp_path)
    out = tmp_path / "run"
    r = _run(["learn", "--out", str(out), "--mcap", "--trials", "40", *TINY], tmp_path,
             env={"LD_PRELOAD": str(lib), "EIO_AFTER_BYTES": "150000"})
    assert (out / "log.mcap").stat().st_size <= 150_000  # the budget was reached mid-run
    _check_log_fault(out, r, "Input/output error", tmp_path)
    assert str(out / "log.mcap") in r.stderr  # the line names the file


def _session_cache() -> Path:
    return Path(os.environ["ELEGANT_MJ_CACHE"])


def _cache_with_numba(tmp: Path, copy_numba: bool = False) -> Path:
    """A cache directory of its own for a subprocess: its calibrations apart, the compiled
    loop of this session's cache shared (or copied, to be damaged)."""
    from elegant_mj.controllers import _jit

    root = tmp / "cache"
    (root / "numba").mkdir(parents=True)
    src = _jit.cache_dir()  # this session's, warm by now
    if copy_numba:
        import shutil

        shutil.copytree(src, root / "numba" / src.name)
    else:
        (root / "numba" / src.name).symlink_to(src)
    return root


def _learn(tmp: Path, out: str, cache: Path) -> subprocess.CompletedProcess:
    return _run(["learn", "--out", str(tmp / out), "--trials", "3", *TINY], tmp,
                env={"ELEGANT_MJ_CACHE": str(cache)})


def _cal_entry(cache: Path) -> Path:
    from elegant_mj.config import Config, physics_key

    return cache / f"calibration-{physics_key(Config())}.json"


CORRUPT_CALIBRATIONS = {
    "nan-stride": lambda d: {**d, "stride_m": float("nan")},
    "string-amp": lambda d: {**d, "amp": "0.7"},
    "bool-amp": lambda d: {**d, "amp": True},
    "missing-field": lambda d: {k: v for k, v in d.items() if k != "amp_pp"},
    "extra-field": lambda d: {**d, "spare": 1.0},
    "other-key": lambda d: {**d, "key": "0" * 16},
    "list": lambda d: [d],
    "truncated": None,
    "random-bytes": None,
}


@pytest.mark.parametrize("damage", list(CORRUPT_CALIBRATIONS))
def test_a_corrupt_calibration_entry_is_recomputed(damage, tmp_path, calibration, capsys):
    from elegant_mj import errors
    from elegant_mj.config import Config
    from elegant_mj.sim import calibration as C

    path = tmp_path / "calibration-x.json"
    good = json.dumps(calibration.to_dict(), indent=2)
    change = CORRUPT_CALIBRATIONS[damage]
    if damage == "truncated":
        path.write_text(good[: len(good) // 2])
    elif damage == "random-bytes":
        path.write_bytes(os.urandom(300))
    else:
        path.write_text(json.dumps(change(calibration.to_dict())))
    errors._WARNED.discard("calibration-cache")
    capsys.readouterr()
    assert C.cached(path, calibration.key) is None
    err = capsys.readouterr().err
    assert len(_lines(err)) == 1 and "calibration cache entry" in err and "corrupt" in err
    assert C.cached(tmp_path / "none.json", calibration.key) is None  # absent: no warning
    assert capsys.readouterr().err == ""
    assert C.cached(path.with_name("ok.json"), calibration.key) is None
    (tmp_path / "ok.json").write_text(good)
    assert C.cached(tmp_path / "ok.json", calibration.key) == calibration
    assert calibration.key == C.physics_key(Config())


def test_learn_over_a_nan_calibration_entry_gives_a_clean_caches_trials(tmp_path):
    cache = _cache_with_numba(tmp_path)
    clean = _learn(tmp_path, "clean", cache)
    assert clean.returncode == 0 and not _lines(clean.stderr), clean.stderr
    entry = _cal_entry(cache)
    good = json.loads(entry.read_text())
    for value in (float("nan"), "0.06"):
        entry.write_text(json.dumps({**good, "stride_m": value}))
        r = _learn(tmp_path, f"bad-{value}", cache)
        assert r.returncode == 0, r.stderr
        assert len(_lines(r.stderr)) == 1 and "elegant-mj: warning: calibration" in r.stderr
        assert (tmp_path / f"bad-{value}" / "trials.jsonl").read_bytes() == \
            (tmp_path / "clean" / "trials.jsonl").read_bytes()
        assert json.loads(entry.read_text()) == good  # replaced by the recomputed entry


def test_a_damaged_numba_cache_is_compiled_again(tmp_path):
    cache = _cache_with_numba(tmp_path)
    clean = _learn(tmp_path, "clean", cache)
    assert clean.returncode == 0, clean.stderr
    damaged = _cache_with_numba(tmp_path / "d", copy_numba=True)
    (damaged / _cal_entry(cache).name).write_bytes(_cal_entry(cache).read_bytes())
    # This checkout's own: numba names a module's cache folder by its directory's path, and
    # a cache shared by two checkouts (a clone beside its origin) holds a folder for each.
    from numba.core.caching import _CacheLocator

    from elegant_mj.sim import kernel

    sim = next((damaged / "numba").glob("*")) / _CacheLocator.get_suitable_cache_subpath(
        kernel.__file__)
    nbc = next(sim.glob("kernel.run_trial-*.nbc"))
    nbc.write_bytes(nbc.read_bytes()[: nbc.stat().st_size // 2])  # truncated
    next(sim.glob("sensing.monitor_step-*.nbi")).write_bytes(os.urandom(300))  # foreign bytes
    r = _learn(tmp_path, "after", damaged)
    assert r.returncode == 0, r.stderr
    lines = _lines(r.stderr)
    assert len(lines) <= 1 and all("elegant-mj: warning: numba's cache" in ln for ln in lines)
    assert (tmp_path / "after" / "trials.jsonl").read_bytes() == \
        (tmp_path / "clean" / "trials.jsonl").read_bytes()
    again = _learn(tmp_path, "again", damaged)  # the cache was repaired: no warning now
    assert again.returncode == 0 and not _lines(again.stderr), again.stderr


# ---- MCAP files this project did not write ------------------------------------------------------
def _foreign_logs(d: Path) -> dict[str, Path]:
    """Valid MCAP files from another program (other topics, encodings, a /trial topic of its
    own), and damaged ones that declare lengths far beyond the file, or hide gigabytes of
    holes (a sparse file) after a valid header."""
    import struct

    from mcap.writer import CompressionType, Writer

    out = {}
    for name, comp in (("foreign", CompressionType.NONE), ("foreign-zstd", CompressionType.ZSTD)):
        p = out[name] = d / f"{name}.mcap"
        with open(p, "wb") as fh:
            w = Writer(fh, compression=comp)
            w.start(profile="ros2", library="someone-else 1.0")
            sid = w.register_schema("std_msgs/String", "ros2msg", b"string data")
            cid = w.register_channel("/chatter", "cdr", sid)
            tid = w.register_channel("/trial", "json", 0)
            for i in range(50):
                w.add_message(cid, i * 1000, b"\x00\x01" * 10, i * 1000)
            for i, body in enumerate((b'{"trial": "x"}', b"[1, 2]",
                                      b'{"trial": 1e999, "event": "end"}', b"\xff")):
                w.add_message(tid, 5 + i, body, 5 + i)
            w.add_metadata("weird", {"a": "b"})
            w.add_attachment(0, 0, "x.bin", "application/octet-stream", b"\xff" * 100)
            w.finish()
    data = out["foreign"].read_bytes()
    head = data[:8 + 9 + struct.unpack("<Q", data[9:17])[0]]  # magic and header record

    def rec(opcode: int, body: bytes, pad: int = 100) -> bytes:
        return bytes([opcode]) + struct.pack("<Q", len(body) + pad) + body + b"\x00" * pad

    damaged = {
        "huge-record": head + bytes([0x06]) + struct.pack("<Q", 2**40) + b"\x00" * 2000,
        "huge-chunk-field": head + rec(0x06, struct.pack("<QQQI", 0, 10, 2**60, 0)
                                       + struct.pack("<I", 0) + struct.pack("<Q", 2**50)),
        "huge-attachment": head + rec(0x09, struct.pack("<QQI", 0, 0, 1) + b"a"
                                      + struct.pack("<I", 1) + b"b" + struct.pack("<Q", 2**45)),
    }
    for name, body in damaged.items():
        out[name] = d / f"{name}.mcap"
        out[name].write_bytes(body)
    out["sparse"] = d / "sparse.mcap"
    with open(out["sparse"], "wb") as fh:
        fh.write(head)
        fh.truncate(8 << 30)  # 8 GB, all holes: nothing on disk
    return out


def test_foreign_and_hostile_mcap_files_end_in_bounded_time_and_memory(tmp_path):
    logs = _foreign_logs(tmp_path)
    script = (
        "import json, resource, sys, time\n"
        "from elegant_mj.cli import main\n"
        "times = {}\n"
        "for p in sys.argv[1:]:\n"
        "    for args in (['info', p], ['recover', p, p + '.out']):\n"
        "        t = time.monotonic()\n"
        "        code = main(['log', *args])\n"
        "        times[args[0] + ' ' + p.rsplit('/', 1)[1]] = (code, time.monotonic() - t)\n"
        "print(json.dumps({'times': times, 'maxrss_kb': "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))\n")
    r = subprocess.run([sys.executable, "-c", script, *map(str, logs.values())], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["maxrss_kb"] < 1 << 20, res  # under 1 GB, whatever the files declare
    for case, (code, seconds) in res["times"].items():
        assert code in (0, 2) and seconds < 20, (case, code, seconds)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    # Every case printed at most its one line.
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) <= len(res["times"])
    for name in ("foreign", "foreign-zstd"):  # valid files are summarised and recovered whole
        assert res["times"][f"info {name}.mcap"][0] == 0
        assert res["times"][f"recover {name}.mcap"][0] == 0
        assert "recovered 54 messages" in r.stdout


# ---- signals from the first millisecond ---------------------------------------------------------
def _console_script() -> str:
    exe = Path(sys.executable).with_name("elegant-mj")
    return str(exe) if exe.exists() else ""


def _has_mapped(pid: int, name: str) -> bool:
    try:
        return name in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.parametrize("after", [0.0, 0.02, 0.1, 0.5])
def test_sigint_while_the_command_starts_is_one_line_and_130(after, tmp_path):
    # The entry module installs the handlers before the command line is imported. The _json
    # extension module appears in the process's maps while that import runs (config, cli),
    # before `cli.safety` installs the command's own handlers: these signals land in the
    # import, or in the command's first steps. (Neither the package nor the entry module
    # imports json; if one ever does, pick another module of the command line's imports.)
    import signal
    import time

    exe = _console_script()
    if not exe or not Path("/proc/self/maps").exists():
        pytest.skip("needs the installed console script and /proc")
    p = subprocess.Popen([exe, "learn", "--out", str(tmp_path / "r"), "--trials", "100000",
                          *TINY], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not _has_mapped(p.pid, "/_json."):
        assert p.poll() is None and time.monotonic() - t0 < 120, p.communicate()
        time.sleep(0.002)
    time.sleep(after)
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 130, err
    lines = _lines(err)
    assert "Traceback" not in err and len(lines) == 1, err
    assert lines[0].startswith("elegant-mj: error: interrupted by SIGINT"), err


def test_sigint_before_python_has_started_kills_quietly(tmp_path):
    # Before the interpreter installs its own handler the default action ends the process
    # (status 130 in a shell) without a word: nothing of the project has run yet.
    import signal

    exe = _console_script()
    if not exe:
        pytest.skip("needs the installed console script")
    p = subprocess.Popen([exe, "learn", "--out", str(tmp_path / "r"), *TINY],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # Not before its exec: a signal between fork and exec reaches the forked copy of this
    # test process, whose handler only sets a flag that exec discards (the command then ran
    # to its end, exit 0, in a full suite).
    deadline = time.monotonic() + 60
    while b"learn" not in _cmdline(p.pid) and p.poll() is None and time.monotonic() < deadline:
        pass
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    assert p.returncode in (-signal.SIGINT, 130), err
    assert "elegant-mj" not in err or len(_lines(err)) == 1, err
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_sigterm_to_a_batch_parent_stops_its_workers_and_resume_continues(tmp_path):
    import signal
    import time

    if not Path(f"/proc/{os.getpid()}/task").is_dir():
        pytest.skip("needs /proc to see the workers")
    out = tmp_path / "e"
    # 400 trials per seed: seconds of work left when the signal comes, and a resume that ends.
    argv = ["experiment", "quick-learning", "--out", str(out), "--seeds", "2", "--workers",
            "2", "--trials", "400"]
    p = subprocess.Popen([sys.executable, "-m", "elegant_mj", *argv],
                         cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    seeds = [out / f"seed-{s:03d}" / "trials.jsonl" for s in (0, 1)]
    t0 = time.monotonic()
    while not all(f.exists() and f.read_text().count("\n") >= 2 for f in seeds):
        assert p.poll() is None and time.monotonic() - t0 < 180, p.communicate()
        time.sleep(0.05)
    workers = _children(p.pid)
    assert workers
    p.send_signal(signal.SIGTERM)  # the parent alone, as a batch system does
    t_sig = time.monotonic()
    while any(_alive(w) for w in workers) and time.monotonic() - t_sig < 30:
        time.sleep(0.01)
    stopped_s = time.monotonic() - t_sig
    err = p.communicate(timeout=60)[1]
    exit_s = time.monotonic() - t_sig
    assert not any(_alive(w) for w in workers)
    assert stopped_s <= 2.0, f"workers stopped {stopped_s:.2f} s after SIGTERM"
    assert exit_s <= 5.0, f"the parent exited {exit_s:.2f} s after SIGTERM"
    assert p.returncode == 143, err
    lines = [ln for ln in _lines(err) if ln.startswith("elegant-mj")]
    assert len(lines) == 1 and "interrupted by SIGTERM" in lines[0], err
    before = [f.read_text().splitlines() for f in seeds]
    assert all(0 < len(b) < 400 for b in before), [len(b) for b in before]
    r = _run([*argv, "--resume"], tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    for f, old in zip(seeds, before, strict=True):
        recs = [json.loads(x) for x in f.read_text().splitlines()]
        assert [x["trial"] for x in recs] == list(range(1, 401))
        # the finished trials are kept (a line after the last checkpoint is run again, the same)
        assert f.read_text().splitlines()[:len(old) - 1] == old[:len(old) - 1]

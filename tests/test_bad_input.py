"""A hostile user's corpus: every bad input ends in one line, `elegant-mj: error: ...`, with
exit code 2 (130/143 for signals), no traceback, and every file already on disk unchanged.

Most cases run in this process through `main(argv)`; the signal, broken-pipe and file-size
cases are real subprocesses. Each case sets up its files under a fresh directory, hashes the
whole tree, runs, and compares the tree again (a refused command creates nothing either).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from elegant_mj.cli import main
from elegant_mj.cli.ownership import MARKER
from elegant_mj.config import Config, save_toml

TINY = ["--trials", "2", "--set", "trial.timeout_cycles=2", "--quiet"]
"""Two trials of at most two CPG cycles: the smallest real run."""
LONG = "x" * 300
_DOCS = Path(__file__).resolve().parents[1] / "docs"


# ---- the base run every run-file case damages a copy of -----------------------------------------
@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("base") / "run"
    assert main(["learn", "--out", str(d), *TINY]) == 0
    return d


@pytest.fixture(scope="module")
def base_log(tmp_path_factory) -> Path:
    """A real MCAP log of a tiny run (`learn --mcap`)."""
    d = tmp_path_factory.mktemp("logged") / "run"
    assert main(["learn", "--out", str(d), "--mcap", *TINY]) == 0
    return d / "log.mcap"


def tree(root: Path) -> dict[str, str]:
    """Every entry under root: files by sha256, directories and others by kind."""
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root)] = "dir"
        for name in filenames:
            p = Path(dirpath) / name
            key = os.path.relpath(p, root)
            if p.is_symlink() or not p.is_file():
                out[key] = "special"
            else:
                out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def one_error_line(err: str, needle: str) -> str:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("elegant-mj: error:"), lines[0]
    assert needle in lines[0], lines[0]
    return lines[0]


# ---- helpers that build the damaged inputs ------------------------------------------------------
class Ctx:
    def __init__(self, root: Path, base: Path, log: Path) -> None:
        self.root, self.base, self.log = root, base, log
        self.env: dict[str, str] = {}

    def mcap(self, name: str = "in.mcap", keep: int | None = None) -> Path:
        """A copy of the real log, cut to its first `keep` bytes."""
        data = self.log.read_bytes()
        return self.file(name, data if keep is None else data[:keep])

    def run(self, name: str = "run") -> Path:
        d = self.root / name
        shutil.copytree(self.base, d)
        return d

    def file(self, name: str, data: bytes | str) -> Path:
        p = self.root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data.encode() if isinstance(data, str) else data)
        return p

    def npy(self, name: str, arr: np.ndarray) -> Path:
        p = self.root / name
        np.save(p, arr)
        return p

    def npz(self, name: str, **arrays: np.ndarray) -> Path:
        p = self.root / name
        with open(p, "wb") as fh:
            np.savez(fh, **arrays)
        return p


def _trials_lines(c: Ctx, lines: list[str]) -> list[str]:
    d = c.run()
    (d / "trials.jsonl").write_text("".join(ln + "\n" for ln in lines))
    (d / "checkpoint.npz").unlink()
    return ["learn", "--out", str(d), "--resume", *TINY]


def _trials_bytes(data: bytes) -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        d = c.run()
        (d / "trials.jsonl").write_bytes(data)
        return ["learn", "--out", str(d), "--resume", *TINY]
    return setup


def _rec(c: Ctx, k: int) -> dict:
    lines = (c.base / "trials.jsonl").read_text().splitlines()
    return json.loads(lines[k])


def _edit_rec(k: int, change: Callable[[dict], object]) -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        recs = [_rec(c, 0), _rec(c, 1)]
        change(recs[k])
        return _trials_lines(c, [json.dumps(r) for r in recs])
    return setup


def _ckpt(**arrays: np.ndarray) -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        d = c.run()
        (d / "checkpoint.npz").unlink()
        with open(d / "checkpoint.npz", "wb") as fh:
            np.savez(fh, **arrays)
        return ["learn", "--out", str(d), "--resume", *TINY]
    return setup


def _ckpt_bytes(change: Callable[[bytes], bytes]) -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        d = c.run()
        p = d / "checkpoint.npz"
        p.write_bytes(change(p.read_bytes()))
        return ["learn", "--out", str(d), "--resume", *TINY]
    return setup


def _npy_bytes(arr: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _run_file_is_dir(name: str, *extra: str) -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        d = c.run()
        p = d / name
        if p.exists():
            p.unlink()
        p.mkdir()
        (p / "keep").write_text("x")
        return ["learn", "--out", str(d), *extra, *TINY]
    return setup


def _weights(make: Callable[[Ctx], Path]) -> Callable[[Ctx], list[str]]:
    return lambda c: ["learn", "--out", str(c.root / "new"), "--weights", str(make(c)), *TINY]


def _config(text: bytes | str, cmd: str = "learn") -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        p = c.file("bad.toml", text)
        if cmd == "model":
            return ["model", "export", str(c.root / "m.xml"), "--config", str(p)]
        return ["learn", "--out", str(c.root / "new"), "--config", str(p), *TINY]
    return setup


def _saved_experiment(cmd: list[str], **fields: object) -> Callable[[Ctx], list[str]]:
    """An experiment/reproduce directory whose saved config.toml is the default one (with
    `fields` changed), resumed with `cmd`."""
    def setup(c: Ctx) -> list[str]:
        d = c.root / "exp"
        _mark(d, "reproduce" if cmd[0] == "reproduce" else f"experiment {cmd[1]}")
        cfg = Config()
        for k, v in fields.items():
            sec, key = k.split("__")
            setattr(getattr(cfg, sec), key, v)
        save_toml(cfg, d / "config.toml")
        (d / "seed-000").mkdir()
        (d / "seed-000" / "trials.jsonl").write_text('{"trial": 1}\n')
        n = 1 if cmd[0] == "reproduce" else 2
        resume = [] if "--fresh" in cmd else ["--resume"]
        args = [a for a in cmd if a != "--fresh"]
        return [*args[:n], "--out", str(d), *resume, *args[n:]]
    return setup


def _sizes(value: str) -> Callable[[Ctx], list[str]]:
    def setup(c: Ctx) -> list[str]:
        c.env["ELEGANT_MJ_REPRODUCE_SIZES"] = value
        return ["reproduce", "--out", str(c.root / "r")]
    return setup


def _huge_header(c: Ctx) -> Path:
    p = c.npy("w.npy", np.zeros(3))
    p.write_bytes(p.read_bytes().replace(b"(3,)", b"(99999999999,)"))
    return p


def _unit_file_dir(c: Ctx) -> list[str]:
    d = c.root / "e" / "seed-001" / "log.mcap"
    d.mkdir(parents=True)
    _mark(c.root / "e", "experiment quick-learning")
    return ["experiment", "quick-learning", "--out", str(c.root / "e"), "--seeds", "2",
            "--mcap", *TINY[:-1]]


def _mark(d: Path, maker: str) -> Path:
    """Make `d` a directory of `elegant-mj MAKER`, as that command would have left it."""
    d.mkdir(parents=True, exist_ok=True)
    (d / MARKER).write_text(json.dumps({"made_by": maker}) + "\n")
    return d


def _deep(n: int, open_: str, close: str) -> str:
    return "v = " + open_ * n + "1" + close * n + "\n"


# ---- the corpus ---------------------------------------------------------------------------------
# (id, setup(ctx) -> argv, needle that the one error line must contain)
CASES: list[tuple[str, Callable[[Ctx], list[str]], str]] = [
    # flags
    ("learn-out-empty", lambda c: ["learn", "--out", "", *TINY], "--out is empty"),
    ("learn-out-blank", lambda c: ["learn", "--out", "  ", *TINY], "--out is empty"),
    ("experiment-out-empty", lambda c: ["experiment", "quick-learning", "--out", ""],
     "--out is empty"),
    ("reproduce-out-empty", lambda c: ["reproduce", "--out", ""], "--out is empty"),
    ("rollout-out-empty", lambda c: ["rollout", "--out", ""], "--out is empty"),
    ("experiment-workers-0", lambda c: ["experiment", "quick-learning", "--out",
                                        str(c.root / "e"), "--workers", "0"], "--workers"),
    ("experiment-workers-neg", lambda c: ["experiment", "quick-learning", "--out",
                                          str(c.root / "e"), "--workers", "-2"], "--workers"),
    ("reproduce-workers-0", lambda c: ["reproduce", "--out", str(c.root / "r"), "--workers",
                                       "0"], "--workers"),
    ("reproduce-workers-neg", lambda c: ["reproduce", "--out", str(c.root / "r"), "--workers",
                                         "-1"], "--workers"),
    ("reproduce-workers-text", lambda c: ["reproduce", "--out", str(c.root / "r"), "--workers",
                                          "two"], "not an integer"),
    ("address-garbage", lambda c: ["reproduce", "--out", str(c.root / "r"), "--backend",
                                   "dask", "--address", "not an address"], "--address"),
    ("address-port-range", lambda c: ["reproduce", "--out", str(c.root / "r"), "--backend",
                                      "dask", "--address", "tcp://host:99999"], "--address"),
    ("address-no-port", lambda c: ["reproduce", "--out", str(c.root / "r"), "--backend",
                                   "dask", "--address", "tcp://host"], "--address"),
    ("address-bad-scheme", lambda c: ["reproduce", "--out", str(c.root / "r"), "--backend",
                                      "dask", "--address", "http://h:8786"], "--address"),
    ("address-tls", lambda c: ["reproduce", "--out", str(c.root / "r"), "--backend", "dask",
                               "--address", "tls://h:8786"], "other schemes"),
    ("address-ucx", lambda c: ["study", "gating", "--out", str(c.root / "s"), "--backend",
                               "dask", "--address", "ucx://h:8786"], "other schemes"),
    ("address-ws", lambda c: ["experiment", "quick-learning", "--out", str(c.root / "e"),
                              "--backend", "dask", "--address", "ws://h:8786"], "tcp://"),
    ("mujoco-gl-bogus", lambda c: (c.env.update(MUJOCO_GL="bogus"), [
        "learn", "--out", str(c.root / "n"), *TINY])[1], "MUJOCO_GL='bogus'"),
    ("mujoco-gl-bogus-rollout", lambda c: (c.env.update(MUJOCO_GL="glx "), [
        "rollout", "--episodes", "1"])[1], "MUJOCO_GL='glx '"),
    ("address-without-dask", lambda c: ["reproduce", "--out", str(c.root / "r"),
                                        "--address", "tcp://h:8786"], "--backend dask"),
    ("seeds-0", lambda c: ["experiment", "quick-learning", "--out", str(c.root / "e"),
                           "--seeds", "0"], "--seeds"),
    ("trials-text", lambda c: ["learn", "--out", str(c.root / "n"), "--trials", "many"],
     "not an integer"),
    ("seed-negative", lambda c: ["learn", "--out", str(c.root / "n"), "--seed", "-1"],
     "run.seed"),
    ("scale-inf", lambda c: ["learn", "--out", str(c.root / "n"), "--scale", "inf"],
     "trial.scale"),
    ("set-no-equals", lambda c: ["learn", "--out", str(c.root / "n"), "--set", "run.seed"],
     "key=value"),
    ("set-empty-key", lambda c: ["learn", "--out", str(c.root / "n"), "--set", "=1"],
     "unknown configuration key"),
    ("set-section", lambda c: ["learn", "--out", str(c.root / "n"), "--set", "controller=1"],
     "is a section"),
    ("set-int-float", lambda c: ["learn", "--out", str(c.root / "n"), "--set",
                                 "controller.n_cells=1.5"], "must be an integer"),
    ("set-list", lambda c: ["learn", "--out", str(c.root / "n"), "--set",
                            "trial.scale=[1, 2]"], "must be a number"),
    ("set-huge-int", lambda c: ["learn", "--out", str(c.root / "n"), "--set",
                                "run.seed=99999999999999999999999"], "run.seed"),
    ("set-deep-nesting", lambda c: ["learn", "--out", str(c.root / "n"), "--set",
                                    "run.seed=" + "[" * 3000 + "]" * 3000], "nested too deeply"),
    ("preset-unknown", lambda c: ["learn", "--out", str(c.root / "n"), "--preset", "fast"],
     "unknown preset"),
    ("resume-with-weights", lambda c: ["learn", "--out", str(c.run()), "--resume", "--weights",
                                       str(c.npy("w.npy", np.zeros(40))), *TINY], "--weights"),
    ("learn-into-finished-run", lambda c: ["learn", "--out", str(c.run()), *TINY],
     "already holds a run"),
    ("bench-repeats-0", lambda c: ["bench", "--repeats", "0"], "--repeats"),
    ("bench-trials-negative", lambda c: ["bench", "--trials", "-4"], "--trials"),
    ("sizes-not-json", _sizes("{quick"), "not valid JSON"),
    ("sizes-heights-text", _sizes('{"footstep_variance": {"heights": ["a"]}}'), "heights"),
    ("sizes-heights-number", _sizes('{"footstep_variance": {"heights": 5}}'), "heights"),
    ("sizes-seeds-float", _sizes('{"quick_learning": {"seeds": 1.5}}'), "seeds"),
    ("sizes-unknown", _sizes('{"exp9": {}}'), "unknown experiment"),
    # config files
    ("config-fifo", lambda c: (os.mkfifo(c.root / "f.toml"), [
        "learn", "--out", str(c.root / "n"), "--config", str(c.root / "f.toml")])[1],
     "not a regular file"),
    ("config-bom", _config(b"\xef\xbb\xbf[run]\nseed = 1\n"), "malformed TOML"),
    ("config-not-utf8", _config(b"[run]\nseed = 1 # \xff\xfe\n"), "not UTF-8"),
    ("config-latin1", _config("[trial]\n# d\xe9but\nscale = 1.0\n".encode("latin-1")),
     "not UTF-8"),
    ("config-preset-list", _config('preset = ["paper"]\n'), "preset"),
    ("config-preset-table", _config("[preset]\nname = 'paper'\n"), "preset"),
    ("config-preset-int", _config("preset = 3\n"), "preset"),
    ("config-preset-unknown", _config("preset = 'fast'\n"), "preset"),
    ("config-deep-arrays", _config(_deep(5000, "[", "]")), "nested too deeply"),
    ("config-deep-tables", _config(_deep(5000, "{a=", "}")), "nested too deeply"),
    ("config-deep-headers", _config("[" + ".".join(["a"] * 3000) + "]\n"),
     "unknown configuration section"),
    ("config-malformed", _config("[run\nseed = 1\n"), "malformed TOML"),
    ("config-unknown-key", _config("[run]\nsed = 1\n"), "run.sed"),
    ("config-section-value", _config("run = 5\n"), "is a section"),
    ("config-wrong-type", _config("[controller]\nepsilon = 'big'\n"), "controller.epsilon"),
    ("config-bool-for-int", _config("[run]\ntrials = true\n"), "run.trials"),
    ("config-is-directory", lambda c: ["learn", "--out", str(c.root / "n"), "--config",
                                       str(c.root)], "is a directory"),
    ("config-missing", lambda c: ["learn", "--out", str(c.root / "n"), "--config",
                                  str(c.root / "nope.toml")], "does not exist"),
    ("config-dev-zero", lambda c: ["learn", "--out", str(c.root / "n"), "--config",
                                   "/dev/zero"], "not a regular file"),
    ("config-huge", _config("# " + "x" * (2 << 20) + "\n"), "larger than"),
    ("config-model-export", _config(b"\xff", cmd="model"), "not UTF-8"),
    # output paths
    ("out-is-file", lambda c: ["learn", "--out", str(c.file("f", "keep")), *TINY],
     "not a directory"),
    ("out-under-file", lambda c: ["learn", "--out", str(c.file("f", "keep") / "a" / "b"),
                                  *TINY], "lies under"),
    ("out-proc", lambda c: ["learn", "--out", "/proc/elegant-mj-run", *TINY], "cannot write"),
    ("out-sys", lambda c: ["learn", "--out", "/sys/elegant-mj-run", *TINY], "cannot write"),
    ("out-dev-full", lambda c: ["learn", "--out", "/dev/full", *TINY], "not a directory"),
    ("out-long-name", lambda c: ["learn", "--out", str(c.root / LONG), *TINY], "longer than"),
    ("out-long-path", lambda c: ["learn", "--out", str(c.root / "/".join(["d" * 200] * 22)),
                                 *TINY], "longer than"),
    ("experiment-out-file", lambda c: ["experiment", "quick-learning", "--out",
                                       str(c.file("f", "keep"))], "not a directory"),
    ("reproduce-out-under-file", lambda c: ["reproduce", "--out", str(c.file("f", "k") / "r")],
     "lies under"),
    ("rollout-out-file", lambda c: ["rollout", "--out", str(c.file("f", "keep"))],
     "not a directory"),
    ("video-is-dir", lambda c: ["rollout", "--video", str(c.root)], "is a directory"),
    ("video-under-file", lambda c: ["rollout", "--video", str(c.file("f", "k") / "v.mp4")],
     "lies under"),
    ("video-deep-under-file", lambda c: ["rollout", "--video",
                                         str(c.file("f", "k") / "a" / "b" / "v.mp4")],
     "lies under"),
    ("video-long-name", lambda c: ["rollout", "--video", str(c.root / (LONG + ".mp4"))],
     "longer than"),
    ("export-is-dir", lambda c: ["model", "export", str(c.root)], "is a directory"),
    ("export-under-file", lambda c: ["model", "export", str(c.file("f", "k") / "m.xml")],
     "lies under"),
    ("export-deep-under-file", lambda c: ["model", "export", str(c.file("f", "k") / "a" / "b"
                                                                  / "m.xml")], "lies under"),
    ("export-proc", lambda c: ["model", "export", "/proc/m.xml"], "cannot write"),
    ("export-dev-full", lambda c: ["model", "export", "/dev/full"], "no space left"),
    ("export-long-name", lambda c: ["model", "export", str(c.root / (LONG + ".xml"))],
     "longer than"),
    ("export-empty", lambda c: ["model", "export", ""], "is empty"),
    ("out-symlink-loop", lambda c: (os.symlink("loop", c.root / "loop"), [
        "learn", "--out", str(c.root / "loop"), *TINY])[1], "not a directory"),
    # run files that are directories
    ("experiment-unit-log-is-dir", _unit_file_dir, "is a directory"),
    ("trials-is-dir", _run_file_is_dir("trials.jsonl", "--resume"), "is a directory"),
    ("weights-is-dir", _run_file_is_dir("weights.npy", "--resume"), "is a directory"),
    ("checkpoint-is-dir", _run_file_is_dir("checkpoint.npz", "--resume"), "is a directory"),
    ("config-toml-is-dir", _run_file_is_dir("config.toml", "--resume"), "is a directory"),
    ("summary-is-dir", _run_file_is_dir("summary.json", "--resume"), "is a directory"),
    ("calibration-is-dir", _run_file_is_dir("calibration.json", "--resume"), "is a directory"),
    ("mcap-log-is-dir", _run_file_is_dir("log.mcap", "--resume", "--mcap"), "is a directory"),
    ("fresh-log-is-dir", lambda c: (_mark(c.root / "n", "learn") / "log.mcap").mkdir() or [
        "learn", "--out", str(c.root / "n"), "--mcap", *TINY], "is a directory"),
    # trials.jsonl
    ("trials-random-bytes", _trials_bytes(b"\x00\x9f\xff" + os.urandom(200) + b"\n"
                                          + os.urandom(50)), "not valid JSON"),
    ("trials-binary-no-newline", _trials_bytes(bytes(b for b in range(256) if b != 10)),
     "not a trial record"),
    ("trials-array-line", lambda c: _trials_lines(c, ["[1, 2]"]), "not a trial record"),
    ("trials-number-line", lambda c: _trials_lines(c, ["5"]), "not a trial record"),
    ("trials-null-line", lambda c: _trials_lines(c, ["null"]), "not a trial record"),
    ("trials-blank-line", lambda c: _trials_lines(c, [json.dumps(_rec(c, 0)), ""]),
     "not valid JSON"),
    ("trials-bad-middle-line", lambda c: _trials_lines(
        c, [json.dumps(_rec(c, 0)), '{"trial": 2, "d0"', json.dumps(_rec(c, 1))]),
     "not valid JSON"),
    ("trials-missing-outcome", _edit_rec(1, lambda r: r.pop("outcome")), "'outcome'"),
    ("trials-missing-error", _edit_rec(0, lambda r: r.pop("error")), "'error'"),
    ("trials-missing-trial", _edit_rec(0, lambda r: r.pop("trial")), "'trial'"),
    ("trials-steps-text", _edit_rec(1, lambda r: r.update(physics_steps="10")),
     "'physics_steps'"),
    ("trials-trial-bool", _edit_rec(0, lambda r: r.update(trial=True)), "'trial'"),
    ("trials-gap", _edit_rec(1, lambda r: r.update(trial=3)), "expected 2"),
    ("trials-out-of-order", lambda c: _trials_lines(c, [json.dumps(_rec(c, 1)),
                                                        json.dumps(_rec(c, 0))]), "expected 1"),
    ("trials-duplicate", lambda c: _trials_lines(c, [json.dumps(_rec(c, 0))] * 2),
     "expected 2"),
    ("trials-no-config", lambda c: (c.run() / "config.toml").unlink() or [
        "learn", "--out", str(c.root / "run"), "--resume", *TINY], "no config.toml"),
    ("trials-deep-nesting", _trials_bytes(b"[" * 100000 + b"\n"), "not valid JSON"),
    ("trials-huge-trial", _edit_rec(0, lambda r: r.update(trial=1e400)), "'trial'"),
    # checkpoint.npz
    ("ckpt-huge-count", _ckpt(weights=np.zeros(40), trials=np.uint64(2**63)), "follows"),
    ("ckpt-truncated", _ckpt_bytes(lambda b: b[: len(b) // 2]), "checkpoint"),
    ("ckpt-random", _ckpt_bytes(lambda b: os.urandom(len(b))), "checkpoint"),
    ("ckpt-empty", _ckpt_bytes(lambda b: b""), "checkpoint"),
    ("ckpt-negative", _ckpt(weights=np.zeros(40), trials=np.int64(-3)), "negative"),
    ("ckpt-float-count", _ckpt(weights=np.zeros(40), trials=np.float64(2.0)), "trial count"),
    ("ckpt-array-count", _ckpt(weights=np.zeros(40), trials=np.array([1, 2])), "trial count"),
    ("ckpt-text-count", _ckpt(weights=np.zeros(40), trials=np.array("2")), "trial count"),
    ("ckpt-no-trials", _ckpt(weights=np.zeros(40)), "no trials"),
    ("ckpt-no-weights", _ckpt(trials=np.int64(2)), "no weights"),
    ("ckpt-weights-shape", _ckpt(weights=np.zeros(7), trials=np.int64(2)), "shape"),
    ("ckpt-weights-nan", _ckpt(weights=np.full(40, np.nan), trials=np.int64(2)), "non-finite"),
    ("ckpt-weights-text", _ckpt(weights=np.array(["a"] * 40), trials=np.int64(2)), "expected"),
    ("ckpt-ahead", _ckpt(weights=np.zeros(40), trials=np.int64(9)), "follows 9"),
    ("ckpt-bare-npy", _ckpt_bytes(lambda b: _npy_bytes(np.zeros(40))), "not an .npz"),
    # --weights and the run's weights.npy
    ("weights-npz", _weights(lambda c: c.npz("w.npz", weights=np.zeros(40))), ".npz archive"),
    ("weights-checkpoint", _weights(lambda c: c.base / "checkpoint.npz"), ".npz archive"),
    ("weights-shape", _weights(lambda c: c.npy("w.npy", np.zeros(39))), "shape"),
    ("weights-2d", _weights(lambda c: c.npy("w.npy", np.zeros((40, 1)))), "shape"),
    ("weights-scalar", _weights(lambda c: c.npy("w.npy", np.float64(1.0))), "shape"),
    ("weights-bool", _weights(lambda c: c.npy("w.npy", np.zeros(40, bool))), "expected floats"),
    ("weights-complex", _weights(lambda c: c.npy("w.npy", np.zeros(40, complex))),
     "expected floats"),
    ("weights-text", _weights(lambda c: c.npy("w.npy", np.array(["x"] * 40))),
     "expected floats"),
    ("weights-inf", _weights(lambda c: c.npy("w.npy", np.full(40, np.inf))), "non-finite"),
    ("weights-truncated", _weights(lambda c: c.file("w.npy", (c.base / "weights.npy")
                                                    .read_bytes()[:100])), "not a valid .npy"),
    ("weights-empty", _weights(lambda c: c.file("w.npy", b"")), "not a valid .npy"),
    ("weights-pickle", _weights(lambda c: c.npy("w.npy", np.array([{}], dtype=object))),
     "not a valid .npy"),
    ("weights-text-file", _weights(lambda c: c.file("w.npy", "0.0\n" * 40)),
     "not a valid .npy"),
    ("weights-huge-header", _weights(_huge_header), "not a valid .npy"),
    ("weights-dev-zero", _weights(lambda c: Path("/dev/zero")), "not a regular file"),
    ("weights-missing", _weights(lambda c: c.root / "none.npy"), "does not exist"),
    ("weights-dir", _weights(lambda c: c.root), "is a directory"),
    ("run-weights-corrupt", lambda c: ((c.run() / "checkpoint.npz").unlink(),
                                       (c.root / "run" / "weights.npy").write_bytes(b"\x93NUMPY"),
                                       ["learn", "--out", str(c.root / "run"), "--resume",
                                        *TINY])[2], "the run's weights file"),
    ("run-weights-symlink-dev", lambda c: (
        (c.run() / "checkpoint.npz").unlink(), (c.root / "run" / "weights.npy").unlink(),
        os.symlink("/dev/zero", c.root / "run" / "weights.npy"),
        ["learn", "--out", str(c.root / "run"), "--resume", *TINY])[3], "not a regular file"),
    ("run-config-preset-list", lambda c: ((c.run() / "config.toml").write_text(
        'preset = ["x"]\n'), ["learn", "--out", str(c.root / "run"), "--resume", *TINY])[1],
     "preset"),
    ("run-config-corrupt", lambda c: ((c.run() / "config.toml").write_text("[run\n"), [
        "learn", "--out", str(c.root / "run"), "--resume", *TINY])[1], "malformed TOML"),
    ("run-config-binary", lambda c: ((c.run() / "config.toml").write_bytes(b"\xff\xfe"), [
        "learn", "--out", str(c.root / "run"), "--resume", *TINY])[1], "not UTF-8"),
    # MCAP logs: `log info` and `log recover`
    ("log-info-shorter-than-magic", lambda c: ["log", "info", str(c.file("s.mcap",
                                                                          b"\x89MC"))], "s.mcap"),
    ("log-info-empty", lambda c: ["log", "info", str(c.file("e.mcap", b""))], "e.mcap"),
    ("log-info-random", lambda c: ["log", "info", str(c.file("r.mcap", os.urandom(4096)))],
     "r.mcap"),
    ("log-info-npy", lambda c: ["log", "info", str(c.base / "weights.npy")], "weights.npy"),
    ("log-info-dir", lambda c: ["log", "info", str(c.root)], "directory"),
    ("log-info-missing", lambda c: ["log", "info", str(c.root / "no.mcap")], "no.mcap"),
    ("log-info-fifo", lambda c: (os.mkfifo(c.root / "f.mcap"), [
        "log", "info", str(c.root / "f.mcap")])[1], "not a regular file"),
    ("log-recover-fifo-input", lambda c: (os.mkfifo(c.root / "f.mcap"), [
        "log", "recover", str(c.root / "f.mcap"), str(c.root / "o.mcap")])[1],
     "not a regular file"),
    ("log-recover-onto-device", lambda c: ["log", "recover", str(c.mcap()), "/dev/full"],
     "not a regular file"),
    ("mcap-log-is-fifo", lambda c: (os.mkfifo(_mark(c.root / "n", "learn") / "log.mcap"), [
        "learn", "--out", str(c.root / "n"), "--mcap", *TINY])[1], "not a regular file"),
    ("log-recover-onto-dir", lambda c: ["log", "recover", str(c.mcap()), str(c.root)],
     "directory"),
    ("log-recover-onto-input", lambda c: ["log", "recover", str(c.mcap()),
                                          str(c.root / "in.mcap")], "differ"),
    ("log-recover-onto-input-dotted", lambda c: ["log", "recover", str(c.mcap()),
                                                 str(c.root / "." / "in.mcap")], "differ"),
    ("log-recover-short-input", lambda c: ["log", "recover", str(c.mcap(keep=5)),
                                           str(c.root / "out.mcap")], "in.mcap"),
    ("log-recover-random-input", lambda c: ["log", "recover", str(c.file(
        "r.mcap", os.urandom(3000))), str(c.root / "out.mcap")], "r.mcap"),
    ("log-recover-under-file", lambda c: ["log", "recover", str(c.mcap()),
                                          str(c.file("f", "k") / "out.mcap")], "out.mcap"),
    ("log-recover-input-dir", lambda c: ["log", "recover", str(c.root),
                                         str(c.root / "out.mcap")], "directory"),
    # resume with other settings: one case per kind of field
    ("resume-model", lambda c: ["learn", "--out", str(c.run()), "--resume", "--set",
                                "model.timestep=0.001", *TINY], "model.timestep"),
    ("resume-controller", lambda c: ["learn", "--out", str(c.run()), "--resume", "--set",
                                     "controller.n_cells=20", *TINY], "controller.n_cells"),
    ("resume-controller-str", lambda c: ["learn", "--out", str(c.run()), "--resume", "--set",
                                         "controller.trace_source=synapse", *TINY],
     "controller.trace_source"),
    ("resume-trial-scale", lambda c: ["learn", "--out", str(c.run()), "--resume", "--scale",
                                      "0.6", *TINY], "trial.scale"),
    ("resume-trial-field", lambda c: ["learn", "--out", str(c.run()), "--resume", "--preset",
                                      "default", "--trials", "3", "--quiet"],
     "trial.timeout_cycles"),
    ("resume-seed", lambda c: ["learn", "--out", str(c.run()), "--resume", "--seed", "5",
                               "--trials", "22", "--quiet"], "run.seed"),
    ("resume-log-rate", lambda c: ["learn", "--out", str(c.run()), "--resume", "--set",
                                   "log.rate_hz=25", *TINY], "log.rate_hz"),
    ("resume-log-mcap", lambda c: ["learn", "--out", str(c.run()), "--resume", "--mcap",
                                   *TINY], "log.mcap"),
    ("resume-preset", lambda c: ["learn", "--out", str(c.run()), "--resume", "--preset",
                                 "paper", *TINY], "preset"),
    ("resume-config-file", lambda c: ["learn", "--out", str(c.run()), "--resume", "--config",
                                      str(c.file("o.toml", "[trial]\nscale = 0.9\n")),
                                      *TINY], "trial.scale"),
    ("resume-shrink", lambda c: ["learn", "--out", str(c.run()), "--resume", "--trials", "1",
                                 "--quiet"], "fewer than the 2 trials"),
    ("resume-two-fields", lambda c: ["learn", "--out", str(c.run()), "--resume", "--seed", "1",
                                     "--scale", "1.0", *TINY], "run.seed"),
    ("experiment-resume-controller", _saved_experiment(
        ["experiment", "quick-learning", "--set", "controller.epsilon=1.0"]),
     "controller.epsilon"),
    ("experiment-resume-preset", _saved_experiment(["experiment", "weights-vs-size",
                                                    "--preset", "paper"]), "preset"),
    ("experiment-resume-shrink", _saved_experiment(["experiment", "quick-learning",
                                                    "--trials", "100"]), "fewer than"),
    ("experiment-resume-log", _saved_experiment(["experiment", "quick-learning", "--mcap"]),
     "log.mcap"),
    ("experiment-into-finished", _saved_experiment(["experiment", "quick-learning", "--fresh"]),
     "already holds 1 run"),
    ("reproduce-into-finished", _saved_experiment(["reproduce", "--fresh"]),
     "already holds 1 run"),
    ("reproduce-resume-model", _saved_experiment(["reproduce", "--set",
                                                  "model.servo_kp=50"]), "model.servo_kp"),
    ("reproduce-resume-saved-differs", _saved_experiment(["reproduce", "--preset", "default"],
                                                         run__seed=3),
     "run.seed"),
    # directories that are not the command's own (tests/test_out_dirs.py: locks, docs/)
    ("compare-out-empty", lambda c: ["compare", "--out", ""], "--out is empty"),
    ("compare-out-users-dir", lambda c: (c.file("config.toml", "[mine]\n"),
                                         c.file("REPORT.md", "# mine\n"),
                                         ["compare", "--out", "."])[2], "not made by"),
    ("learn-out-users-dir", lambda c: ["learn", "--out", str(c.file("d/x.txt", "x").parent),
                                       *TINY], "not made by elegant-mj"),
    ("study-over-another-study", lambda c: ["study", "noise", "--resume", "--out",
                                            str(_mark(c.root / "s", "study gating"))],
     "made by `elegant-mj study gating`"),
    ("study-over-legacy-study", lambda c: (
        c.file("s/config.toml", (_DOCS / "studies/gating/config.toml").read_bytes()),
        c.file("s/results.json", (_DOCS / "studies/gating/results.json").read_bytes()),
        ["study", "noise", "--resume", "--out", str(c.root / "s")])[2],
     "holds the files of `elegant-mj study gating`"),
    ("reproduce-over-a-learn-run", lambda c: ["reproduce", "--resume", "--out", str(c.run())],
     "made by `elegant-mj learn`"),
    ("learn-inside-a-reproduction", lambda c: ["learn", "--out", str(
        _mark(c.root / "r", "reproduce") / "exp1_quick_learning" / "seed-000"), *TINY],
     "lies inside"),
    ("marker-corrupt", lambda c: (c.file("m/" + MARKER, "{not json"),
                                  ["learn", "--out", str(c.root / "m"), *TINY])[1],
     "directory marker"),
    ("reproduce-resume-sizes", lambda c: (
        _saved_experiment(["reproduce", "--full"])(c),
        (c.root / "exp" / "sizes.json").write_text(json.dumps(
            __import__("elegant_mj.experiments.reproduce", fromlist=["QUICK"]).QUICK)),
    )[0], "sizes"),
]


@pytest.mark.parametrize(("setup", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_changes_nothing(setup, needle, base_run, base_log, tmp_path,
                                                   capsys, monkeypatch):
    from elegant_mj.sim.trial import TrialRunner

    def no_simulation(*a, **k):
        raise AssertionError("a trial was simulated before the bad input was refused")

    monkeypatch.setattr(TrialRunner, "run", no_simulation)
    monkeypatch.chdir(tmp_path)
    ctx = Ctx(tmp_path, base_run, base_log)
    argv = setup(ctx)
    for k, v in ctx.env.items():
        monkeypatch.setenv(k, v)
    before = tree(tmp_path)
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    one_error_line(err, needle)
    assert tree(tmp_path) == before


def test_resume_alone_continues_the_saved_run(base_run, tmp_path, capsys):
    # No flags but --trials: the run's own config.toml is the base, so the run goes on as it
    # was started, and config.toml then says how many trials it holds.
    d = tmp_path / "run"
    shutil.copytree(base_run, d)
    assert main(["learn", "--out", str(d), "--resume", "--trials", "3", "--quiet"]) == 0
    lines = (d / "trials.jsonl").read_text().splitlines()
    assert lines[:2] == (base_run / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 3
    assert "trials = 3" in (d / "config.toml").read_text()
    assert "timeout_cycles = 2" in (d / "config.toml").read_text()


def test_corpus_size():
    assert len(CASES) >= 80
    assert len({c[0] for c in CASES}) == len(CASES)


def test_missing_parents_of_outputs_are_made(tmp_path, capsys):
    # Like --out, an export path's missing directories are created, not an error.
    p = tmp_path / "a" / "b" / "m.xml"
    assert main(["model", "export", str(p)]) == 0
    assert p.read_text().startswith("<mujoco")
    assert not list(p.parent.glob("*.tmp"))


# ---- file too large and disk full -------------------------------------------------------------
@contextlib.contextmanager
def file_size_limit(nbytes: int):
    """RLIMIT_FSIZE for this process (Python ignores SIGXFSZ: a write past it fails EFBIG)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def test_file_too_large_on_resume_keeps_every_file(base_run, tmp_path, capsys):
    d = tmp_path / "run"
    shutil.copytree(base_run, d)
    before = tree(tmp_path)
    with file_size_limit(600):  # smaller than config.toml: the first rewrite fails
        code = main(["learn", "--out", str(d), "--resume", "--trials", "4", "--set",
                     "trial.timeout_cycles=2", "--quiet"])
    one_error_line(capsys.readouterr().err, "file too large")
    assert code == 2
    assert tree(tmp_path) == before


def test_file_too_large_on_export_keeps_the_old_file(tmp_path, capsys):
    p = tmp_path / "m.xml"
    p.write_text("old")
    before = tree(tmp_path)
    with file_size_limit(2000):
        code = main(["model", "export", str(p)])
    assert code == 2
    one_error_line(capsys.readouterr().err, "file too large")
    assert tree(tmp_path) == before


@pytest.fixture
def small_fs(tmp_path):
    """A 256 kB tmpfs (root only; skipped elsewhere)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(mnt: Path, leave: int) -> None:
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    with open(mnt / "filler", "wb") as fh:
        with contextlib.suppress(OSError):
            fh.write(b"\0" * max(0, free - leave))


def test_disk_full_mid_run_keeps_finished_trials(base_run, small_fs, capsys):
    d = small_fs / "run"
    shutil.copytree(base_run, d)
    _fill(small_fs, 8192)  # room for the rewrites and a few trials, not for 500
    code = main(["learn", "--out", str(d), "--resume", "--trials", "500", "--set",
                 "trial.timeout_cycles=2", "--quiet"])
    one_error_line(capsys.readouterr().err, "no space left")
    assert code == 2
    # Finished trials stay, in order, and the run resumes once there is room again. The line
    # whose write ran out of room is torn; resume drops it and re-runs its trial.
    text = (d / "trials.jsonl").read_text()
    lines = text[:text.rfind("\n") + 1].splitlines()
    assert lines[:2] == (base_run / "trials.jsonl").read_text().splitlines()
    (small_fs / "filler").unlink()
    assert 2 <= len(lines) < 500
    code = main(["learn", "--out", str(d), "--resume", "--trials", str(len(lines) + 2),
                 "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert (d / "trials.jsonl").read_text().splitlines()[:len(lines)] == lines


def test_read_only_filesystem(small_fs, tmp_path, capsys):
    subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], check=True)
    for argv, needle in ((["learn", "--out", str(small_fs / "r"), *TINY], "Read-only"),
                         (["model", "export", str(small_fs / "m.xml")], "Read-only")):
        assert main(argv) == 2
        one_error_line(capsys.readouterr().err, needle)
    assert os.listdir(small_fs) == []


# ---- real processes: signals and a closed stdout ------------------------------------------------
def _spawn(args: list[str], cwd: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "elegant_mj", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _wait_for_trials(p: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    t = time.monotonic()
    while time.monotonic() - t < timeout:
        if p.exists() and len(p.read_text().splitlines()) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("no trials written")


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_run_exit_code_and_resume(sig, code, base_run, tmp_path):
    d = tmp_path / "run"
    proc = _spawn(["learn", "--out", str(d), "--trials", "10000", "--set",
                   "trial.timeout_cycles=2", "--quiet"], tmp_path)
    _wait_for_trials(d / "trials.jsonl", 3, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    one_error_line(err, "interrupted by " + signal.Signals(sig).name)
    n = len((d / "trials.jsonl").read_text().splitlines())
    summary = json.loads((d / "summary.json").read_text())
    assert summary["trials"] == n >= 3
    # The interrupted run continues to the same trials as an uninterrupted one.
    assert main(["learn", "--out", str(d), "--resume", "--trials", str(n + 1), "--quiet"]) == 0
    assert (d / "trials.jsonl").read_text().splitlines()[:2] == \
        (base_run / "trials.jsonl").read_text().splitlines()


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_signal_during_a_cold_compile(tmp_path):
    # SIGTERM while the loop compiles (the forked child that compiles the controller is
    # alive): numba's LLVM callbacks used to swallow the interrupt with a traceback and leave
    # a half-compiled function ("internal error"); now it waits for the compile.
    if (os.cpu_count() or 1) < 2 or not Path(f"/proc/{os.getpid()}/task").is_dir():
        pytest.skip("the parallel compile needs a second core (and /proc to see it)")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    proc = _spawn(["learn", "--out", str(tmp_path / "r"), "--trials", "10000", "--quiet"],
                  tmp_path, env=env)
    t = time.monotonic()
    while not _children(proc.pid):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t < 60, "the compile never forked its child"
        time.sleep(0.01)
    time.sleep(0.5)  # into the parent's compile, mostly LLVM's code generation
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    one_error_line(err, "interrupted by SIGTERM")


def test_signal_during_startup_and_twice(tmp_path):
    # SIGTERM while the command is still importing/calibrating, then a second one.
    proc = _spawn(["learn", "--out", str(tmp_path / "r"), "--trials", "10000", "--quiet"],
                  tmp_path)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    one_error_line(err, "interrupted by SIGTERM")


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_reported_as_an_import_error_is_the_interrupt(sig, code, capsys):
    # A signal that lands in a C extension's module init (pybind11's: MuJoCo) comes out as
    # "ImportError: initialization failed", the interrupt its cause; a sweep of signals at
    # start-up saw it as "internal error ... ImportError" with exit 2 (tests/test_signals.py).
    from elegant_mj.cli.safety import Interrupted, run_guarded

    def command(_arg: object) -> int:
        try:
            raise Interrupted(sig)
        except Interrupted as exc:
            raise ImportError("initialization failed") from exc

    def cleanup_fails(_arg: object) -> int:  # an error while the interrupt unwinds
        try:
            raise Interrupted(sig)
        finally:
            raise OSError(5, "Input/output error")

    def chain_lost(_arg: object) -> int:  # numba's C init: its own ImportError, no chain
        try:
            os.kill(os.getpid(), sig)  # the command's handler raises Interrupted here
            time.sleep(1)
        except Interrupted:
            pass
        raise ImportError("numba._devicearray failed to import")

    for fn in (command, cleanup_fails, chain_lost):
        assert run_guarded(fn, None) == code
        one_error_line(capsys.readouterr().err, f"interrupted by {signal.Signals(sig).name}")


def test_ctrl_c_to_the_process_group_of_an_experiment(tmp_path):
    # A terminal's Ctrl-C reaches the workers too: still one line from the parent, exit 130.
    proc = _spawn(["experiment", "quick-learning", "--out", str(tmp_path / "e"), "--seeds",
                   "2", "--workers", "2", "--trials", "10000", "--set",
                   "trial.timeout_cycles=2"], tmp_path, start_new_session=True)
    _wait_for_trials(tmp_path / "e" / "seed-000" / "trials.jsonl", 2, proc)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln
             and not ln.startswith("quick-learning")]
    assert "Traceback" not in err, err
    assert lines == [ln for ln in lines if ln.startswith("elegant-mj: error: interrupted")], err
    assert len(lines) == 1, err


def test_broken_pipe_on_stdout(base_run, tmp_path):
    proc = _spawn(["model", "export", "/dev/stdout"], tmp_path)
    proc.stdout.close()  # the reader is gone, as with `| head -0`
    err = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 2, err
    one_error_line(err, "output pipe was closed")


def test_closed_stderr(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "elegant_mj", "learn", "--out", ""],
                          cwd=tmp_path, stderr=subprocess.DEVNULL, stdout=subprocess.PIPE,
                          timeout=60, preexec_fn=lambda: os.close(2))
    assert proc.returncode == 2


def test_log_info_of_a_cut_log_says_incomplete(base_log, tmp_path, capsys):
    # Shorter than a footer (it cannot even seek to one): reported, not an error.
    for keep in (8, 9, 40):
        p = tmp_path / f"cut{keep}.mcap"
        p.write_bytes(base_log.read_bytes()[:keep])
        assert main(["log", "info", str(p)]) == 0
        assert "INCOMPLETE" in capsys.readouterr().out


def test_log_info_into_a_closed_pipe(base_log, tmp_path):
    # `elegant-mj log info X | head -0`: the reader is gone before anything is written.
    proc = _spawn(["log", "info", str(base_log)], tmp_path)
    proc.stdout.close()
    err = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 2, err
    one_error_line(err, "output pipe was closed")


def test_help_into_a_closed_pipe(tmp_path):
    proc = _spawn(["learn", "--help"], tmp_path)
    proc.stdout.close()
    err = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 2, err
    one_error_line(err, "output pipe was closed")

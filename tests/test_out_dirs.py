"""An output directory belongs to the command that made it, and one process writes it at a time
(`elegant_mj.cli.ownership`): two real processes started together on one `--out`, a lock left
by `kill -9`, and the committed docs/ directories, which predate the marker."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from elegant_mj.cli.ownership import MARKER, claim, legacy_maker
from elegant_mj.errors import OutputPathError

ROOT = Path(__file__).resolve().parents[1]
LONG = ["--set", "trial.timeout_cycles=2"]
"""Short trials: each command below runs for many seconds, far longer than the start-up skew
of two processes started together, and is stopped once the loser has been refused."""

COMMANDS = {
    "learn": ["learn", "--trials", "100000", "--quiet", *LONG],
    "experiment": ["experiment", "quick-learning", "--seeds", "2", "--trials", "100000",
                   "--workers", "1", *LONG],
    "reproduce": ["reproduce", "--workers", "1"],
    "study": ["study", "gating", "--workers", "1", "--quiet"],
    "compare": ["compare", "--learners", "bln", "--seeds", "1", "--budget-trials", "100000",
                *LONG],
    "rollout": ["rollout", "--episodes", "100000", *LONG],
    "sweep": ["sweep", "--world", "kinematic", "--workers", "1", "--quiet"],
}


def _spawn(argv: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "elegant_mj", *argv], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln and "it/s" not in ln
            and "run/s" not in ln and not ln.lstrip().startswith(("learn", "reproduce:"))]


@pytest.mark.parametrize("command", list(COMMANDS))
def test_two_processes_on_one_directory(command, tmp_path):
    out = tmp_path / "out"
    argv = [*COMMANDS[command], "--out", str(out)]
    a, b = _spawn(argv, tmp_path), _spawn(argv, tmp_path)
    t0 = time.monotonic()
    while a.poll() is None and b.poll() is None:
        assert time.monotonic() - t0 < 120, "neither process was refused"
        time.sleep(0.02)
    loser, winner = (a, b) if a.poll() is not None else (b, a)
    err = loser.communicate(timeout=60)[1]
    assert winner.poll() is None, "the winner ended before the loser was refused"
    assert loser.returncode == 2, err
    lines = _lines(err)
    assert len(lines) == 1 and "is in use by another elegant-mj command" in lines[0], err
    while not (out / "config.toml").exists():  # the winner has started writing
        assert winner.poll() is None, winner.communicate()
        assert time.monotonic() - t0 < 300
        time.sleep(0.05)
    winner.send_signal(signal.SIGINT)
    # Generous: a SIGINT during a cold numba compile waits for it (files.signals_held), a
    # minute or more on a loaded machine.
    werr = winner.communicate(timeout=600)[1]
    assert winner.returncode == 130, werr
    assert json.loads((out / MARKER).read_text())["made_by"].split()[0] == command
    if command == "learn":
        # One run's lines, numbered once: the refused process wrote none of them.
        recs = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
        assert [r["trial"] for r in recs] == list(range(1, len(recs) + 1))


def test_a_lock_left_by_kill_9_does_not_block_the_next_run(tmp_path):
    out = tmp_path / "out"
    p = _spawn(["learn", "--out", str(out), *COMMANDS["learn"][1:]], tmp_path)
    t0 = time.monotonic()
    while not (out / "trials.jsonl").exists() or not (out / "trials.jsonl").read_text():
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < 120
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    r = subprocess.run([sys.executable, "-m", "elegant_mj", "learn", "--out", str(out),
                        "--resume", "--trials", "3", "--quiet"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    if r.returncode != 0 and "fewer than" in r.stderr:  # more than 3 trials were done
        r = subprocess.run([sys.executable, "-m", "elegant_mj", "learn", "--out",
                            str(out), "--resume", "--quiet"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120)
    assert "in use" not in r.stderr, r.stderr


# ---- ownership, in this process ---------------------------------------------------------------
def test_the_committed_directories_are_adopted_by_the_command_that_made_them(tmp_path):
    # They lack a marker: they are recognised by their layout (config.toml and results.json,
    # whose "study" names the study; a reproduction's has "claims").
    made = {"reproduction": "reproduce", "studies/gating": "study gating",
            "studies/course": "study course", "studies/noise": "study noise"}
    for rel, maker in made.items():
        d = tmp_path / rel
        d.mkdir(parents=True)
        for name in ("config.toml", "results.json", "REPORT.md"):
            shutil.copy(ROOT / "docs" / rel / name, d / name)
        assert legacy_maker(d) == maker
        for other in {*made.values(), "learn", "compare"} - {maker}:
            with pytest.raises(OutputPathError, match=f"holds the files of `elegant-mj {maker}`"):
                with claim(str(d), other):
                    pass
            assert not (d / MARKER).exists()
        with claim(str(d), maker):
            pass
        assert json.loads((d / MARKER).read_text()) == {"made_by": maker}


def test_a_refused_claim_leaves_no_trace(tmp_path):
    (tmp_path / "users").mkdir()
    (tmp_path / "users" / "notes.txt").write_text("mine")
    with pytest.raises(OutputPathError, match="not made by elegant-mj"):
        with claim(str(tmp_path / "users"), "learn"):
            pass
    assert os.listdir(tmp_path / "users") == ["notes.txt"]
    # A command that fails before writing anything takes its new directories away again.
    with pytest.raises(RuntimeError), claim(str(tmp_path / "a" / "b"), "learn"):
        raise RuntimeError
    assert not (tmp_path / "a").exists()

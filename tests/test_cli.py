"""The command line: outputs of `learn`, and one-line errors with exit code 2 for bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from elegant_mj.cli import main


def _run(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "elegant_mj", *args], capture_output=True,
                          text=True, cwd=tmp_path, env=env, timeout=600)


def _one_line_error(capsys, code: int, needle: str) -> None:
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("elegant-mj: error:")
    assert needle in lines[0], lines[0]


@pytest.mark.parametrize(("args", "needle"), [
    (["--scale", "-1"], "trial.scale"),
    (["--scale", "nan"], "trial.scale"),
    (["--trials", "0"], "run.trials"),
    (["--set", "controller.no_such_key=1"], "controller.no_such_key"),
    (["--set", "controller.epsilon=abc"], "controller.epsilon"),
    (["--scale", "abc"], "not a number"),
    (["--set", "model.servo_kp=100000", "--set", "model.timestep=0.01"], "diverged"),
])
def test_bad_arguments(args, needle, tmp_path, capsys):
    code = main(["learn", "--out", str(tmp_path / "run"), "--quiet", *args])
    _one_line_error(capsys, code, needle)
    assert not (tmp_path / "run").exists()


def test_malformed_toml(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\nepsilon = 1\n")
    code = main(["learn", "--out", str(tmp_path / "run"), "--config", str(bad), "--quiet"])
    _one_line_error(capsys, code, "malformed TOML")


def test_unknown_toml_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nepsilonn = 1\n")
    code = main(["learn", "--out", str(tmp_path / "run"), "--config", str(bad), "--quiet"])
    _one_line_error(capsys, code, "controller.epsilonn")


@pytest.mark.parametrize("content", ["shape", "corrupt", "nan"])
def test_bad_weights_file(tmp_path, capsys, content):
    path = tmp_path / "w.npy"
    if content == "shape":
        np.save(path, np.zeros(7))
    elif content == "nan":
        np.save(path, np.full(40, np.nan))
    else:
        path.write_bytes(b"\x93NUMPY garbage")
    code = main(["learn", "--out", str(tmp_path / "run"), "--weights", str(path), "--quiet",
                 "--trials", "1"])
    _one_line_error(capsys, code, "weights file")


def test_learn_writes_outputs(tmp_path):
    out = tmp_path / "run"
    r = _run(["learn", "--scale", "1.2", "--trials", "3", "--seed", "0", "--out", str(out),
              "--quiet"], tmp_path)
    assert r.returncode == 0, r.stderr
    lines = (out / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 3
    rec = json.loads(lines[0])
    assert set(rec) >= {"trial", "d0", "error", "reflexes", "footfalls", "bl", "outcome",
                        "physics_steps"}
    assert rec["trial"] == 1 and 6.0 <= rec["d0"] <= 7.0
    assert rec["outcome"] in ("cleared", "timeout", "failed")
    for ev in rec["reflexes"]:
        assert ev["kind"] in ("pp", "pe") and ev["t"] > 0 and ev["cycle"] >= 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= {"errors_total", "last_error_trial", "trials", "stride_length_m",
                            "physics_steps", "wall_s"}
    assert summary["trials"] == 3
    assert np.load(out / "weights.npy").shape == (40,)
    # The directory re-runs from what it contains.
    again = tmp_path / "again"
    r2 = _run(["learn", "--config", str(out / "config.toml"), "--out", str(again), "--quiet"],
              tmp_path)
    assert r2.returncode == 0, r2.stderr
    assert (again / "trials.jsonl").read_text() == (out / "trials.jsonl").read_text()


def test_resume_continues_identically(tmp_path, cfg, calibration):
    import copy

    from elegant_mj.sim.runner import learn

    c = copy.deepcopy(cfg)
    c.run.trials = 6
    learn(c, tmp_path / "full", calibration=calibration)
    c2 = copy.deepcopy(c)
    c2.run.trials = 3
    learn(c2, tmp_path / "part", calibration=calibration)
    full = (tmp_path / "full" / "trials.jsonl").read_text()
    with open(tmp_path / "part" / "trials.jsonl", "a") as fh:
        fh.write('{"trial": 4, "d0"')  # a torn line from a kill mid-write
    learn(c, tmp_path / "part", resume=True, calibration=calibration)
    assert (tmp_path / "part" / "trials.jsonl").read_text() == full
    # Killed after a trial's line was flushed but before its weights were saved: the line is
    # ahead of the checkpoint, so resume drops it and re-runs that trial.
    c3 = copy.deepcopy(c)
    c3.run.trials = 4
    learn(c3, tmp_path / "ahead", calibration=calibration)
    lines = full.splitlines(keepends=True)
    (tmp_path / "ahead" / "trials.jsonl").write_text("".join(lines[:5]))  # one line too many
    learn(c, tmp_path / "ahead", resume=True, calibration=calibration)
    assert (tmp_path / "ahead" / "trials.jsonl").read_text() == full
    full_w = np.load(tmp_path / "full" / "weights.npy")
    for resumed in ("part", "ahead"):
        assert np.array_equal(np.load(tmp_path / resumed / "weights.npy"), full_w), resumed


def test_model_export_command(tmp_path):
    import mujoco

    r = _run(["model", "export", "--scale", "1.2", str(tmp_path / "s.xml")], tmp_path)
    assert r.returncode == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "s.xml"))
    assert m.geom("obstacle0").size[2] == pytest.approx(0.5 * 1.2 * 0.05)


def _actions(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                for path, a in _actions(sub):
                    yield f"{name} {path}", a
        elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            yield action.dest, action


def test_every_option_has_help_text():
    from elegant_mj.cli.main import build_parser

    seen = list(_actions(build_parser()))
    assert len(seen) > 40
    missing = [path for path, a in seen if not (a.help or "").strip()]
    assert missing == []


@pytest.mark.parametrize(("args", "seed"), [
    (["--set", "run.seed=3"], 3),
    (["--set", "run.seed=3", "--seed", "5"], 5),
    ([], 0),
])
def test_rollout_seed_comes_from_the_configuration_unless_given(tmp_path, args, seed):
    import tomllib

    from elegant_mj.config import Config
    from elegant_mj.sim.trial import d0_for_trial

    out = tmp_path / "ro"
    assert main(["rollout", "--policy", "cpg", "--episodes", "1", "--out", str(out),
                 *args]) == 0
    assert tomllib.loads((out / "config.toml").read_text())["run"]["seed"] == seed
    rec = json.loads((out / "rollouts.jsonl").read_text().splitlines()[0])
    assert rec["d0"] == pytest.approx(d0_for_trial(Config(), seed, 0))


def test_experiment_passes_backend_and_address(tmp_path, monkeypatch):
    from elegant_mj.experiments import registry

    seen = {}
    monkeypatch.setattr(registry, "run_experiment", lambda *a, **kw: seen.update(kw))
    assert main(["experiment", "quick-learning", "--out", str(tmp_path / "e"), "--backend",
                 "dask", "--address", "tcp://127.0.0.1:8786"]) == 0
    b = seen["backend"]
    assert (b.kind, b.address, b.resume) == ("dask", "tcp://127.0.0.1:8786", False)
    assert main(["experiment", "quick-learning", "--out", str(tmp_path / "f")]) == 0
    assert (seen["backend"].kind, seen["backend"].address) == ("process", None)

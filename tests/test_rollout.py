"""`elegant-mj rollout`: JSONL per episode, the three policies, one-line errors, and a real
offscreen video read back from disk."""

from __future__ import annotations

import ctypes.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from elegant_mj import env as E
from elegant_mj.cli import main
from elegant_mj.cli import rollout_loop as R
from elegant_mj.cli import rollout_mcap as RM
from elegant_mj.cli import rollout_video as RV
from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.sim.trial import d0_for_trial

SHORT = ["--set", "trial.timeout_cycles=2"]
"""Two-cycle episodes (1000 steps): every policy times out long before the obstacle."""


def _one_line_error(capsys, code: int, needle: str) -> None:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("elegant-mj: error:") and needle in lines[0], lines[0]


def _records(out: Path) -> list[dict]:
    return [json.loads(ln) for ln in (out / "rollouts.jsonl").read_text().splitlines()]


def test_cpg_rollout_writes_one_line_per_episode(tmp_path, capsys, calibration):
    out = tmp_path / "cpg"
    code = main(["rollout", "--policy", "cpg", "--episodes", "2", "--seed", "3", "--scale",
                 "0.8", "--out", str(out), *SHORT])
    assert code == 0
    recs = _records(out)
    assert [r["episode"] for r in recs] == [0, 1]
    for r in recs:
        assert r["policy"] == "cpg" and r["outcome"] == "timeout" and r["discount"] == 1.0
        assert r["steps"] == 1000 and {"d0", "reflexes", "footfalls", "error",
                                        "sim_time_s"} <= set(r)
        # Each landed step is paid its length: about one calibrated stride per footfall.
        terms = r["reward_terms"]
        assert len(r["footfalls"]) == 2
        assert terms["progress"] == pytest.approx(2 * calibration.stride_m, rel=0.05)
        assert terms["time"] == pytest.approx(-0.02 * 2.0)  # 2 s at 0.02 per second
    assert recs[0]["d0"] == d0_for_trial(Config(), 3, 0)
    assert np.array_equal(np.load(out / "weights.npy"), np.zeros(40))  # cpg never learns
    assert "scale = 0.8" in (out / "config.toml").read_text()
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert summary.startswith("2 episodes (cpg): timeout 2;") and str(out) in summary


def test_elegant_rollout_matches_direct_env_loop(tmp_path, calibration):
    code = main(["rollout", "--policy", "elegant", "--episodes", "2", "--out",
                 str(tmp_path / "el")])
    assert code == 0
    recs = _records(tmp_path / "el")
    env = E.load(calibration=calibration)
    policy = E.elegant_policy(env)
    for rec in recs:
        ts = env.reset()
        ret = 0.0
        while not ts.last():
            ts = env.step(policy.act(ts.observation))
            ret += ts.reward
        assert rec["outcome"] == env.task.outcome and rec["steps"] == env.task.steps
        assert rec["reflexes"] == env.task.episode_reflexes()
        assert rec["return"] == pytest.approx(ret, rel=1e-12)
    assert np.array_equal(np.load(tmp_path / "el" / "weights.npy"), policy.weights)


def test_elegant_rollout_starts_from_weights_file(tmp_path, calibration):
    w = np.linspace(-0.2, 0.2, 40)
    np.save(tmp_path / "w.npy", w)
    assert main(["rollout", "--episodes", "1", "--weights", str(tmp_path / "w.npy"), "--out",
                 str(tmp_path / "a"), *SHORT]) == 0
    env = E.load(overrides=["trial.timeout_cycles=2"], calibration=calibration)
    policy = E.elegant_policy(env, weights=w)
    rec = R.run_episode(env, policy)
    assert _records(tmp_path / "a")[0]["return"] == rec["return"]


def test_random_policy_is_seeded(calibration):
    def returns(seed: int) -> list[float]:
        env = E.load(overrides=["trial.timeout_cycles=1"], calibration=calibration)
        recs = R.rollout(env, R.RandomPolicy(env, seed), 2)
        assert all(r["steps"] == 500 or r["outcome"] != "timeout" for r in recs)
        return [r["return"] for r in recs]

    assert returns(1) == returns(1)
    assert returns(1) != returns(2)


def test_random_actions_stay_in_the_action_spec(calibration):
    env = E.load(calibration=calibration)
    policy = R.RandomPolicy(env, 0)
    spec = env.action_spec()
    for _ in range(100):
        spec.validate(policy.act({}))


@pytest.mark.parametrize(("args", "needle"), [
    (["--episodes", "0"], "--episodes"),
    (["--seed", "-1"], "--seed"),
    (["--scale", "9"], "trial.scale"),
    (["--policy", "random", "--weights", "w.npy"], "--weights applies"),
    (["--weights", "missing.npy"], "does not exist"),
    (["--video", "clip.avi"], ".mp4"),
])
def test_bad_inputs_are_one_line_errors(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    np.save(tmp_path / "w.npy", np.zeros(40))
    _one_line_error(capsys, main(["rollout", "--episodes", "1", *SHORT, *args]), needle)


def test_corrupt_weights_file(tmp_path, capsys):
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"not an npy file")
    code = main(["rollout", "--weights", str(bad), *SHORT])
    _one_line_error(capsys, code, "not a valid .npy")


def test_mcap_logs_each_episode(tmp_path, capsys):
    out = tmp_path / "m"
    code = main(["rollout", "--policy", "cpg", "--episodes", "2", "--mcap", "--out", str(out),
                 *SHORT])
    assert code == 0, capsys.readouterr().err
    from mcap.reader import make_reader

    with open(out / "log.mcap", "rb") as fh:
        trial_msgs = [json.loads(m.data) for _, ch, m in make_reader(fh).iter_messages()
                      if ch.topic == "/trial"]
    ends = [m for m in trial_msgs if m["event"] == "end"]
    assert [m["trial"] for m in ends] == [1, 2]
    assert all(m["outcome"] == "timeout" and m["policy"] == "cpg" for m in ends)


def test_mcap_needs_an_output_directory(capsys):
    _one_line_error(capsys, main(["rollout", "--mcap", *SHORT]), "--mcap needs --out")


def _frames(path: Path) -> list[np.ndarray]:
    import imageio.v2 as imageio

    with imageio.get_reader(str(path)) as reader:
        return [frame for frame in reader.iter_data()]


def test_video_renders_real_frames(tmp_path, calibration):
    """0.3 s of simulation with random Lift: 9 frames at 29.4 fps, read back from the mp4."""
    env = E.load(calibration=calibration)
    video = RV.VideoRecorder(env, tmp_path / "clip.mp4")
    try:
        R.rollout(env, R.RandomPolicy(env, 0), 1, video=video, step_limit=150)
    finally:
        video.close()
    assert video.every == 17 and video.fps == pytest.approx(29.41, abs=0.01)
    frames = _frames(tmp_path / "clip.mp4")
    assert len(frames) == video.frames == 9
    assert frames[0].shape == (*RV.VIDEO_SIZE, 3)
    assert all(f.max() > 100 for f in frames)  # lit geometry, not a black buffer
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 50  # the leg moved


def test_cli_video(tmp_path, capsys):
    clip = tmp_path / "sub" / "cli.mp4"
    code = main(["rollout", "--policy", "random", "--episodes", "1", "--video", str(clip),
                 "--set", "trial.timeout_cycles=1"])
    assert code == 0, capsys.readouterr().err
    assert len(_frames(clip)) == 30  # 500 steps, a frame every 17, plus the first
    assert "video: 30 frames" in capsys.readouterr().out


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="libosmesa6 missing")
def test_video_with_osmesa_in_a_fresh_process(tmp_path):
    code = textwrap.dedent("""
        from elegant_mj import env as E
        from elegant_mj.cli import rollout_loop as RL, rollout_video as RV
        env = E.load()
        video = RV.VideoRecorder(env, {path!r})
        RL.rollout(env, RL.RandomPolicy(env, 0), 1, video=video, step_limit=40)
        video.close()
        env.physics.free()
        print(video.frames)
    """).format(path=str(tmp_path / "os.mp4"))
    # dm_control's EGL backend exported PYOPENGL_PLATFORM=egl into this process's environment;
    # a child that is to use OSMesa must not inherit it.
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, env={**env, "MUJOCO_GL": "osmesa"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "3" and len(_frames(tmp_path / "os.mp4")) == 3


def test_video_recorder_refuses_other_suffixes(calibration):
    env = E.load(calibration=calibration)
    with pytest.raises(ConfigError, match="mp4"):
        RV.VideoRecorder(env, "clip.gif")


def test_frames_for_mcap_match_the_batch_loop(cfg, params, calibration):
    """Rollout frames (what --mcap logs) are the batch loop's frames, field for field."""
    from elegant_mj.sim.trial import TrialRunner

    runner = TrialRunner(cfg, params, log_every=10)
    res = runner.run(d0_for_trial(cfg, 0, 0))
    env = E.load(calibration=calibration)
    policy = E.elegant_policy(env)
    frames = RM.FrameRecorder(env, policy, 10, E.max_steps(cfg))
    rec = R.rollout(env, policy, 1, frames=frames)[0]
    got = frames.result(rec)
    assert got.physics_steps == res.physics_steps and got.reflexes == res.reflexes
    assert np.array_equal(got.frames, res.frames)

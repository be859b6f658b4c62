"""`SteppingVectorEnv`: N in-process legs in one compiled call give exactly what N single
environments give (observations, rewards, ends, final observations and infos, autoreset),
for both tasks; copies continue like the original; SB3 sees it as a VecEnv."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from elegant_mj.config import Config
from elegant_mj.env.bl_env import SteppingBLEnv
from elegant_mj.env.gym_env import SteppingEnv
from elegant_mj.env.vector import SteppingVectorEnv
from elegant_mj.errors import ConfigError
from elegant_mj.sim.calibration import calibrate

SHORT = ["trial.timeout_cycles=2"]


@pytest.fixture(scope="module")
def cal():
    return calibrate(Config())


@pytest.mark.parametrize(("task", "cls", "steps"), [("lift", SteppingEnv, 250),
                                                    ("bl", SteppingBLEnv, 12)])
def test_same_as_single_envs_with_same_step_autoreset(cal, task, cls, steps):
    envs = SteppingVectorEnv(3, task=task, calibration=cal, overrides=SHORT)
    singles = [cls(calibration=cal, overrides=SHORT) for _ in range(3)]
    obs, _ = envs.reset(seed=5)
    assert np.array_equal(obs, np.stack([e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]))
    assert envs.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        obs, rew, term, trunc, info = envs.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(a[i])
            if te or tr:
                ends += 1
                assert info["_final_obs"][i] and np.array_equal(info["final_obs"][i], o)
                assert info["final_info"]["outcome"][i] == inf["outcome"]
                assert info["final_info"]["reflexes"][i] == inf["reflexes"]
                o, _ = env.reset()
            assert np.array_equal(obs[i], o) and rew[i] == r and (term[i], trunc[i]) == (te, tr)
    assert ends >= 3  # autoreset was exercised


def test_pickled_copy_continues_like_the_original(cal):
    envs = SteppingVectorEnv(2, task="bl", calibration=cal, overrides=SHORT)
    envs.reset(seed=1)
    a = np.full((2, 1), 0.4, dtype=np.float32)
    envs.step(a)
    twin = pickle.loads(pickle.dumps(envs))
    for _ in range(3):
        o1, r1, *_ = envs.step(a)
        o2, r2, *_ = twin.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)


def test_sb3_vec_env_adapter(cal):
    from stable_baselines3.common.vec_env import VecNormalize

    from elegant_mj.learners.sb3_vec import SB3SteppingVecEnv

    venv = VecNormalize(SB3SteppingVecEnv(SteppingVectorEnv(2, task="bl", calibration=cal,
                                                            overrides=SHORT)))
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (2, Config().controller.n_cells + 2)
    done_seen = False
    for _ in range(10):
        obs, _rew, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        for d, info in zip(dones, infos, strict=True):
            if d:
                done_seen = True
                assert "terminal_observation" in info and "outcome" in info
    assert done_seen
    venv.close()


def test_bad_arguments(cal):
    with pytest.raises(ConfigError, match="num_envs"):
        SteppingVectorEnv(0, calibration=cal)
    with pytest.raises(ConfigError, match="task"):
        SteppingVectorEnv(2, task="torque", calibration=cal)
    envs = SteppingVectorEnv(2, calibration=cal, overrides=SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 1)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.array([[0.0], [np.nan]]))


def test_hostile_calls_end_in_clear_errors(cal):
    # Found by trying the vector env as a hostile user (issue 23 item 4): a step after close
    # read the legs' freed MuJoCo data through raw addresses (a segmentation fault), a
    # wrong-shaped action was numpy's "cannot reshape", a float seed "not iterable".
    envs = SteppingVectorEnv(2, calibration=cal, overrides=SHORT)
    envs.reset(seed=np.int64(0))
    for bad in (np.zeros(5), np.zeros((2, 2)), [[0.0], "x"], np.array([np.inf, 0.0])):
        with pytest.raises(ValueError, match="actions must be 2 finite numbers"):
            envs.step(bad)
    for seed in (1.5, True, "0"):
        with pytest.raises(TypeError, match="seed"):
            envs.reset(seed=seed)
    obs, *_ = envs.step(np.zeros((2, 1), dtype=np.float32))  # still usable after refusals
    assert envs.observation_space.contains(obs)
    envs.close()
    for call in (lambda: envs.step(np.zeros((2, 1))), lambda: envs.reset(seed=0)):
        with pytest.raises(RuntimeError, match="closed SteppingVectorEnv"):
            call()

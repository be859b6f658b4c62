"""`elegant_mj/SteppingBL-v0`, the task in the BLN's action space: bit-for-bit parity with the
batch runner when fed the BLN's own Delta bl, the checkers, the action bound, copies and
vector envs, decisions per stance."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import elegant_mj
from elegant_mj.config import Config
from elegant_mj.controllers import dbl_bound
from elegant_mj.env.bl_env import SteppingBLEnv
from elegant_mj.env.bl_policy import BLNPolicy
from elegant_mj.errors import ConfigError
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.sensing import MONITOR
from elegant_mj.sim.trial import TrialRunner, d0_for_trial

SHORT = ["trial.timeout_cycles=2"]


@pytest.fixture(scope="module")
def cal():
    return calibrate(Config())


def test_fed_the_bln_s_own_delta_bl_it_is_the_batch_runner_bit_for_bit(cal):
    """Eight learning trials (seed 0, scale 1.2, with touches, so w changes): the BLN policy on
    the env at one physics step per action against `TrialRunner`: reflexes (kind, time,
    cycle), footfalls, outcome, physics steps and the weights after each trial, exactly."""
    cfg = Config()
    runner = TrialRunner(cfg, params_for(cfg, cal), seed=0)
    env = SteppingBLEnv(config=cfg, calibration=cal, decision="step")
    policy = BLNPolicy(env)
    touched = 0
    biggest = 0.0
    for k in range(8):
        d0 = d0_for_trial(cfg, 0, k)
        res = runner.run(d0)
        env.reset(options={"d0": d0, "trial": k})
        policy.start()
        reflex = 0
        while True:
            a = policy.act(env.stm, reflex)
            biggest = max(biggest, abs(float(a[0])))
            _, _, term, trunc, info = env.step(a)
            reflex = policy.reflex_of(info)
            if term or trunc:
                break
        ep = env.episode
        assert (ep.outcome, ep.steps) == (res.outcome, res.physics_steps)
        assert ep.reflexes_list() == res.reflexes and ep.footfalls_list() == res.footfalls
        assert np.array_equal(policy.w, runner.weights)
        touched += len(res.reflexes)
    assert touched > 0 and np.linalg.norm(policy.w) > 0.99  # the rule did learn here
    assert biggest <= env.dbl_max  # the BLN's own output stays inside the action's bound
    # The frozen controller in one compiled call (what CMA-ES and ES search) is the batch
    # runner with learn=False, and its return is the sum of the per-step rewards.
    params = params_for(cfg, cal)
    params.learn = False
    frozen = TrialRunner(cfg, params, weights=policy.w, seed=0)
    for k in (8, 9):
        d0 = d0_for_trial(cfg, 0, k)
        res = frozen.run(d0)
        env.reset(options={"d0": d0, "trial": k})
        ret, rec = env.run_frozen_bln(policy.w)
        assert (rec["outcome"], rec["steps"], rec["reflexes"], rec["footfalls"]) == (
            res.outcome, res.physics_steps, res.reflexes, res.footfalls)
        assert ret == pytest.approx(sum(rec["reward_terms"].values()))


def test_both_checkers_pass_without_warnings(cal):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(elegant_mj.GYM_BL_ENV_ID, overrides=SHORT,
                           calibration=cal).unwrapped)
        sb3_check_env(SteppingBLEnv(overrides=SHORT, calibration=cal), warn=True)


def test_spaces_bound_by_the_bln_s_own_output(cal):
    env = SteppingBLEnv(overrides=SHORT, calibration=cal)
    n = Config().controller.n_cells
    assert env.action_space.shape == (1,) and env.action_space.dtype == np.float32
    assert (env.action_space.low[0], env.action_space.high[0]) == (-1.0, 1.0)
    assert env.observation_space.shape == (n + 2,)
    # The phase and swing gates open at gate_gain, so x_STM and |Delta bl| reach it.
    g = SteppingBLEnv(overrides=[*SHORT, "controller.gate=swing"], calibration=cal)
    assert g.dbl_max == dbl_bound(g.controller.p) == g.controller.params.gate_gain != 1.0
    assert g.observation_space.high[0] == np.float32(g.dbl_max)


def test_one_decision_per_stance(cal):
    """The default CPG (Delta bl = 0) clears in about 6 cycles: one action per stance is
    one per cycle plus the start, and each ends at a touchdown."""
    env = SteppingBLEnv(calibration=cal)
    env.reset(options={"d0": 6.5})
    n, last = 0, None
    while True:
        obs, _, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
        n += 1
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
        assert env.episode.ts[MONITOR.touchdown] > 0  # span ended there
        last = info
    assert info["outcome"] == "cleared" and last is not None
    assert info["cycle"] - 1 <= n <= info["cycle"] + 2


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_continue_exactly_like_the_original(cal, how):
    env = SteppingBLEnv(calibration=cal)
    env.reset(seed=3)
    env.step(np.full(1, 0.5, dtype=np.float32))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    for a in (-0.5, 0.2, 1.0):
        o1, r1, *_ = env.step(np.full(1, a, dtype=np.float32))
        o2, r2, *_ = twin.step(np.full(1, a, dtype=np.float32))
        assert np.array_equal(o1, o2) and r1 == r2


def test_runs_in_gymnasium_s_vector_envs():
    for vec in (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv):
        envs = vec([lambda: gym.make(elegant_mj.GYM_BL_ENV_ID, overrides=SHORT)] * 2)
        try:
            obs, _ = envs.reset(seed=[4, 4])
            assert np.array_equal(obs[0], obs[1])
            for _ in range(4):
                obs, rew, *_ = envs.step(np.full((2, 1), 0.3, dtype=np.float32))
            assert np.array_equal(obs[0], obs[1]) and rew[0] == rew[1]
        finally:
            envs.close()


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"decision": "cycle"}, "decision"),
    ({"control_timestep": 0.01}, "decision='step' only"),
])
def test_bad_options_are_config_errors(cal, kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        SteppingBLEnv(calibration=cal, **kwargs)


def test_bln_policy_needs_one_physics_step_per_action(cal):
    with pytest.raises(ValueError, match="every physics step"):
        BLNPolicy(SteppingBLEnv(calibration=cal))

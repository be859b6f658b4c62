"""The dm_control environment: the dm_env contract, determinism, and the built-in controller
driving it exactly as the batch runner does."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import os
import pickle
import subprocess
import sys
import textwrap
import unittest

import dm_env
import numpy as np
import pytest
from dm_control.rl import control
from dm_env import specs, test_utils

from elegant_mj import env as E
from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.sim.calibration import calibrate
from elegant_mj.sim.runner import learn
from elegant_mj.sim.trial import d0_for_trial


def _short_env(**options) -> control.Environment:
    """Episodes of one CPG cycle (500 steps): a still leg times out quickly."""
    return E.load(overrides=["trial.timeout_cycles=1"], calibration=calibrate(Config()),
                  **options)


class DmEnvContractTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's own conformance tests (specs, FIRST/MID/LAST sequencing, reset after LAST)."""

    def make_object_under_test(self) -> control.Environment:
        return _short_env()

    def make_action_sequence(self):
        # Lift 0 keeps the foot down: the 1-cycle episode times out at step 500, and the
        # sequence runs past it, so that LAST -> FIRST is exercised too.
        for _ in range(520):
            yield np.zeros(1)


def test_specs():
    env = _short_env()
    a = env.action_spec()
    assert isinstance(a, specs.BoundedArray)
    assert a.shape == (1,) and a.dtype == np.float64
    lo, hi = env.physics.model.actuator_ctrlrange[env.physics.muscle_id]
    assert (float(a.minimum[0]), float(a.maximum[0])) == (lo, hi) == (0.0, 20.0)
    obs_spec = env.observation_spec()
    assert tuple(obs_spec) == E.OBSERVATION_KEYS
    ts = env.reset()
    assert tuple(ts.observation) == E.OBSERVATION_KEYS
    for key, spec in obs_spec.items():
        assert isinstance(spec, specs.BoundedArray)
        assert spec.shape == (1,) and spec.dtype == np.float64
        assert np.all(np.isfinite(spec.minimum)) and np.all(np.isfinite(spec.maximum))
        spec.validate(ts.observation[key])
    # The hip-angle sensor's range (+-pi/2: the soft joint limit is no bound), the activation
    # range (tests/test_env_bounds.py: every observation stays inside under any action).
    assert (obs_spec["hip_angle"].minimum[0], obs_spec["hip_angle"].maximum[0]) == \
        pytest.approx((-np.pi / 2, np.pi / 2))
    assert (obs_spec["flex"].minimum[0], obs_spec["flex"].maximum[0]) == (0.0, 20.0)
    assert env.reward_spec().shape == () and env.discount_spec().shape == ()
    assert env.control_timestep() == pytest.approx(Config().model.timestep)


def test_first_step_timeout_is_truncation_and_reset_after_last():
    env = _short_env()
    ts = env.reset()
    assert ts.first() and ts.reward is None and ts.discount is None
    assert ts.observation["foot_down"][0] == 1.0 and ts.observation["reflex"][0] == 0.0
    steps = 0
    while not ts.last():
        ts = env.step(np.zeros(1))
        steps += 1
        assert isinstance(ts.reward, float)
    assert steps == 500
    assert env.task.outcome == "timeout"
    assert ts.discount == 1.0  # truncation, not termination
    ts = env.step(np.zeros(1))  # stepping after LAST starts the next episode
    assert ts.first() and env.task.episode == 1


def test_invalid_actions_are_rejected():
    env = _short_env()
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    for bad in ("x", [[0.0], "x"], {}):  # numpy's own "could not convert" named nothing
        with pytest.raises(ValueError, match="the action is one Lift value"):
            env.step(bad)


def _batch_trials(cfg: Config, cal, trials: int) -> list:
    c = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, trials=trials))
    out = []
    learn(c, calibration=cal, on_trial=lambda i, res, w: out.append((res, w.copy())))
    return out


def _assert_env_matches_batch(cfg: Config, cal, trials: int) -> None:
    batch = _batch_trials(cfg, cal, trials)
    env = E.load(config=cfg, calibration=cal)
    policy = E.elegant_policy(env)
    for k, (res, w) in enumerate(batch):
        ts = env.reset()
        while not ts.last():
            ts = env.step(policy.act(ts.observation))
        task = env.task
        assert task.episode == k and task.d0 == res.d0
        assert task.outcome == res.outcome
        assert task.steps == res.physics_steps
        assert task.episode_footfalls() == res.footfalls
        assert task.episode_reflexes() == res.reflexes
        assert np.array_equal(policy.weights, w), f"weights differ after episode {k}"
        assert ts.discount == (1.0 if res.outcome == "timeout" else 0.0)


def test_elegant_policy_reproduces_the_batch_runner_bit_for_bit(cfg, calibration):
    """Seed 0 at scale 1.2: the first trials hit the obstacle (pp and pe), so learning moves
    the weights, and each episode still matches the compiled batch loop exactly."""
    batch = _batch_trials(cfg, calibration, 4)
    assert sum(len(res.reflexes) for res, _ in batch) > 0
    assert np.any(batch[-1][1] != 0.0)
    _assert_env_matches_batch(cfg, calibration, 4)


def test_elegant_policy_matches_the_batch_runner_with_range_noise(cfg, calibration):
    """Range noise is drawn per (seed, trial): the policy must re-seed it per episode."""
    noisy = dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller,
                                                                    range_noise=0.05),
                                run=dataclasses.replace(cfg.run, seed=3))
    _assert_env_matches_batch(noisy, calibration, 2)


def _observation_digest(seed: int, steps: int) -> str:
    env = _short_env(seed=seed)
    rng = np.random.default_rng(42)
    ts = env.reset()
    h = hashlib.sha256()
    for _ in range(steps):
        ts = env.step(rng.uniform(0.0, 1.5, 1))
        for v in ts.observation.values():
            h.update(v.tobytes())
    return h.hexdigest()


def test_same_seed_and_actions_give_the_same_observations():
    a = _observation_digest(5, 700)  # crosses one episode boundary (LAST, then FIRST)
    assert a == _observation_digest(5, 700)
    assert a != _observation_digest(6, 700)


def test_same_observations_in_a_fresh_process():
    code = textwrap.dedent("""
        import sys
        sys.path.insert(0, {tests!r})
        from test_env import _observation_digest
        print(_observation_digest(5, 700))
    """).format(tests=os.path.dirname(__file__))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == _observation_digest(5, 700)


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"obstacle_scale": 3.0}, "trial.scale"),
    ({"obstacle_scale": "big"}, "obstacle_scale"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"no_such_option": 1}, "no_such_option"),
    ({"preset": "nope"}, "preset"),
    ({"config": Config(), "preset": "paper"}, "either config or preset"),
    ({"config": {"trial": {}}}, "config must be"),
    ({"overrides": "trial.scale=1"}, "overrides"),
    ({"overrides": ["controller.nope=1"]}, "controller.nope"),
    ({"reward": {"progres": 1.0}}, "progres"),
    ({"reward": {"clear": -1.0}}, "reward_clear"),
    ({"reward": [1.0]}, "reward must be a mapping"),
    ({"random": -3}, "random"),
    ({"random": 1.5}, "random"),
    ({"task_kwargs": {"seed": 1}}, "task_kwargs"),
    ({"task_kwargs": {"random": 1}, "random": 2}, "not both"),
    ({"flat_observation": "yes"}, "flat_observation"),
    ({"first_episode": -2}, "first_episode"),
    ({"calibration": "cached"}, "calibration"),
])
def test_bad_options_raise_config_error(kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        E.load(**kwargs)


def test_calibration_of_another_configuration_is_refused(calibration):
    with pytest.raises(ConfigError, match="different configuration"):
        E.load(overrides=["model.servo_kp=50"], calibration=calibration)


def test_options_do_not_change_the_callers_config(calibration):
    cfg = Config()
    env = E.load(obstacle_scale=0.6, seed=4, config=cfg, calibration=calibration,
                 first_episode=3, flat_observation=True)
    assert cfg.trial.scale == 1.2 and cfg.run.seed == 0
    assert env.task.cfg.trial.scale == 0.6 and env.task.seed == 4
    ts = env.reset()
    assert env.task.episode == 3
    assert env.task.d0 == d0_for_trial(env.task.cfg, 4, 3)
    assert list(ts.observation) == [control.FLAT_OBSERVATION_KEY]
    assert ts.observation[control.FLAT_OBSERVATION_KEY].shape == (len(E.OBSERVATION_KEYS),)


def test_policy_is_a_timestep_callable(calibration):
    env = E.load(calibration=calibration)
    policy = E.elegant_policy(env, learn=False)
    ts = env.reset()
    action = policy(ts)
    assert isinstance(ts, dm_env.TimeStep) and action.shape == (1,)
    env.action_spec().validate(action)


def test_task_random_draws_the_starts():
    """dm_control's task_kwargs={"random": seed or RandomState}: Task.random draws d0."""
    cal = calibrate(Config())

    def starts(**kw) -> list[float]:
        env = E.load(overrides=["trial.timeout_cycles=1"], calibration=cal, **kw)
        out = []
        for _ in range(3):
            env.reset()
            out.append(env.task.d0)
        return out

    a = starts(task_kwargs={"random": 5})
    assert a == starts(random=5) == starts(task_kwargs={"random": np.random.RandomState(5)})
    assert a == list(np.random.RandomState(5).uniform(6.0, 7.0, 3))  # U[d0_min, d0_max]
    assert a != starts(task_kwargs={"random": 99})
    env = E.load(task_kwargs={"random": 5}, calibration=cal)
    assert isinstance(env.task.random, np.random.RandomState)
    # Without a random, episode k starts where trial k of the batch runner does.
    assert starts(seed=4) == [d0_for_trial(Config(), 4, k) for k in range(3)]


def _step_digest(env: control.Environment, steps: int) -> str:
    rng = np.random.default_rng(7)
    h = hashlib.sha256()
    for _ in range(steps):
        ts = env.step(rng.uniform(0.0, 1.5, 1))
        for v in ts.observation.values():
            h.update(v.tobytes())
        h.update(np.float64(ts.reward or 0.0).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_continue_exactly_like_the_original(how):
    env = _short_env(random=3)
    env.reset()
    _step_digest(env, 150)  # mid-episode, foot in swing: the copy must carry that state
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.physics is not env.physics
    assert twin.physics.muscle_id == env.physics.muscle_id
    assert _step_digest(twin, 600) == _step_digest(env, 600)  # crosses an episode end

"""Every observation lies inside its spec under any action: dm_env's EnvironmentTestMixin with
4,000 uniform random actions, and Gymnasium's `observation_space.contains` over 10^4 random
steps, at obstacle scales 0.2-1.5, under uniform random, bang-bang and constant actions at
both extremes (the hip's soft joint limit let q pass the old bound)."""

from __future__ import annotations

import unittest

import numpy as np
import pytest
from dm_control.rl import control
from dm_env import test_utils

from elegant_mj import env as E
from elegant_mj.config import Config
from elegant_mj.env.gym_env import SteppingEnv
from elegant_mj.sim.calibration import calibrate

SCALES = (0.2, 0.6, 1.0, 1.5)
SHORT = ["trial.timeout_cycles=1"]
"""One-cycle episodes: resets come often, and a still leg times out."""


def _named(obs: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(E.OBSERVATION_KEYS, obs, strict=True)}


def _cal(scale: float):
    cfg = Config()
    cfg.trial.scale = scale
    return calibrate(cfg)


def _dm_env(scale: float) -> control.Environment:
    return E.load(obstacle_scale=scale, overrides=SHORT, calibration=_cal(scale), random=0)


def _policies(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator) -> dict:
    """step index -> action: uniform over the box, bang-bang at two periods, and each
    extreme held (the hip driven into its limit at full speed, or the foot pressed down)."""
    return {
        "uniform": lambda t: rng.uniform(lo, hi),
        "bang-bang 1": lambda t: hi if t % 2 else lo,
        "bang-bang 25": lambda t: hi if (t // 25) % 2 else lo,
        "high": lambda t: hi,
        "low": lambda t: lo,
    }


class DmEnvRandomActionsTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's conformance tests, whose `test_longer_action_sequence` checks every
    observation against its spec, with 4,000 uniform random actions over the action spec at
    the largest obstacles (the old hip_angle bound failed it at 1.4129 > 1.4)."""

    def make_object_under_test(self) -> control.Environment:
        return _dm_env(1.5)

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(4000):
            yield rng.uniform(spec.minimum, spec.maximum)


@pytest.mark.parametrize("scale", SCALES)
def test_dm_control_observations_stay_in_their_specs(scale):
    env = _dm_env(scale)
    specs = env.observation_spec()
    a = env.action_spec()
    for name, act in _policies(a.minimum, a.maximum, np.random.default_rng(1)).items():
        ts = env.reset()
        for t in range(300):
            ts = env.reset() if ts.last() else env.step(act(t))
            for key, spec in specs.items():
                v = ts.observation[key]
                assert np.all(v >= spec.minimum) and np.all(v <= spec.maximum), \
                    (scale, name, t, key, float(v[0]), spec.minimum, spec.maximum)


@pytest.mark.parametrize("scale", SCALES)
def test_gymnasium_observations_stay_in_the_box(scale):
    env = SteppingEnv(obstacle_scale=scale, overrides=SHORT, calibration=_cal(scale))
    box = env.observation_space
    rng = np.random.default_rng(2)
    lo, hi = env.action_space.low, env.action_space.high
    # 10^4 uniform random steps over the four scales, then every other policy at each.
    steps = {"uniform": 2500, "bang-bang 1": 400, "bang-bang 25": 400, "high": 400,
             "low": 200}
    for name, act in _policies(lo, hi, rng).items():
        obs, _ = env.reset(seed=int(scale * 10))
        for t in range(steps[name]):
            assert box.contains(obs), (scale, name, t, _named(obs))
            obs, _r, term, trunc, _ = env.step(np.asarray(act(t), dtype=np.float32))
            if term or trunc:
                assert box.contains(obs), (scale, name, t, _named(obs))
                obs, _ = env.reset()
    env.close()

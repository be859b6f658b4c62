"""The built-in controller (CPG + BLN, `controllers.ElegantStepper`) as a policy for `load()`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import dm_env
import numpy as np
from dm_control.rl import control

from elegant_mj.config import Config
from elegant_mj.controllers import ElegantStepper, StepperParams
from elegant_mj.env.dm_task import ElegantSteppingTask
from elegant_mj.sim.calibration import params_for


class StepperPolicy:
    """`ElegantStepper` driving an environment from `load()`.

    `act(observation)` resets the controller when the environment has started a new episode
    (and draws that episode's range noise from (seed, episode)), so the plain loop
    `ts = env.reset(); while not ts.last(): ts = env.step(policy.act(ts.observation))`
    runs trial after trial exactly as the batch runner does. Weights carry over.
    """

    def __init__(self, env: control.Environment, stepper: ElegantStepper) -> None:
        self.task: ElegantSteppingTask = env.task
        self.stepper = stepper
        # None: the first act() always starts a trial, whenever the policy was built.
        self._episode: int | None = None

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        if self.task.episode != self._episode:
            self._episode = self.task.episode
            self.stepper.trials_started = max(0, self._episode)
            self.stepper.reset()
        return self.stepper.act(observation)

    def __call__(self, timestep: dm_env.TimeStep) -> np.ndarray:
        return self.act(timestep.observation)

    @property
    def weights(self) -> np.ndarray:
        return self.stepper.w

    @property
    def params(self) -> StepperParams:
        return self.stepper.params


def max_steps(cfg: Config) -> int:
    """Physics steps of a timed-out trial, plus the batch runner's margin."""
    return round(cfg.trial.timeout_cycles * cfg.controller.period / cfg.model.timestep) + 2


def elegant_policy(env: control.Environment, weights: np.ndarray | None = None,
                   learn: bool = True, seed: int | None = None) -> StepperPolicy:
    """The CPG + BLN controller for `env`, with the batch runner's parameters
    (`params_for(cfg, calibration)`) and seed. `learn=False` freezes the weights; with no
    weights and `learn=False` it is the plain CPG gait."""
    task: ElegantSteppingTask = env.task
    params = params_for(task.cfg, task.calibration)
    params.learn = bool(learn)
    stepper = ElegantStepper(params, weights=weights, seed=task.seed if seed is None else seed,
                             max_steps=max_steps(task.cfg))
    return StepperPolicy(env, stepper)

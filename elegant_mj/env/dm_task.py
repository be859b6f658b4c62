"""The leg on its treadmill as a dm_control task (suite style: `base.Task` with `random`).

One episode is one trial of MODEL.md §4: the foot starts down, d0 S before the obstacle, and
the episode ends at the first touchdown beyond the obstacle's far face (cleared), after
`trial.stall_cycles` of continuous obstacle contact (failed), after `env.fall_cycles` of
continuous swing (fell), or after `trial.timeout_cycles` cycles (timeout). Cleared, failed and
fell are terminations (discount 0); a timeout is a truncation (discount 1).

Start distances: with a `random` (an int or a `RandomState`, dm_control's
`task_kwargs={'random': ...}` convention) `Task.random` draws d0 ~ U[d0_min, d0_max]; without
one, episode k starts at `trial.d0_for_trial(cfg, seed, k)`, the batch runner's start, so a
rollout of the built-in controller reproduces a learning run.

The task calls the very functions the batch runner's compiled loop calls
(`sensing.belt_command` before the step, `sensing.monitor_step` after it), in the same order,
so reflexes, footfalls and outcomes are the same numbers. The action, observations and reward
are documented in docs/ENV.md.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

import numpy as np
from dm_control.suite import base
from dm_env import specs

from elegant_mj.config import Config
from elegant_mj.controllers._jit import njit
from elegant_mj.env.episode import Episode
from elegant_mj.env.physics import (
    HIP_ANGLE_RANGE,
    HIP_VELOCITY_RANGE,
    OBSERVATION_KEYS,
    OBSTACLE_FORCE_RANGE,
    ElegantPhysics,
)
from elegant_mj.sim import sensing as S
from elegant_mj.sim.calibration import Calibration
from elegant_mj.sim.trial import d0_for_trial


class ElegantSteppingTask(base.Task):
    """One trial per episode; the bookkeeping is `episode.episode_update`, which runs the batch
    loop's `sensing.monitor_step` and adds the reward of docs/ENV.md."""

    def __init__(self, cfg: Config, calibration: Calibration, seed: int = 0,
                 first_episode: int = 0, random: Any = None) -> None:
        # random=None keeps the batch runner's start sequence; base.Task would seed from
        # entropy, so the draw of d0 from Task.random is only used when a random was given.
        self.draw_starts = random is not None
        super().__init__(random=random)
        self.cfg = cfg
        self.calibration = calibration
        self.seed = int(seed)
        self.first_episode = int(first_episode)
        self.episode = self.first_episode - 1
        """Index of the current episode; first_episode - 1 before any reset."""
        self.state: Episode | None = None
        self._monitor_pending = True

    # ---- dm_control Task interface -----------------------------------------------------------
    def initialize_episode(self, physics: ElegantPhysics) -> None:
        """Place the foot d0 S before the obstacle. Called inside `reset_context`, which resets
        the data before and runs `forward` after: the batch runner's `reset_trial` sequence."""
        self.episode += 1
        physics.bind_views()
        if self.state is None or self.state.physics is not physics:
            self.state = Episode(self.cfg, physics)
        t = self.cfg.trial
        if self.draw_starts:
            d0 = float(self.random.uniform(t.d0_min, t.d0_max))
        else:
            d0 = d0_for_trial(self.cfg, self.seed, self.episode)
        self.state.d0 = d0
        physics.place_obstacle(d0)
        # The sensors are only valid after reset_context's forward pass, which runs after this
        # method returns; the monitor starts on the first look at them.
        self._monitor_pending = True

    def before_step(self, action: Any, physics: ElegantPhysics) -> None:
        self._start_monitor(physics)
        physics.set_lift(lift_from(action))
        physics.gate_belt(self.state.ts[S.MONITOR.down])

    def after_step(self, physics: ElegantPhysics) -> None:
        self.state.update()

    def action_spec(self, physics: ElegantPhysics) -> specs.BoundedArray:
        lo, hi = physics.lift_range()
        return specs.BoundedArray((1,), np.float64, np.full(1, lo), np.full(1, hi), name="lift")

    def observation_spec(self, physics: ElegantPhysics) -> OrderedDict[str, specs.Array]:
        low, high = physics.observation_bounds()
        return OrderedDict(
            (key, specs.BoundedArray((1,), np.float64, low[i:i + 1], high[i:i + 1], name=key))
            for i, key in enumerate(OBSERVATION_KEYS))

    def get_observation(self, physics: ElegantPhysics) -> OrderedDict[str, np.ndarray]:
        self._start_monitor(physics)
        out = np.empty((len(OBSERVATION_KEYS), 1))
        observe(physics.sd, physics.act, physics.idx, self.state.ts, out)
        # Rows of one fresh array: each value is its own (1,) array, allocated once per step.
        return OrderedDict(zip(OBSERVATION_KEYS, out, strict=True))

    def get_reward(self, physics: ElegantPhysics) -> float:
        return self.state.reward()

    def get_termination(self, physics: ElegantPhysics) -> float | None:
        if self.state.running:
            return None
        return 1.0 if self.state.truncated else 0.0

    # ---- results -------------------------------------------------------------------------------
    @property
    def d0(self) -> float:
        return self.state.d0 if self.state is not None else math.nan

    @property
    def ts(self) -> np.ndarray:
        return self.state.ts

    @property
    def outcome(self) -> str:
        return self.state.outcome

    @property
    def steps(self) -> int:
        return self.state.steps

    @property
    def episode_return(self) -> float:
        return self.state.episode_return

    def episode_footfalls(self) -> list[float]:
        """Touchdowns so far, signed distance from the foot to the near face, S."""
        return self.state.footfalls_list()

    def episode_reflexes(self) -> list[dict[str, Any]]:
        """Reflex events so far, in the format of `trials.jsonl`."""
        return self.state.reflexes_list()

    def episode_record(self) -> dict[str, Any]:
        """The current episode's summary: start, outcome, return, steps, reflexes, footfalls."""
        return self.state.record(self.episode)

    def _start_monitor(self, physics: ElegantPhysics) -> None:
        if self._monitor_pending:
            self.state.start(self.state.d0)
            self._monitor_pending = False


@njit
def observe(sd: np.ndarray, act: np.ndarray, idx: np.ndarray, ts: np.ndarray,
            out: np.ndarray) -> None:
    """Fill `out` (rows in OBSERVATION_KEYS order) from sensordata and what the monitor sensed
    this step (stance, contact force, reflex). Hip angle, velocity and force saturate at their
    sensor ranges (physics.SENSOR_RANGES)."""
    out[0, 0] = sd[idx[S.SENSOR.range]]
    out[1, 0] = sd[idx[S.SENSOR.foot_z]]
    out[2, 0] = min(max(sd[idx[S.SENSOR.q]], -HIP_ANGLE_RANGE), HIP_ANGLE_RANGE)
    out[3, 0] = min(max(sd[idx[S.SENSOR.qdot]], -HIP_VELOCITY_RANGE), HIP_VELOCITY_RANGE)
    out[4, 0] = act[0]
    out[5, 0] = ts[S.MONITOR.down]
    out[6, 0] = min(ts[S.MONITOR.obs_force], OBSTACLE_FORCE_RANGE)
    out[7, 0] = ts[S.MONITOR.reflex]


def lift_from(action: Any) -> float:
    """The one Lift value of an action, checked."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"the action is one Lift value (shape (1,)), got {action!r:.80}") from None
    if a.size != 1:
        raise ValueError(f"the action is one Lift value (shape (1,)), got shape {a.shape}")
    lift = float(a.reshape(-1)[0])
    if not math.isfinite(lift):
        raise ValueError(f"the action must be finite, got {lift}")
    return lift

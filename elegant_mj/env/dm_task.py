"""The leg on its treadmill as a dm_control reinforcement-learning environment.

`load()` returns a real `dm_control.rl.control.Environment` (``legacy_step=False``, one physics
step per control step, no time limit: the task ends its episodes). One episode is one trial of
MODEL.md §4: the foot starts down, d0 ~ U[d0_min, d0_max] S before the obstacle, and the
episode ends at the first touchdown beyond the obstacle's far face (cleared), after
`trial.stall_cycles` of continuous obstacle contact (failed), or after `trial.timeout_cycles`
cycles (timeout). Cleared and failed are terminations (discount 0); a timeout is a truncation
(discount 1). The start distance of episode k is `trial.d0_for_trial(cfg, seed, k)`, so a
rollout draws the same starts as the batch runner.

The task calls the very functions the batch runner's compiled loop calls
(`sensing.belt_command` before the step, `sensing.monitor_step` after it), in the same order,
so reflexes, footfalls and outcomes are the same numbers. The environment knows nothing of the
CPG or the BLN: `elegant_policy(env)` wraps `controllers.ElegantStepper` as a policy.

Action (`BoundedArray`, shape (1,), float64):

| index | name | unit | range | MJCF |
|---|---|---|---|---|
| 0 | lift | rad | [0, 20] (the actuator's ctrlrange; MuJoCo clamps) | actuator `muscle` ctrl |

Lift is the input of the muscle's first-order activation dynamics (eq. 1, tau_flex); the
activation Flex is the hip servo's set-point plus `model.stance_preload` (0.1 rad). Lift below
the preload keeps the foot down; the calibrated gait uses 0.69-1.05; above about 1.4 the hip
only presses against its 1.3 rad limit.

Observations (an `OrderedDict` of float64 arrays of shape (1,), read after the step; the
sensor values are those MuJoCo computed during the step, i.e. at its start):

| key | unit | meaning | MJCF source |
|---|---|---|---|
| range | m | eye to obstacle near face; -1 = nothing in sight | rangefinder `range` (site `eye`) |
| foot_height | m | foot point above the belt | framepos `foot_pos`, z (site `foot`) |
| hip_angle | rad | hip flexion q; 0 = leg straight | jointpos `hip_q` |
| hip_velocity | rad/s | dq/dt | jointvel `hip_qdot` |
| flex | rad | muscle activation Flex, after the step | actuator `muscle`, act |
| foot_down | 0/1 | stance: on the belt or an obstacle top | contact `foot_belt`, `foot_obstacle0` |
| obstacle_force | N | normal force, foot + shank on obstacle | contact `{foot,shank}_obstacle0` |
| reflex | 0/1/2 | this step's event: 0 none, 1 pp, 2 pe | contact onset + sign of dFlex/dt |

Reward per step (`RewardWeights`, all weights >= 0):

    r = progress * (belt travel toward the leg this step, m)
        - reflex * (1 if a reflex fired this step)
        - contact * (obstacle_force, N) * dt
        + clear * (1 on the step that clears the obstacle)
        - fail * (1 on the step the trial fails)

Travel is only possible in swing (the belt stops in stance), so the return rewards walking on;
hitting the obstacle costs per event and per newton-second; clearing pays a bonus worth about
twice the travel of a whole trial (about 0.45 m).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import dm_env
import numpy as np
from dm_control.rl import control
from dm_env import specs

from elegant_mj.config import Config, apply_overrides, physics_key, resolve, validate
from elegant_mj.controllers import REFLEX_NAMES, ElegantStepper, StepperParams
from elegant_mj.controllers._jit import njit
from elegant_mj.errors import ConfigError
from elegant_mj.sim import sensing as S
from elegant_mj.sim.calibration import Calibration, calibrate, params_for
from elegant_mj.sim.model import Obstacle
from elegant_mj.sim.physics import LegPhysics
from elegant_mj.sim.trial import d0_for_trial

OBSERVATION_KEYS = ("range", "foot_height", "hip_angle", "hip_velocity", "flex", "foot_down",
                    "obstacle_force", "reflex")
LOAD_OPTIONS = ("config", "preset", "overrides", "calibration", "reward", "flat_observation",
                "first_episode")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms; see the module docstring."""

    progress: float = 1.0
    """Per metre of belt travel toward the leg."""
    reflex: float = 0.05
    """Per reflex event (pp or pe)."""
    contact: float = 0.1
    """Per newton-second of obstacle contact."""
    clear: float = 1.0
    """Once, on clearing the obstacle."""
    fail: float = 1.0
    """Once, when the trial fails (the leg stalled against the obstacle)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or v < 0:
                raise ConfigError(f"reward weight {f.name} must be a finite number >= 0, "
                                  f"got {v!r}")


class ElegantPhysics(LegPhysics):
    """`LegPhysics` with the few helpers the task needs to act.

    The per-step helpers work on cached views of MjData's arrays: dm_control's wrapper builds
    a new view on every attribute access, which would cost more than the task's own work.
    """

    def configure(self, cfg: Config, obstacles: list[Obstacle], stride_m: float) -> None:
        super().configure(cfg, obstacles, stride_m)
        self.bind_views()

    def bind_views(self) -> None:
        """(Re)bind the cached views; the task calls this at every reset."""
        d = self.data
        self.sd = d.sensordata
        self.ctrl = d.ctrl
        self.act = d.act
        self.act_dot = d.act_dot

    def lift_range(self) -> tuple[float, float]:
        """The muscle's ctrlrange: the bounds of the action."""
        lo, hi = self.model.actuator_ctrlrange[self.muscle_id]
        return float(lo), float(hi)

    def set_lift(self, lift: float) -> None:
        """Muscle command (ctrl of actuator `muscle`); MuJoCo clamps it to the ctrlrange."""
        self.ctrl[self.muscle_id] = lift

    def gate_belt(self, down: float) -> None:
        """Belt speed command from the monitor's stance flag: toward the leg in swing, 0 in
        stance (`sensing.belt_command`)."""
        self.ctrl[self.belt_id] = S.belt_command(down, self.tp)

    def obstacle_force(self) -> float:
        """Total normal force of foot and shank on the obstacles, N."""
        return self.obstacle_contact()[1]


class ElegantSteppingTask(control.Task):
    """One trial per episode; the bookkeeping is `sensing.monitor_step`, as in the batch loop."""

    def __init__(self, cfg: Config, calibration: Calibration, seed: int = 0,
                 reward: RewardWeights | None = None, first_episode: int = 0) -> None:
        self.cfg = cfg
        self.calibration = calibration
        self.seed = int(seed)
        self.reward_weights = reward or RewardWeights()
        self.first_episode = int(first_episode)
        self.episode = self.first_episode - 1
        """Index of the current episode (its d0 index); first_episode - 1 before any reset."""
        self.d0 = math.nan
        self.ts = np.zeros(S.N_TS)
        self.footfalls = np.zeros(S.MAX_FOOTFALLS)
        self.reflexes = np.zeros((S.MAX_REFLEXES, 3))
        self.episode_return = 0.0
        self._reward = 0.0
        self._monitor_pending = True

    # ---- dm_control Task interface -----------------------------------------------------------
    def initialize_episode(self, physics: ElegantPhysics) -> None:
        """Place the foot d0 S before the obstacle. Called inside `reset_context`, which resets
        the data before and runs `forward` after: the batch runner's `reset_trial` sequence."""
        self.episode += 1
        physics.bind_views()
        self.d0 = d0_for_trial(self.cfg, self.seed, self.episode)
        physics.place_obstacle(self.d0)
        self.episode_return = 0.0
        self._reward = 0.0
        # The sensors are only valid after reset_context's forward pass, which runs after this
        # method returns; the monitor starts on the first look at them.
        self._monitor_pending = True

    def before_step(self, action: Any, physics: ElegantPhysics) -> None:
        self._start_monitor(physics)
        physics.set_lift(_lift_from(action))
        physics.gate_belt(self.ts[S.TS_DOWN])

    def after_step(self, physics: ElegantPhysics) -> None:
        before = self.ts[S.TS_DIST]
        reflex = S.monitor_step(physics.sd, physics.act_dot, physics.idx, physics.tp, self.ts,
                                self.footfalls, self.reflexes)
        w = self.reward_weights
        travel_m = (before - self.ts[S.TS_DIST]) * physics.stride_m
        r = w.progress * travel_m - w.contact * self.ts[S.TS_OBS_FORCE] * physics.tp[S.TP_DT]
        if reflex:
            r -= w.reflex
        outcome = self.ts[S.TS_OUTCOME]
        if outcome == S.OUTCOME_CLEARED:
            r += w.clear
        elif outcome == S.OUTCOME_FAILED:
            r -= w.fail
        self._reward = float(r)
        self.episode_return += self._reward

    def action_spec(self, physics: ElegantPhysics) -> specs.BoundedArray:
        lo, hi = physics.lift_range()
        return specs.BoundedArray((1,), np.float64, np.full(1, lo), np.full(1, hi), name="lift")

    def observation_spec(self, physics: ElegantPhysics) -> OrderedDict[str, specs.Array]:
        spec: OrderedDict[str, specs.Array] = OrderedDict()
        for key in OBSERVATION_KEYS:
            if key == "foot_down":
                spec[key] = specs.BoundedArray((1,), np.float64, 0.0, 1.0, name=key)
            elif key == "reflex":
                spec[key] = specs.BoundedArray((1,), np.float64, 0.0, 2.0, name=key)
            else:
                spec[key] = specs.Array((1,), np.float64, name=key)
        return spec

    def get_observation(self, physics: ElegantPhysics) -> OrderedDict[str, np.ndarray]:
        self._start_monitor(physics)
        out = np.empty((len(OBSERVATION_KEYS), 1))
        _observe(physics.sd, physics.act, physics.idx, self.ts, out)
        # Rows of one fresh array: each value is its own (1,) array, allocated once per step.
        return OrderedDict(zip(OBSERVATION_KEYS, out, strict=True))

    def get_reward(self, physics: ElegantPhysics) -> float:
        return self._reward

    def get_termination(self, physics: ElegantPhysics) -> float | None:
        outcome = self.ts[S.TS_OUTCOME]
        if outcome == S.OUTCOME_RUNNING:
            return None
        # A timeout says nothing about the value of the state it stopped in: truncation.
        return 1.0 if outcome == S.OUTCOME_TIMEOUT else 0.0

    # ---- results -------------------------------------------------------------------------------
    @property
    def outcome(self) -> str:
        return S.OUTCOME_NAMES[int(self.ts[S.TS_OUTCOME])]

    @property
    def steps(self) -> int:
        return int(self.ts[S.TS_STEP])

    def episode_footfalls(self) -> list[float]:
        """Touchdowns so far, signed distance from the foot to the near face, S."""
        n = min(int(self.ts[S.TS_N_FOOTFALLS]), S.MAX_FOOTFALLS)
        return [float(x) for x in self.footfalls[:n]]

    def episode_reflexes(self) -> list[dict[str, Any]]:
        """Reflex events so far, in the format of `trials.jsonl`."""
        n = min(int(self.ts[S.TS_N_REFLEX]), S.MAX_REFLEXES)
        return [{"kind": REFLEX_NAMES[int(r[0])], "t": round(float(r[1]), 6),
                 "cycle": int(r[2])} for r in self.reflexes[:n]]

    def episode_record(self) -> dict[str, Any]:
        """The current episode's summary: start, outcome, return, steps, reflexes, footfalls."""
        reflexes = self.episode_reflexes()
        return {"episode": self.episode, "d0": self.d0, "outcome": self.outcome,
                "return": self.episode_return, "steps": self.steps,
                "sim_time_s": round(float(self.ts[S.TS_T]), 6), "error": bool(reflexes),
                "reflexes": reflexes, "footfalls": self.episode_footfalls()}

    def _start_monitor(self, physics: ElegantPhysics) -> None:
        if self._monitor_pending:
            S.monitor_reset(self.ts, physics.sd, physics.idx, physics.tp)
            self._monitor_pending = False


@njit
def _observe(sd: np.ndarray, act: np.ndarray, idx: np.ndarray, ts: np.ndarray,
             out: np.ndarray) -> None:
    """Fill `out` (rows in OBSERVATION_KEYS order) from sensordata and what the monitor sensed
    this step (stance, contact force, reflex)."""
    out[0, 0] = sd[idx[S.I_RANGE]]
    out[1, 0] = sd[idx[S.I_FOOT_Z]]
    out[2, 0] = sd[idx[S.I_Q]]
    out[3, 0] = sd[idx[S.I_QDOT]]
    out[4, 0] = act[0]
    out[5, 0] = ts[S.TS_DOWN]
    out[6, 0] = ts[S.TS_OBS_FORCE]
    out[7, 0] = ts[S.TS_REFLEX]


def _lift_from(action: Any) -> float:
    a = np.asarray(action, dtype=np.float64)
    if a.size != 1:
        raise ValueError(f"the action is one Lift value (shape (1,)), got shape {a.shape}")
    lift = float(a.reshape(-1)[0])
    if not math.isfinite(lift):
        raise ValueError(f"the action must be finite, got {lift}")
    return lift


# ---- construction ----------------------------------------------------------------------------
def _resolve_config(obstacle_scale: float | None, seed: int | None,
                    options: Mapping[str, Any]) -> Config:
    cfg = options.get("config")
    preset = options.get("preset")
    overrides = options.get("overrides") or []
    if cfg is not None and preset is not None:
        raise ConfigError("give either config or preset, not both")
    if cfg is not None and not isinstance(cfg, Config):
        raise ConfigError(f"config must be an elegant_mj.config.Config, got {type(cfg).__name__}")
    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise ConfigError("overrides must be a list of 'key=value' strings")
    if cfg is None:
        cfg = resolve(preset or "default", None, list(overrides))
    else:
        cfg = copy.deepcopy(cfg)  # the caller's object is never changed
        apply_overrides(cfg, list(overrides))
    if obstacle_scale is not None:
        if isinstance(obstacle_scale, bool) or not isinstance(obstacle_scale, int | float):
            raise ConfigError(f"obstacle_scale must be a number, got {obstacle_scale!r}")
        cfg.trial.scale = float(obstacle_scale)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
        cfg.run.seed = int(seed)
    return validate(cfg)


def _reward_from(value: Any) -> RewardWeights:
    if value is None:
        return RewardWeights()
    if isinstance(value, RewardWeights):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in dataclasses.fields(RewardWeights)}
        bad = sorted(set(value) - known)
        if bad:
            raise ConfigError(f"unknown reward weight(s) {', '.join(bad)} "
                              f"(known: {', '.join(sorted(known))})")
        return RewardWeights(**value)
    raise ConfigError(f"reward must be a RewardWeights or a mapping, got {type(value).__name__}")


def load(obstacle_scale: float | None = None, seed: int | None = None,
         **options: Any) -> control.Environment:
    """The elegant-stepping environment.

    Args:
      obstacle_scale: obstacle scale in [0.2, 1.5] (sets `trial.scale`; default: the
        configuration's, 1.2).
      seed: seed of the start distances (sets `run.seed`; default: the configuration's, 0).
      **options:
        config: an `elegant_mj.config.Config` (copied, never changed);
        preset: "default" or "paper" (instead of `config`);
        overrides: list of "key=value" strings, as given to `--set`;
        calibration: a `Calibration` for this configuration (default: `calibrate(cfg)`, cached);
        reward: `RewardWeights` or a mapping of some of its fields;
        flat_observation: concatenate the observations into one array (dm_control's option);
        first_episode: index of the first episode's start distance (default 0).

    Raises:
      ConfigError: for an unknown option or a bad value.
    """
    unknown = sorted(set(options) - set(LOAD_OPTIONS))
    if unknown:
        raise ConfigError(f"unknown option(s) {', '.join(unknown)} for elegant_mj.env.load "
                          f"(known: obstacle_scale, seed, {', '.join(LOAD_OPTIONS)})")
    cfg = _resolve_config(obstacle_scale, seed, options)
    cal = options.get("calibration")
    if cal is None:
        cal = calibrate(cfg)
    elif not isinstance(cal, Calibration):
        raise ConfigError(f"calibration must be a Calibration, got {type(cal).__name__}")
    elif cal.key != physics_key(cfg):
        raise ConfigError("the calibration was made for a different configuration "
                          f"(key {cal.key}, this configuration's is {physics_key(cfg)})")
    first = options.get("first_episode", 0)
    if isinstance(first, bool) or not isinstance(first, int | np.integer) or first < 0:
        raise ConfigError(f"first_episode must be an integer >= 0, got {first!r}")
    flat = options.get("flat_observation", False)
    if not isinstance(flat, bool):
        raise ConfigError(f"flat_observation must be true or false, got {flat!r}")
    physics = ElegantPhysics.build(cfg, stride_m=cal.stride_m)
    task = ElegantSteppingTask(cfg, cal, seed=cfg.run.seed, reward=_reward_from(
        options.get("reward")), first_episode=int(first))
    # The task ends every episode (clear, fail or timeout), so no time limit; the controller
    # acts every physics step, as in the batch runner.
    return control.Environment(physics, task, time_limit=float("inf"), n_sub_steps=1,
                               flat_observation=flat, legacy_step=False)


# ---- the built-in controller as a policy -------------------------------------------------------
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

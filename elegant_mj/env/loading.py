"""Building the environments from options: the configuration, its calibration, `load()`."""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np
from dm_control.rl import control

from elegant_mj.config import Config, apply_overrides, physics_key, resolve, validate
from elegant_mj.env.dm_task import ElegantSteppingTask
from elegant_mj.env.episode import REWARD_TERMS
from elegant_mj.env.physics import ElegantPhysics
from elegant_mj.errors import ArgumentError, ConfigError
from elegant_mj.sim.calibration import Calibration, calibrate

LOAD_OPTIONS = ("config", "preset", "overrides", "calibration", "reward", "flat_observation",
                "first_episode", "random", "task_kwargs")


def resolve_config(obstacle_scale: float | None, seed: int | None,
                   options: Mapping[str, Any]) -> Config:
    """The configuration the options describe (the caller's `config` is copied, never changed).
    Every error is an ArgumentError; one from the configuration (an override, a value out of
    its range) names the configuration key."""
    try:
        return _resolve_config(obstacle_scale, seed, options)
    except ArgumentError:
        raise
    except ConfigError as exc:
        given = " (set by obstacle_scale)" if obstacle_scale is not None and \
            "trial.scale" in str(exc) else ""
        raise ArgumentError(f"{exc}{given}") from None


def _resolve_config(obstacle_scale: float | None, seed: int | None,
                    options: Mapping[str, Any]) -> Config:
    cfg = options.get("config")
    preset = options.get("preset")
    overrides = options.get("overrides") or []
    if cfg is not None and preset is not None:
        raise ArgumentError("give either config or preset, not both")
    if cfg is not None and not isinstance(cfg, Config):
        raise ArgumentError(f"config must be an elegant_mj.config.Config, got "
                            f"{type(cfg).__name__}")
    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise ArgumentError("overrides must be a list of 'key=value' strings")
    if cfg is None:
        cfg = resolve(preset or "default", None, list(overrides))
    else:
        cfg = copy.deepcopy(cfg)
        apply_overrides(cfg, list(overrides))
    if obstacle_scale is not None:
        cfg.trial.scale = real("obstacle_scale", obstacle_scale)
    if seed is not None:
        cfg.run.seed = integer("seed", seed)
    apply_reward(cfg, options.get("reward"))
    if cfg.world.kind != "physical":
        raise ConfigError(f"the dm_control and Gymnasium environments run the physical world "
                          f"only, not world.kind = {cfg.world.kind!r}")
    return validate(cfg)


def real(name: str, value: Any) -> float:
    """`value` as a finite float: Python and numpy numbers alike, never a bool."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ArgumentError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ArgumentError(f"{name} must be finite, got {value!r}")
    return v


def integer(name: str, value: Any, minimum: int = 0) -> int:
    """`value` as an int >= minimum: Python and numpy integers alike, never a bool."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral) or \
            value < minimum:
        raise ArgumentError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def apply_reward(cfg: Config, reward: Any) -> None:
    """`reward={"touch": 0.5, ...}`: weights of REWARD_TERMS, written to cfg.env.reward_*."""
    if reward is None:
        return
    if not isinstance(reward, Mapping):
        raise ArgumentError(f"reward must be a mapping of term to weight, got "
                          f"{type(reward).__name__}")
    bad = sorted(set(reward) - set(REWARD_TERMS))
    if bad:
        raise ArgumentError(f"unknown reward term(s) {', '.join(map(str, bad))} "
                          f"(known: {', '.join(REWARD_TERMS)})")
    for name, value in reward.items():
        setattr(cfg.env, f"reward_{name}", real(f"reward weight {name}", value))


def calibration_for(cfg: Config, cal: Any) -> Calibration:
    """`cal` checked against `cfg`, or `calibrate(cfg)` (cached) if None."""
    if cal is None:
        return calibrate(cfg)
    if not isinstance(cal, Calibration):
        raise ArgumentError(f"calibration must be a Calibration, got {type(cal).__name__}")
    if cal.key != physics_key(cfg):
        raise ArgumentError("the calibration was made for a different configuration "
                          f"(key {cal.key}, this configuration's is {physics_key(cfg)})")
    return cal


def check_random(value: Any) -> Any:
    """None, an integer seed >= 0 or a `numpy.random.RandomState` (dm_control's convention)."""
    if value is None or isinstance(value, np.random.RandomState):
        return value
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral) or \
            value < 0:
        raise ArgumentError(f"random must be an integer >= 0 or a numpy RandomState, got "
                            f"{value!r}")
    return int(value)


def load(obstacle_scale: float | None = None, seed: int | None = None,
         **options: Any) -> control.Environment:
    """The elegant-stepping dm_control environment (docs/ENV.md).

    Args:
      obstacle_scale: obstacle scale, within `trial.scale`'s declared range (sets
        `trial.scale`; default: the configuration's).
      seed: seed of the batch runner's start sequence (sets `run.seed`; default 0).
      **options:
        config: an `elegant_mj.config.Config` (copied, never changed);
        preset: "default" or "paper" (instead of `config`);
        overrides: list of "key=value" strings, as given to `--set`;
        calibration: a `Calibration` for this configuration (default: `calibrate(cfg)`, cached);
        reward: a mapping of reward term to weight (sets `env.reward_<term>`);
        flat_observation: concatenate the observations into one array (dm_control's option);
        first_episode: index of the first episode's start distance (default 0);
        random / task_kwargs={"random": ...}: an int or RandomState; `Task.random` then draws
          each episode's d0 instead of the batch runner's sequence.

    Raises:
      ArgumentError (a ValueError and TypeError): for an unknown option or a bad value.
    """
    unknown = sorted(set(options) - set(LOAD_OPTIONS))
    if unknown:
        raise ArgumentError(f"unknown option(s) {', '.join(unknown)} for elegant_mj.env.load "
                          f"(known: obstacle_scale, seed, {', '.join(LOAD_OPTIONS)})")
    task_kwargs = options.get("task_kwargs") or {}
    if not isinstance(task_kwargs, Mapping) or set(task_kwargs) - {"random"}:
        raise ArgumentError("task_kwargs takes only {'random': seed or RandomState}")
    if "random" in task_kwargs and options.get("random") is not None:
        raise ArgumentError("give random either directly or in task_kwargs, not both")
    random = check_random(task_kwargs.get("random", options.get("random")))
    cfg = resolve_config(obstacle_scale, seed, options)
    cal = calibration_for(cfg, options.get("calibration"))
    first = integer("first_episode", options.get("first_episode", 0))
    flat = options.get("flat_observation", False)
    if not isinstance(flat, bool | np.bool_):
        raise ArgumentError(f"flat_observation must be true or false, got {flat!r}")
    physics = ElegantPhysics.build(cfg, stride_m=cal.stride_m)
    task = ElegantSteppingTask(cfg, cal, seed=cfg.run.seed, first_episode=int(first),
                               random=random)
    # The task ends every episode (clear, fail, fall or timeout), so no time limit; the
    # controller acts every physics step, as in the batch runner.
    return control.Environment(physics, task, time_limit=float("inf"), n_sub_steps=1,
                               flat_observation=bool(flat), legacy_step=False)

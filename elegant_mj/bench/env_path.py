"""Benchmark paths through the environments: the dm_control task stepped by the learning
`ElegantStepper` (one physics step per action), the Gymnasium environment at its default
control timestep, `gymnasium.vector.AsyncVectorEnv` with two of them, and the in-process
`SteppingVectorEnv` of 8 legs for both tasks. Each callable
returns physics steps per second; episodes continue across calls."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from elegant_mj.config import Config
from elegant_mj.env import elegant_policy, load
from elegant_mj.sim.calibration import Calibration

BENCH_ENV_STEPS = 20000
"""Physics steps per call of each path."""
ACTION = 0.3
"""The Gymnasium paths' constant action (Lift 0.91: the foot lifts, lands and walks on)."""


def bench_env_path(cfg: Config, cal: Calibration,
                   steps: int = BENCH_ENV_STEPS) -> Callable[[], float]:
    """dm_control: all of dm_env's per-step work (task hooks, observation dicts, TimeStep)
    and the controller in Python, every physics step."""
    env = load(config=cfg, calibration=cal)
    policy = elegant_policy(env)
    ts = env.reset()
    for _ in range(200):  # compile and warm up
        ts = env.step(policy.act(ts.observation))
    state = {"ts": env.reset()}

    def run() -> float:
        ts = state["ts"]
        t0 = time.perf_counter()
        for _ in range(steps):
            if ts.last():
                ts = env.reset()
            ts = env.step(policy.act(ts.observation))
        rate = steps / (time.perf_counter() - t0)
        state["ts"] = ts
        return rate

    return run


def gym_physics_steps(env: object, actions: int, action: np.ndarray) -> int:
    """`actions` steps of a Gymnasium env (reset at episode ends); physics steps taken."""
    total = 0
    for _ in range(actions):
        _, _, term, trunc, info = env.step(action)  # type: ignore[attr-defined]
        total += info["physics_steps_this_step"]
        if term or trunc:
            env.reset()  # type: ignore[attr-defined]
    return total


def bench_gym_path(cfg: Config, cal: Calibration,
                   steps: int = BENCH_ENV_STEPS) -> Callable[[], float]:
    """The Gymnasium environment at `env.control_timestep` with a constant action."""
    from elegant_mj.env.gym_env import SteppingEnv

    env = SteppingEnv(config=cfg, calibration=cal)
    env.reset(seed=0)
    action = np.full(1, ACTION, dtype=np.float32)
    gym_physics_steps(env, 50, action)  # compile and warm up
    actions = max(1, steps // env.n_sub)

    def run() -> float:
        t0 = time.perf_counter()
        n = gym_physics_steps(env, actions, action)
        return n / (time.perf_counter() - t0)

    return run


def bench_async_path(cfg: Config, cal: Calibration, steps: int = BENCH_ENV_STEPS,
                     n_envs: int = 2) -> Callable[[], float]:
    """`AsyncVectorEnv` of `n_envs` Gymnasium environments (worker processes; autoreset):
    physics steps per second summed over the environments."""
    import gymnasium as gym

    from elegant_mj.env.gym_env import SteppingEnv

    def make() -> SteppingEnv:
        return SteppingEnv(config=cfg, calibration=cal)

    envs = gym.vector.AsyncVectorEnv([make] * n_envs)
    envs.reset(seed=list(range(n_envs)))
    action = np.full((n_envs, 1), ACTION, dtype=np.float32)
    n_sub = round(cfg.env.control_timestep / cfg.model.timestep)
    for _ in range(50):
        envs.step(action)
    actions = max(1, steps // (n_sub * n_envs))

    def run() -> float:
        total = 0
        t0 = time.perf_counter()
        for _ in range(actions):
            *_, info = envs.step(action)
            total += int(np.sum(info["physics_steps_this_step"]))
        return total / (time.perf_counter() - t0)

    run.close = envs.close  # type: ignore[attr-defined]
    return run


def bench_vector_path(cfg: Config, cal: Calibration, task: str, steps: int = BENCH_ENV_STEPS,
                      n_envs: int = 8) -> Callable[[], float]:
    """`SteppingVectorEnv` of `n_envs` legs in this process (one core): physics steps per
    second summed over the legs. "lift" acts every `env.control_timestep` with Lift 0.91;
    "bl" once per stance with Delta bl = 0 (the CPG's own gait)."""
    from elegant_mj.env.vector import SteppingVectorEnv

    envs = SteppingVectorEnv(n_envs, task=task, config=cfg, calibration=cal)
    envs.reset(seed=0)
    action = np.full((n_envs, 1), ACTION if task == "lift" else 0.0, dtype=np.float32)
    for _ in range(20):  # compile and warm up
        envs.step(action)

    def run() -> float:
        total = 0.0
        t0 = time.perf_counter()
        while total < steps:
            envs.step(action)
            total += float(envs.physics_steps_last.sum())
        return total / (time.perf_counter() - t0)

    run.close = envs.close  # type: ignore[attr-defined]
    return run

"""Benchmark path: the dm_control environment stepped by the learning `ElegantStepper`."""

from __future__ import annotations

import time
from collections.abc import Callable

from elegant_mj.config import Config
from elegant_mj.env import elegant_policy, load
from elegant_mj.sim.calibration import Calibration

BENCH_ENV_STEPS = 20000


def bench_env_path(cfg: Config, cal: Calibration,
                   steps: int = BENCH_ENV_STEPS) -> Callable[[], float]:
    """A callable that runs `steps` environment steps with the learning `ElegantStepper` (all of
    dm_env's per-step work: specs-free step, task hooks, observation dicts) and returns
    physics steps per second. Episodes continue across calls."""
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

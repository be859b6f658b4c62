"""Rollout loops through the dm_control environment, and the policies `rollout` offers."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from dm_control.rl import control

from elegant_mj.env import ElegantSteppingTask, elegant_policy
from elegant_mj.errors import ConfigError, SimulationError

if TYPE_CHECKING:
    from elegant_mj.cli.rollout_mcap import FrameRecorder
    from elegant_mj.cli.rollout_video import VideoRecorder

POLICIES = ("elegant", "cpg", "random")


class Policy(Protocol):
    def act(self, observation: Mapping[str, Any]) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random actions within the action spec, from a seeded generator."""

    def __init__(self, env: control.Environment, seed: int = 0) -> None:
        spec = env.action_spec()
        self.low = np.broadcast_to(spec.minimum, spec.shape).astype(np.float64)
        self.high = np.broadcast_to(spec.maximum, spec.shape).astype(np.float64)
        # A stream of its own, so that it never shares draws with the start distances.
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xAC7]))

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        return self.rng.uniform(self.low, self.high)


def make_policy(kind: str, env: control.Environment, weights: np.ndarray | None = None,
                seed: int = 0) -> Policy:
    """One of POLICIES for `env`. `weights` only apply to `elegant`."""
    if kind == "elegant":
        return elegant_policy(env, weights=weights)
    if weights is not None:
        raise ConfigError(f"--weights applies to the elegant policy, not to {kind!r}")
    if kind == "cpg":
        return elegant_policy(env, weights=None, learn=False)
    if kind == "random":
        return RandomPolicy(env, seed)
    raise ConfigError(f"unknown policy {kind!r} (choose from {', '.join(POLICIES)})")


def run_episode(env: control.Environment, policy: Policy, video: VideoRecorder | None = None,
                frames: FrameRecorder | None = None,
                step_limit: int | None = None) -> dict[str, Any]:
    """One episode from `env.reset()` to LAST (or `step_limit` steps, outcome "running")."""
    ts = env.reset()
    if frames is not None:
        frames.start()
    step = 0
    if video is not None:
        video.capture(step)
    while not ts.last() and (step_limit is None or step < step_limit):
        action = policy.act(ts.observation)
        ts = env.step(action)
        step += 1
        if video is not None:
            video.capture(step)
        if frames is not None:
            frames.record(step, float(np.asarray(action).reshape(-1)[0]))
    record = env.task.episode_record()
    record["discount"] = None if not ts.last() else float(ts.discount)
    return record


def rollout(env: control.Environment, policy: Policy, episodes: int,
            on_episode: Callable[[dict[str, Any]], None] | None = None,
            video: VideoRecorder | None = None, frames: FrameRecorder | None = None,
            step_limit: int | None = None) -> list[dict[str, Any]]:
    """`episodes` episodes in sequence; `on_episode(record)` after each."""
    records = []
    for _ in range(episodes):
        try:
            rec = run_episode(env, policy, video=video, frames=frames, step_limit=step_limit)
        except control.PhysicsError as exc:
            task: ElegantSteppingTask = env.task
            raise SimulationError(f"physics diverged in episode {task.episode} "
                                  f"(d0 = {task.d0:.3f} S): {exc}") from None
        records.append(rec)
        if on_episode is not None:
            on_episode(rec)
    return records

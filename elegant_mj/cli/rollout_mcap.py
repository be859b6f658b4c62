"""MCAP logging of rollouts: episodes as frames in the batch loop's layout, through
`elegant_mj.logs.run_logger`, so that a rollout opens in Foxglove like a learning run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from dm_control.rl import control

from elegant_mj.cli.rollout_loop import Policy
from elegant_mj.env import ElegantSteppingTask, StepperPolicy
from elegant_mj.errors import ConfigError
from elegant_mj.sim import kernel as K
from elegant_mj.sim.trial import TrialResult


def mcap_logger(env: control.Environment, out: Path | None) -> Any:
    """`run_logger` writing DIR/log.mcap."""
    from elegant_mj.logs.run_logger import run_logger

    if out is None:
        raise ConfigError("--mcap needs --out DIR (the log is written to DIR/log.mcap)")
    task: ElegantSteppingTask = env.task
    # resume=False: rollouts.jsonl is rewritten, so the log starts afresh too.
    return run_logger(task.cfg, out / "log.mcap", calibration=task.calibration, seed=task.seed,
                source="rollout", resume=False)


def log_episode(logger: Any, record: dict[str, Any], frames: FrameRecorder,
                weights: np.ndarray | None) -> None:
    """One episode into the MCAP log, through `episode()` if the logger has it."""
    episode = getattr(logger, "episode", None)
    index = record["episode"] + 1  # 1-based, like the trials of `learn`
    if callable(episode):
        episode(index, frames.frames[:frames.n].copy(), reflexes=record["reflexes"],
                weights=weights, summary=record, duration_s=record["sim_time_s"],
                kind="episode")
    else:
        logger.trial(index, frames.result(record), weights)


class FrameRecorder:
    """Frames in the batch loop's layout (`kernel.FRAME`), every `log_every` steps, so
    that a rollout can be logged like a learning trial. Controller fields are filled when the
    policy is the built-in controller, and are 0 otherwise."""

    def __init__(self, env: control.Environment, policy: Policy, log_every: int,
                 max_frames: int) -> None:
        self.physics = env.physics
        self.task: ElegantSteppingTask = env.task
        self.state = policy.stepper.s if isinstance(policy, StepperPolicy) else None
        self.log_every = max(1, int(log_every))
        self.frames = np.zeros((max_frames // self.log_every + 2, K.N_FIELDS))
        self.n = 0

    def start(self) -> None:
        self.n = 0

    def record(self, step: int, lift: float) -> None:
        if step % self.log_every or self.n >= self.frames.shape[0]:
            return
        ph, f = self.physics, self.frames[self.n]
        K.write_frame(f, ph.sd, ph.act, ph.data.qpos, ph.idx, self.task.ts, ph.knee_qpos, lift)
        if self.state is not None:
            K.write_controller_fields(f, self.state)
        self.n += 1

    def result(self, record: dict[str, Any]) -> TrialResult:
        return TrialResult(d0=record["d0"], outcome=record["outcome"],
                           footfalls=record["footfalls"], reflexes=record["reflexes"], bl=[],
                           dbl=[], physics_steps=record["steps"],
                           frames=self.frames[:self.n].copy())

"""What a learner has learned, measured apart from its exploration: its final solution, frozen,
on fixed starts that no learner trains on.

Each learner returns an `Evaluator`: called with start distances, it runs its final policy
(the BLN's, CMA-ES's mean and ES's weights frozen in the built-in controller; PPO's
deterministic policy through its final observation normalisation) once from each and
reports the trials. The starts are trial k = 0, 1, ... of `EVAL_SEED`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.learners.trials import TrialReport, report
from elegant_mj.sim.calibration import Calibration
from elegant_mj.sim.trial import d0_for_trial

EVAL_SEED = 99_999
Evaluator = Callable[[list[float]], list[TrialReport]]


def eval_starts(cfg: Config, n: int) -> list[float]:
    return [d0_for_trial(cfg, EVAL_SEED, k) for k in range(n)]


def frozen_weights(cfg: Config, cal: Calibration, weights: np.ndarray) -> Evaluator:
    """The built-in controller with `weights` frozen (SteppingBL-v0's `run_frozen_bln`)."""
    w = np.array(weights, dtype=np.float64)

    def run(d0s: list[float]) -> list[TrialReport]:
        from elegant_mj.env.bl_env import SteppingBLEnv

        env = SteppingBLEnv(config=cfg, calibration=cal, decision="step")
        out = []
        for k, d0 in enumerate(d0s):
            env.reset(options={"d0": d0, "trial": k})
            ret, rec = env.run_frozen_bln(w)
            out.append(report(len(rec["reflexes"]), rec["outcome"], rec["steps"], ret=ret))
        env.close()
        return out

    return run


def sb3_policy(cfg: Config, cal: Calibration, task: str, model: Any, norm: Any) -> Evaluator:
    """An SB3 model's deterministic policy, observations normalised by `norm` (VecNormalize,
    its statistics frozen at the end of training)."""

    def run(d0s: list[float]) -> list[TrialReport]:
        from elegant_mj.env.vector import TASKS

        env = TASKS[task](config=cfg, calibration=cal)
        out = []
        for d0 in d0s:
            obs, _ = env.reset(options={"d0": d0})
            ret, n = 0.0, 0
            while True:
                a, _ = model.predict(norm.normalize_obs(obs[None]), deterministic=True)
                obs, r, term, trunc, info = env.step(a[0])
                ret += r
                n += 1
                if term or trunc:
                    break
            out.append(report(info["reflexes"], info["outcome"], info["physics_steps"], n,
                              ret))
        env.close()
        return out

    return run

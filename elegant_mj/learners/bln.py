"""The paper's learner: the BLN rule of the built-in controller, run by the batch runner."""

from __future__ import annotations

import dataclasses

import numpy as np

from elegant_mj.config import Config
from elegant_mj.learners.evaluate import Evaluator, frozen_weights
from elegant_mj.learners.trials import OnTrial, report
from elegant_mj.sim.calibration import Calibration
from elegant_mj.sim.runner import learn as batch_learn


def run_bln(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial,
            learn: bool = True) -> Evaluator:
    """`budget` learning trials from w = 0 with `seed`'s starts; `learn=False` sets the
    learning rate to 0 (the CPG with its lift reflex and pp response, never adapting).
    Returns the evaluator of the final weights, frozen."""
    ctrl = cfg.controller if learn else dataclasses.replace(cfg.controller, learning_rate=0.0)
    c = dataclasses.replace(cfg, controller=ctrl,
                            run=dataclasses.replace(cfg.run, seed=seed, trials=budget))
    final = np.zeros(cfg.controller.n_cells)

    def each(i: int, res: object, w: np.ndarray) -> None:
        final[:] = w
        on_trial(report(len(res.reflexes), res.outcome, res.physics_steps))  # type: ignore

    batch_learn(c, calibration=cal, on_trial=each)
    return frozen_weights(cfg, cal, final)

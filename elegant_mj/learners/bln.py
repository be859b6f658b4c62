"""The paper's learner: the BLN rule of the built-in controller, run by the batch runner."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from elegant_mj.config import Config
from elegant_mj.learners.criterion import is_error
from elegant_mj.sim.calibration import Calibration
from elegant_mj.sim.runner import learn

OnTrial = Callable[[bool], None]


def run_bln(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial) -> None:
    """`budget` learning trials from w = 0 with `seed`'s starts; `on_trial(error)` after each."""
    c = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed, trials=budget))
    learn(c, calibration=cal,
          on_trial=lambda i, res, w: on_trial(is_error(len(res.reflexes), res.outcome)))

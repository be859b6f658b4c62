"""CMA-ES (the `cma` package) searching the 40 BLN weights of the frozen controller.

The population size is cma's own default rule (`compare.cmaes_popsize` = 0), 4 + floor(3 ln n),
15 for n = 40 weights. One fitness evaluation is `compare.cmaes_trials_per_eval` trials of one
candidate, whose starts are stratified over [d0_min, d0_max] and shared by the whole
generation (`starts`). Fitness,
minimised: the mean over those trials of (reflex events + 1 if not cleared), so that fewer
touches rank better even when every trial errs. Every trial counts toward the budget and the
learning curve, in the order it was run.
"""

from __future__ import annotations

import math

import numpy as np

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.learners.evaluate import Evaluator, frozen_weights
from elegant_mj.learners.starts import stratified_starts
from elegant_mj.learners.trials import OnTrial, report
from elegant_mj.sim.calibration import Calibration, params_for
from elegant_mj.sim.world import make_runner


def default_popsize(n: int) -> int:
    """cma's default rule (its `popsize` option, '4 + 3 * np.log(N)', floored)."""
    return 4 + math.floor(3 * math.log(n))


def run_cmaes(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial,
              learn: bool = True) -> Evaluator:
    """`learn=False` never tells CMA-ES the fitness: every generation samples around w = 0.
    Returns the evaluator of the distribution's final mean, frozen."""
    try:
        import cma
    except ImportError:
        raise ConfigError("the cmaes learner needs the cma package "
                          "(pip install 'elegant-mj[rl]')") from None
    c = cfg.compare
    params = params_for(cfg, cal)
    params.learn = False
    runner = make_runner(cfg, params, seed=seed)
    n = cfg.controller.n_cells
    # cma's seed 0 means "from the clock": shift by one to stay deterministic for seed 0.
    if c.cmaes_popsize == 1:
        raise ConfigError("compare.cmaes_popsize must be 0 (cma's default) or at least 2")
    popsize = c.cmaes_popsize or default_popsize(n)
    es = cma.CMAEvolutionStrategy(np.zeros(n), c.cmaes_sigma0,
                                  {"seed": seed + 1, "verbose": -9, "popsize": popsize})
    k = 0
    generation = 0
    while k < budget:
        candidates = es.ask()
        starts = stratified_starts(cfg, seed, generation, c.cmaes_trials_per_eval)
        generation += 1
        fitness = []
        for x in candidates:
            runner.stepper.w[:] = x
            cost = 0.0
            for d0 in starts:
                if k >= budget:  # the budget ends inside a generation: nothing left to tell
                    return frozen_weights(cfg, cal, es.mean)
                res = runner.run(d0)
                k += 1
                on_trial(report(len(res.reflexes), res.outcome, res.physics_steps))
                cost += len(res.reflexes) + (res.outcome != "cleared")
            fitness.append(cost / len(starts))
        if learn:
            es.tell(candidates, fitness)
    return frozen_weights(cfg, cal, es.mean)

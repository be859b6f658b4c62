"""CMA-ES (the `cma` package) searching the 40 BLN weights of the frozen controller.

One fitness evaluation is `compare.cmaes_trials_per_eval` trials with one candidate's weights,
each from a new start (trial k of the run starts at `d0_for_trial(cfg, seed, k)`, as in the
BLN run). Fitness, minimised: the mean over those trials of (reflex events + 1 if not
cleared), so that fewer touches rank better even when every trial errs. Every trial counts
toward the budget and the learning curve, in the order it was run.
"""

from __future__ import annotations

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.learners.bln import OnTrial
from elegant_mj.learners.criterion import is_error
from elegant_mj.sim.calibration import Calibration, params_for
from elegant_mj.sim.trial import d0_for_trial
from elegant_mj.sim.world import make_runner


def run_cmaes(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial) -> None:
    try:
        import cma
    except ImportError:
        raise ConfigError("the cmaes learner needs the cma package "
                          "(pip install 'elegant-mj[rl]')") from None
    import numpy as np

    c = cfg.compare
    params = params_for(cfg, cal)
    params.learn = False
    runner = make_runner(cfg, params, seed=seed)
    n = cfg.controller.n_cells
    # cma's seed 0 means "from the clock": shift by one to stay deterministic for seed 0.
    es = cma.CMAEvolutionStrategy(np.zeros(n), c.cmaes_sigma0,
                                  {"popsize": c.cmaes_popsize, "seed": seed + 1,
                                   "verbose": -9})
    k = 0
    while k < budget:
        candidates = es.ask()
        fitness = []
        for x in candidates:
            runner.stepper.w[:] = x
            cost = 0.0
            for _ in range(c.cmaes_trials_per_eval):
                if k >= budget:
                    return  # the budget ends inside a generation: nothing left to tell
                res = runner.run(d0_for_trial(cfg, seed, k))
                k += 1
                on_trial(is_error(len(res.reflexes), res.outcome))
                cost += len(res.reflexes) + (res.outcome != "cleared")
            fitness.append(cost / c.cmaes_trials_per_eval)
        es.tell(candidates, fitness)

"""A scalar-reward learner on the same 40 weights: an evolution strategy on the trial's return.

The same frozen controller as CMA-ES (the built-in CPG + BLN with weights w, Delta bl =
sum_i w_i x_i^STM at every step), but the teaching signal is the episode's return under
docs/ENV.md's reward, one number per trial, instead of the BLN's signed pp / pe events. So the
BLN against this learner separates the signed signal from the structure they share.

Antithetic Gaussian ES (Salimans et al. 2017): each iteration draws `compare.es_pairs`
directions e_j, runs w + sigma e_j and w - sigma e_j on the same start (starts stratified over
d0 across the pairs), ranks all returns (centred ranks in [-0.5, 0.5]) and moves
w += lr / (pairs sigma) sum_j (r_j+ - r_j-) e_j / 2. Every trial counts toward the budget.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata

from elegant_mj.config import Config
from elegant_mj.env.bl_env import SteppingBLEnv
from elegant_mj.learners.evaluate import Evaluator, frozen_weights
from elegant_mj.learners.starts import stratified_starts
from elegant_mj.learners.trials import OnTrial, report
from elegant_mj.sim.calibration import Calibration


def centred_ranks(x: np.ndarray) -> np.ndarray:
    return (rankdata(x) - 1.0) / max(1, len(x) - 1) - 0.5


def run_es(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial,
           learn: bool = True) -> Evaluator:
    """`learn=False` keeps w at its start (0) while sampling the same perturbations. Returns
    the evaluator of the final weights, frozen."""
    c = cfg.compare
    env = SteppingBLEnv(config=cfg, calibration=cal, decision="step")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE5]))
    w = np.zeros(cfg.controller.n_cells)
    k = 0
    it = 0
    while k < budget:
        eps = rng.standard_normal((c.es_pairs, w.size))
        starts = stratified_starts(cfg, seed, it, c.es_pairs)
        it += 1
        returns = np.zeros((c.es_pairs, 2))
        for j in range(c.es_pairs):
            for side, sign in enumerate((1.0, -1.0)):
                if k >= budget:
                    env.close()
                    return frozen_weights(cfg, cal, w)
                env.reset(options={"d0": starts[j], "trial": k})
                ret, rec = env.run_frozen_bln(w + sign * c.es_sigma * eps[j])
                k += 1
                on_trial(report(len(rec["reflexes"]), rec["outcome"], rec["steps"], ret=ret))
                returns[j, side] = ret
        if learn:
            r = centred_ranks(returns.ravel()).reshape(returns.shape)
            w += c.es_learning_rate / (c.es_pairs * c.es_sigma) * (
                (r[:, 0] - r[:, 1]) @ eps) / 2.0
    env.close()
    return frozen_weights(cfg, cal, w)

"""Start distances for the weight-search learners: stratified over [d0_min, d0_max].

A fitness evaluation of k trials draws one start from each of k equal strata of the start
range, so that a handful of trials covers near and far starts alike (and so the cells the
approach passes through) instead of whatever k uniform draws give. All candidates of one
generation share the generation's starts (common random numbers), so that their ranking
compares weights, not starts. Draws depend only on (seed, generation).
"""

from __future__ import annotations

import numpy as np

from elegant_mj.config import Config


def stratified_starts(cfg: Config, seed: int, generation: int, k: int) -> list[float]:
    """k start distances, S: one uniform draw in each of k equal strata, in random order."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x57A7, generation]))
    lo, hi = cfg.trial.d0_min, cfg.trial.d0_max
    edges = lo + (hi - lo) * (np.arange(k) + rng.random(k)) / k
    return [float(x) for x in rng.permutation(edges)]

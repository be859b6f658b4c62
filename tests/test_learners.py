"""Every learner of `elegant-mj compare` can learn: on a toy budget (seed 0, 10-cycle
timeouts) its final policy, frozen and run from 20 held-out starts (`learners.evaluate`),
beats its own untrained start from the same starts by a stated margin.

The untrained start is w = 0 for the weight learners (the plain CPG with its lift reflex and
pp response: 18 of these 20 starts err) and, for PPO, its initial policy. The
margins sit well inside what learning gave when these tests were written (in parentheses)
and above what no learning gives (0: with `learn=False` every weight learner's final policy is
its start, and PPO's is its initialisation), so switching learning off fails each test.
PPO's untrained start is evaluated after one episode at learning rate 0.
"""

from __future__ import annotations

import numpy as np
import pytest

from elegant_mj.config import Config, apply_overrides
from elegant_mj.learners.compare import run_learner
from elegant_mj.learners.evaluate import eval_starts, frozen_weights
from elegant_mj.sim.calibration import calibrate

EVAL = 20
# learner: (budget, overrides, metric, margin). Errors: fewer is better by `margin` trials of
# the 20; return: higher by `margin`.
TOY = {
    "bln": (30, [], "errors", 6),  # (18 -> 8)
    "cmaes": (150, ["compare.cmaes_popsize=6", "compare.cmaes_trials_per_eval=1",
                    "compare.cmaes_sigma0=1.0"], "errors", 6),  # (18 -> 6)
    "es": (150, ["compare.es_pairs=4", "compare.es_sigma=0.3", "compare.es_learning_rate=0.3"],
           "errors", 5),  # (18 -> 8)
    "ppo": (30, ["compare.ppo_n_steps=32", "compare.ppo_learning_rate=0.001"],
            "return", 0.5),  # (-1.27 -> -0.20: it learns to keep the foot down, not to fall)
    "ppo_bl": (300, ["compare.ppo_bl_n_steps=16", "compare.ppo_learning_rate=0.001",
                     "compare.ppo_bl_gamma=0.8"], "errors", 4),  # (19 -> 11)
}


def _cfg(overrides: list[str]) -> Config:
    cfg = Config()
    cfg.trial.timeout_cycles = 10
    apply_overrides(cfg, overrides)
    return cfg


@pytest.fixture(scope="module")
def cal():
    return calibrate(_cfg([]))


def _metric(ev: dict, metric: str) -> float:
    return float(sum(ev["errors"])) if metric == "errors" else float(np.mean(ev["returns"]))


@pytest.mark.parametrize("learner", sorted(TOY))
def test_each_learner_beats_its_untrained_start(cal, learner):
    budget, overrides, metric, margin = TOY[learner]
    cfg = _cfg(overrides)
    trained = run_learner(cfg, learner, 0, budget, cal=cal, eval_trials=EVAL)["eval"]
    if learner.startswith("ppo"):
        # Its initialisation: one episode at learning rate 0 (no gradient step was taken).
        start = run_learner(cfg, learner, 0, 1, learn=False, cal=cal, eval_trials=EVAL)["eval"]
    else:
        reps = frozen_weights(cfg, cal, np.zeros(cfg.controller.n_cells))(
            eval_starts(cfg, EVAL))
        start = {"errors": [r.error for r in reps], "returns": [r.ret for r in reps]}
    got, base = _metric(trained, metric), _metric(start, metric)
    if metric == "errors":
        assert got <= base - margin, (learner, base, got)
    else:
        assert got >= base + margin, (learner, base, got)


def test_ppo_writes_nothing_outside_its_run(cal, tmp_path, monkeypatch):
    """SB3's default logger makes an empty SB3-<time> directory in the temporary directory at
    every learn(); the learner's own logger writes nothing."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    run_learner(_cfg(["compare.ppo_bl_n_steps=16"]), "ppo_bl", 0, 2, cal=cal, eval_trials=2)
    assert [p.name for p in tmp_path.glob("SB3-*")] == []

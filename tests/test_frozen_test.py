"""The frozen test of "no solution with perfect performance": learning really off, starts
deterministic and disjoint from training, one test per training length."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from elegant_mj.config import Config
from elegant_mj.experiments.units import (
    FROZEN_SEED_OFFSET,
    frozen_lengths,
    frozen_name,
    frozen_replay,
    is_finished,
    run_unit,
    unit_spec,
)
from elegant_mj.sim.calibration import calibrate
from elegant_mj.sim.trial import d0_for_trial


def test_frozen_trials_leave_the_weights_unchanged_and_repeat():
    cfg = Config()
    cfg.trial.scale = 1.2
    cal = calibrate(cfg)
    w = np.zeros(cfg.controller.n_cells)  # w = 0 meets the 1.2 obstacle with reflexes
    a = frozen_replay(cfg, cal, w, 3, 0 + FROZEN_SEED_OFFSET)
    assert sum(r["error"] for r in a) >= 1  # errors that would have changed w if learning
    assert np.array_equal(w, np.zeros(cfg.controller.n_cells))
    assert frozen_replay(cfg, cal, w, 3, 0 + FROZEN_SEED_OFFSET) == a  # deterministic
    # The starts are the test's own: none of them is a training start of seeds 0-19.
    test_d0 = {r["d0"] for r in a}
    train_d0 = {d0_for_trial(cfg, s, i) for s in range(20) for i in range(600)}
    assert test_d0 == {d0_for_trial(cfg, FROZEN_SEED_OFFSET, i) for i in range(3)}
    assert not test_d0 & train_d0


def test_a_unit_takes_the_frozen_test_after_every_training_length(tmp_path):
    cfg = Config()
    cfg.trial.scale = 1.4
    cfg.run.trials = 6
    spec = unit_spec(cfg, tmp_path, "u", changes={"run.seed": 2}, snapshots=(3,),
                     frozen_trials=2)
    assert frozen_lengths(spec) == [3, 6]
    result = run_unit(spec)
    assert result["frozen"] == {"trials": 2}
    d = tmp_path / "u"
    cal = calibrate(cfg)
    for t, weights in ((3, "weights-at-0003.npy"), (6, "weights.npy")):
        lines = [json.loads(x) for x in (d / frozen_name(t)).read_text().splitlines()]
        assert len(lines) == 2
        # The test of the weights after t trials, from the test's own starts (seed 2 + offset).
        again = frozen_replay(cfg, cal, np.load(d / weights), 2, 2 + FROZEN_SEED_OFFSET)
        assert lines == again
    assert is_finished(spec)
    (d / frozen_name(3)).unlink()  # a test's file lost: the unit is not finished
    assert not is_finished(spec)
    assert not is_finished(replace(spec, frozen_trials=3))  # other test settings

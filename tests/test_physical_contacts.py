"""It really uses physics: before learning the foot meets the obstacle and the contact sensors
fire a reflex; a trained leg clears it with no obstacle contact at all."""

from __future__ import annotations

import copy

import numpy as np

from elegant_mj.sim import kernel as K
from elegant_mj.sim.calibration import params_for
from elegant_mj.sim.runner import learn
from elegant_mj.sim.trial import TrialRunner, d0_for_trial


def test_untrained_leg_hits_obstacle_and_fires_reflex(cfg, params):
    runner = TrialRunner(cfg, params, log_every=1)
    hits = 0
    for d0 in np.linspace(6.0, 7.0, 8):
        res = runner.run(float(d0))
        f = res.frames
        if res.error:
            hits += 1
            # The reflex was fired by a real contact: the sensor saw force on the obstacle.
            assert f[:, K.F_OBS_FOUND].max() == 1.0
            assert f[:, K.F_OBS_FORCE].max() > 0.0
            assert {r["kind"] for r in res.reflexes} <= {"pp", "pe"}
    assert hits >= 4  # most untrained approaches at scale 1.2 meet the obstacle


def test_trained_leg_clears_without_contact(cfg, calibration, tmp_path):
    c = copy.deepcopy(cfg)
    c.run.trials = 120
    c.run.seed = 1
    learn(c, tmp_path, calibration=calibration)
    w = np.load(tmp_path / "weights.npy")
    params = params_for(c, calibration)
    params.learn = False
    runner = TrialRunner(c, params, weights=w, log_every=1)
    clean = 0
    n = 20
    for i in range(n):
        res = runner.run(d0_for_trial(c, 99, i))
        f = res.frames
        if not res.error and res.outcome == "cleared":
            assert f[:, K.F_OBS_FOUND].max() == 0.0  # never touched
            assert res.footfalls[-1] < 0.0  # landed beyond the obstacle
            clean += 1
    untrained = TrialRunner(c, params_for(c, calibration))
    clean0 = sum(not untrained.run(d0_for_trial(c, 99, i)).error for i in range(n))
    assert clean >= 0.8 * n
    assert clean > clean0 + 5

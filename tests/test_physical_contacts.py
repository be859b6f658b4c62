"""It really uses physics: before learning the foot meets the obstacle and the contact sensors
fire a reflex; a trained leg clears it with no obstacle contact at all."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from elegant_mj.sim import kernel as K
from elegant_mj.sim.calibration import params_for
from elegant_mj.sim.runner import learn
from elegant_mj.sim.trial import TrialRunner, d0_for_trial

# Untrained starts at scale 1.2 (measured, w = 0): 6.0-6.3 S and 6.7-7.0 S meet the obstacle,
# 6.4-6.6 S clear it without a touch.
HITS = (6.0, 6.1, 6.2, 6.3, 6.7, 6.8, 6.9, 7.0)
CLEAN = (6.4, 6.5, 6.6)


@pytest.mark.parametrize("d0", HITS)
def test_untrained_leg_hits_obstacle_and_fires_reflex(cfg, params, d0):
    """Every reflex is fired by a real contact: at its time step the obstacle's contact sensor
    finds the foot or shank and reads a normal force."""
    res = TrialRunner(cfg, params, log_every=1).run(d0)
    f = res.frames
    assert f is not None and res.error
    assert {r["kind"] for r in res.reflexes} <= {"pp", "pe"}
    for ev in res.reflexes:
        i = int(np.argmin(np.abs(f[:, K.FRAME.time] - ev["t"])))
        assert f[i, K.FRAME.time] == pytest.approx(ev["t"], abs=1e-6)
        assert f[i, K.FRAME.obs_found] == 1.0
        assert f[i, K.FRAME.obs_force] > 0.0


@pytest.mark.parametrize("d0", CLEAN)
def test_untrained_clean_clear_has_no_contact_at_all(cfg, params, d0):
    res = TrialRunner(cfg, params, log_every=1).run(d0)
    f = res.frames
    assert f is not None
    assert res.outcome == "cleared" and not res.error
    assert f[:, K.FRAME.obs_found].max() == 0.0 and f[:, K.FRAME.obs_force].max() == 0.0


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
            assert f[:, K.FRAME.obs_found].max() == 0.0  # never touched
            assert res.footfalls[-1] < 0.0  # landed beyond the obstacle
            clean += 1
    untrained = TrialRunner(c, params_for(c, calibration))
    clean0 = sum(not untrained.run(d0_for_trial(c, 99, i)).error for i in range(n))
    assert clean >= 0.8 * n
    assert clean > clean0 + 5

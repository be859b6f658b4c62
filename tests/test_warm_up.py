"""The closed loop compiled on two cores (a forked child compiles the controller into numba's
cache): the child's compile is the one used, and trials do not depend on who compiled."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

from elegant_mj.sim.trial import TrialRunner, d0_for_trial

_SCRIPT = """
import hashlib, json, sys
from elegant_mj.config import Config
from elegant_mj.sim.calibration import Calibration, params_for
from elegant_mj.sim.trial import TrialRunner, d0_for_trial
from elegant_mj.sim import warm_up as W
from elegant_mj.sim.world import prepare_loop
cfg = Config()
cached = W.loop_cached()
prepare_loop(cfg)
fn, sig = W.CONTROLLER
stats = fn.stats
cal = Calibration(**json.loads(sys.argv[1]))
r = TrialRunner(cfg, params_for(cfg, cal), seed=3)
h = hashlib.sha256()
for i in range(3):
    h.update(json.dumps(r.run(d0_for_trial(cfg, 3, i)).record(i + 1)).encode())
print(json.dumps({"cached": cached, "hits": stats.cache_hits.get(sig, 0),
                  "misses": stats.cache_misses.get(sig, 0), "digest": h.hexdigest()}))
"""


def _fresh(cache, calibration) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    r = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(calibration.to_dict())],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_cold_compile_uses_the_childs_controller_and_changes_no_trial(tmp_path, cfg,
                                                                      calibration, params):
    if (os.cpu_count() or 1) < 2:
        import pytest

        pytest.skip("the controller is compiled in parallel only with a second core")
    cold = _fresh(tmp_path, calibration)
    # Loaded from the cache the child wrote, not compiled again here.
    assert (cold["cached"], cold["hits"], cold["misses"]) == (False, 1, 0)
    warm = _fresh(tmp_path, calibration)
    assert warm["cached"] is True
    r = TrialRunner(cfg, params, seed=3)
    h = hashlib.sha256()
    for i in range(3):
        h.update(json.dumps(r.run(d0_for_trial(cfg, 3, i)).record(i + 1)).encode())
    assert cold["digest"] == warm["digest"] == h.hexdigest()


_BOTH = """
import hashlib, json, sys
from elegant_mj.config import Config
from elegant_mj.sim import kinematic
from elegant_mj.sim import warm_up as W
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.world import make_runner, prepare_loops
from elegant_mj.sim.trial import d0_for_trial
phys, kin = Config(), Config()
kin.world.kind = "kinematic"
cached = W.loop_cached("kinematic.run_kinematic_trial")
prepare_loops([kin, phys])
stats = kinematic.run_kinematic_trial.stats
r = make_runner(kin, params_for(kin, calibrate(kin)), seed=3)
h = hashlib.sha256()
for i in range(3):
    h.update(json.dumps(r.run(d0_for_trial(kin, 3, i)).record(i + 1)).encode())
print(json.dumps({"cached": cached, "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values()), "digest": h.hexdigest()}))
"""


def test_both_worlds_compile_at_once_and_the_childs_kinematic_loop_is_the_one_used(tmp_path):
    """A cold reproduction compiles the kinematic loop in a forked child beside the physical
    one (`world.prepare_loops`); this process then loads it from the cache, and its trials are
    those of a process that compiled nothing."""
    if (os.cpu_count() or 1) < 2:
        import pytest

        pytest.skip("the two worlds' loops are compiled in parallel only with a second core")
    from elegant_mj.config import Config
    from elegant_mj.sim.calibration import calibrate, params_for
    from elegant_mj.sim.world import make_runner

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    r = subprocess.run([sys.executable, "-c", _BOTH], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    cold = json.loads(r.stdout.strip().splitlines()[-1])
    assert (cold["cached"], cold["hits"], cold["misses"]) == (False, 1, 0)
    kin = Config()
    kin.world.kind = "kinematic"
    runner = make_runner(kin, params_for(kin, calibrate(kin)), seed=3)
    h = hashlib.sha256()
    for i in range(3):
        h.update(json.dumps(runner.run(d0_for_trial(kin, 3, i)).record(i + 1)).encode())
    assert cold["digest"] == h.hexdigest()

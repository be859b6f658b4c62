"""Shared fixtures. Calibration is cached per configuration in a per-session directory."""

from __future__ import annotations

import os
import signal
import tempfile

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("ELEGANT_MJ_CACHE", os.path.join(tempfile.gettempdir(),
                                                       "elegant_mj_test_cache"))


@pytest.fixture(scope="session")
def cfg():
    from elegant_mj.config import Config

    return Config()


@pytest.fixture(scope="session")
def calibration(cfg):
    from elegant_mj.sim.calibration import calibrate

    return calibrate(cfg)


@pytest.fixture(scope="session")
def params(cfg, calibration):
    from elegant_mj.sim.calibration import params_for

    return params_for(cfg, calibration)


@pytest.fixture(autouse=True)
def _signal_dispositions_unchanged():
    """A test that leaves SIGINT/SIGTERM ignored in this process makes every command a later
    test starts inherit the ignored signal (dispositions survive exec): the early-signal
    tests then waited ten minutes for a SIGINT that had been dropped."""
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    after = {s: signal.getsignal(s) for s in before}
    for s, h in before.items():
        signal.signal(s, h)
    assert after == before, f"the test changed this process's signal handlers: {after}"

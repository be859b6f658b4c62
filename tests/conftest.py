"""Shared fixtures. Calibration is cached per configuration in a per-session directory."""

from __future__ import annotations

import os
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

"""Shared fixtures. Calibration is cached per configuration in a per-session directory."""

from __future__ import annotations

import os
import signal
import tempfile

import pytest

# A suite started in the background of a non-interactive shell (`pytest &`, nohup, some CI
# runners) inherits SIGINT ignored, and so would every command the signal tests start: an
# ignored disposition survives exec, and Python then installs no handler of its own, so their
# SIGINTs were dropped and the commands ran to their ends (`learn` exit 0 in test_faults; ten
# minutes per delay in test_signals). Python's own handler, as an interactive start has it:
# a handled signal is reset to its default at exec, so each command starts as from a shell.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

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

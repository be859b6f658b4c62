"""Start-up without tricks: the OpenGL backend is chosen by the command line, not by importing
the package; the compiled loop is prepared once per process: up front by the command line and
the pool's workers, and by a runner's first trial where neither ran (the Python API)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from elegant_mj.cli import environment


def _python(code: str, **env: str) -> str:
    e = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    e.update(env)
    r = subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()[-1]


def test_importing_sets_no_gl_backend():
    code = ("import os, elegant_mj, elegant_mj.sim.trial, elegant_mj.env; "
            "print(os.environ.get('MUJOCO_GL'))")
    assert _python(code) == "None"


def test_the_command_line_chooses_the_backend(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    environment.check_environment("learn")
    assert os.environ["MUJOCO_GL"] == environment.headless_gl()
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    environment.check_environment("learn")
    assert os.environ["MUJOCO_GL"] == "osmesa"  # the user's own value is kept


@pytest.mark.parametrize("world", ["physical", "kinematic"])
def test_a_runner_prepares_its_loop_at_its_first_trial_once(world):
    """From the Python API, without the command line: building a runner compiles nothing, its
    first trial loads the loop (once, through `warm_up.run_loop`: signals held), and
    `prepare_loop` (the command line's and the pool workers') then has nothing left to do."""
    code = f"""
import contextlib
from elegant_mj.sim import warm_up
held = []
real = warm_up.signals_held
@contextlib.contextmanager
def counted():
    held.append(1)
    with real():
        yield
warm_up.signals_held = counted
from elegant_mj.config import Config
from elegant_mj.sim import kernel, kinematic
from elegant_mj.sim.params import stepper_params
from elegant_mj.sim.world import make_runner, prepare_loop
cfg = Config()
cfg.world.kind = "{world}"
loop = kinematic.run_kinematic_trial if cfg.world.kind == "kinematic" else kernel.run_trial
r = make_runner(cfg, stepper_params(cfg, 1.0, 1.0, 1.0, 1.0, 0.0, learn=False))
built = len(loop.signatures)
r.run(cfg.trial.d0_min, max_steps=3)
r.run(cfg.trial.d0_min, max_steps=3)
print(built, len(loop.signatures), len(held), prepare_loop(cfg))
"""
    assert _python(code) == "0 1 1 0.0"


def test_prepare_loop_loads_what_a_fresh_process_lacks():
    code = """
from elegant_mj.config import Config
from elegant_mj.sim import kernel
from elegant_mj.sim.world import prepare_loop
cfg = Config()
first = prepare_loop(cfg)
print(first > 0, len(kernel.run_trial.signatures), prepare_loop(cfg))
"""
    assert _python(code) == "True 1 0.0"


def test_the_first_call_of_a_loop_holds_signals_and_later_calls_do_not():
    """A signal during the first call (numba compiling) waits for its end (`files.signals_held`);
    once the loop is compiled, calls go straight through."""
    import signal

    from elegant_mj.sim.warm_up import run_loop

    class Loop:
        def __init__(self) -> None:
            self.signatures: list[object] = []

        def __call__(self, x: int) -> tuple[int, object]:
            handler = signal.getsignal(signal.SIGINT)
            self.signatures = [object()]
            return x, handler

    loop = Loop()
    default = signal.getsignal(signal.SIGINT)
    first = run_loop(loop, 1)
    later = run_loop(loop, 2)
    assert first[0] == 1 and first[1] is not default
    assert later == (2, default)


def test_the_pools_workers_prepare_the_loop_of_each_world_of_their_batch():
    from elegant_mj.config import Config
    from elegant_mj.experiments import pool

    kinematic = {"config": {"world": {"kind": "kinematic"}}}
    assert pool._worlds([kinematic, kinematic]) == ("kinematic",)
    assert pool._worlds([{"config": {}}, kinematic]) == ("kinematic", "physical")
    assert pool._worlds([{"cfg": Config()}]) == pool._worlds([]) == ("physical",)

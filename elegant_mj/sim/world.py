"""Which world runs a configuration's trials (`world.kind`, MODEL.md §8): the physical MuJoCo
leg or the paper's own kinematic one. Everything else (controller, trial protocol, calibration,
experiments, analyses) is shared; callers build runners here and never name a world.

    from elegant_mj.sim.world import make_runner
    runner = make_runner(cfg, params_for(cfg, calibrate(cfg)), seed=cfg.run.seed)
    result = runner.run(d0)   # a TrialResult, in either world
"""

from __future__ import annotations

from typing import Any

import numpy as np

from elegant_mj.config import Config

ON_WORLD = {"physical": "on a physical MuJoCo leg",
            "kinematic": "in the paper's own kinematic world, whose foot passes through the "
                         "obstacle (docs/KINEMATIC.md)"}
"""How a report says where its runs ran."""


def is_kinematic(cfg: Config) -> bool:
    return cfg.world.kind == "kinematic"


def world_record(cfg: Config) -> dict[str, Any]:
    """What a results file says of the world: nothing for the physical one (its results stay
    byte for byte as they were), the kind and the literal readings applied for the other."""
    if not is_kinematic(cfg):
        return {}
    from elegant_mj.sim.literals import describe

    return {"world": cfg.world.kind, "literal_readings": describe(cfg)}


def step_s(cfg: Config) -> float:
    """The world's step, s: the controller runs once per step (MuJoCo's `model.timestep`, or
    the kinematic world's Euler step `world.timestep`)."""
    return cfg.world.timestep if is_kinematic(cfg) else cfg.model.timestep


def make_runner(cfg: Config, params: Any, obstacles: list[Any] | None = None,
                weights: np.ndarray | None = None, seed: int = 0, log_every: int = 0) -> Any:
    """A trial runner of `cfg`'s world: `TrialRunner` (physical) or `KinematicRunner`, with
    the same constructor arguments and the same `run(d0, ...) -> TrialResult`."""
    if is_kinematic(cfg):
        from elegant_mj.sim.kinematic_runner import KinematicRunner

        return KinematicRunner(cfg, params, obstacles=obstacles, weights=weights, seed=seed,
                               log_every=log_every)
    from elegant_mj.sim.trial import TrialRunner

    return TrialRunner(cfg, params, obstacles=obstacles, weights=weights, seed=seed,
                       log_every=log_every)


def prepare_loop(cfg: Config) -> float:
    """Load or compile the compiled loop of `cfg`'s world here, once per process (by running
    one step of a placeholder trial: only the argument types matter); the seconds it took, 0.0
    if the loop was ready (prepared, or inherited from a parent process). Runners prepare it
    at their first trial anyway (`warm_up.run_loop`); the command line and the pool's workers
    call this first so that no trial of theirs pays for it."""
    import time

    from elegant_mj.sim import kernel, kinematic
    from elegant_mj.sim.params import stepper_params
    from elegant_mj.sim.warm_up import is_ready

    if is_ready(kinematic.run_kinematic_trial if is_kinematic(cfg) else kernel.run_trial):
        return 0.0
    t = time.perf_counter()
    params = stepper_params(cfg, 1.0, 1.0, 1.0, 1.0, 0.0, learn=False)
    make_runner(cfg, params).run(cfg.trial.d0_min, max_steps=1)
    return time.perf_counter() - t


def prepare_loops(cfgs: list[Config]) -> float:
    """`prepare_loop` for each world among `cfgs`; the seconds it took. With both worlds to
    prepare on a cold cache, the kinematic loop is compiled into the cache by a forked child
    while this process compiles the physical one (`warm_up.beside`), and then loaded from it:
    the two compiles, 4-8 s each on two cores, overlap instead of following each other. The
    code is the same whichever process compiled it."""
    import time

    from elegant_mj.files import signals_held
    from elegant_mj.sim import kernel, kinematic
    from elegant_mj.sim import warm_up as W

    t = time.perf_counter()
    worlds = {c.world.kind: c for c in cfgs}
    phys, kin = worlds.get("physical"), worlds.get("kinematic")
    if (phys is not None and kin is not None and not W.is_ready(kernel.run_trial)
            and not W.is_ready(kinematic.run_kinematic_trial)
            and not W.loop_cached("kinematic.run_kinematic_trial") and W.can_compile_beside()):
        with signals_held(), W.beside(lambda: prepare_loop(kin)):
            prepare_loop(phys)
    for c in worlds.values():
        prepare_loop(c)
    return time.perf_counter() - t

"""Trials in the paper's own world (MODEL.md §8): `KinematicRunner`, the kinematic twin of
`TrialRunner`, with the same constructor, `run(d0, ...) -> TrialResult`, stepper and buffers.

Build one through `elegant_mj.sim.world.make_runner`, which picks the world from
`cfg.world.kind`. `KinematicGround` stands where the physical runner's `LegPhysics` stands:
the obstacles in the belt frame, the stride, the range offset (0: the foot itself reads the
range) and the trial's timeout, so that calibration and courses use it unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from elegant_mj.config import Config
from elegant_mj.controllers import ControllerArrays, StepperParams
from elegant_mj.sim import course as C
from elegant_mj.sim import kernel as K
from elegant_mj.sim import kinematic as KW
from elegant_mj.sim.course import Course
from elegant_mj.sim.literals import world_config
from elegant_mj.sim.model import Obstacle
from elegant_mj.sim.trial import RunnerCore
from elegant_mj.sim.warm_up import run_loop

HIP_HEIGHT_U = 6.0
"""A, the paper's distance from foot to hip (Appendix), u."""

class KinematicGround:
    """The obstacles of the kinematic world, in the physical model's belt frame (m)."""

    def __init__(self, cfg: Config, obstacles: list[Obstacle], stride_m: float) -> None:
        self.cfg = cfg
        self.range_offset_m = 0.0
        """The range is read at the foot itself (the leg's rangefinder sits ahead of it)."""
        self.timeout_s = cfg.trial.timeout_cycles * cfg.controller.period
        self.set_obstacles(obstacles, [0.0] * len(obstacles), stride_m)

    def set_obstacles(self, obstacles: list[Obstacle], near_s: list[float],
                      stride_m: float) -> None:
        """Obstacles with near faces `near_s` S past the first (which is where the physical
        model puts its first box); a box's width is 0.2 scale u whatever the stride."""
        u = self.cfg.model.unit_length
        x0 = C.first_near_m(self.cfg)
        self.obstacles = list(obstacles)
        self.near_s = list(near_s)
        self.stride_m = float(stride_m)
        obs = np.zeros((len(obstacles), KW.N_O))
        for j, (ob, a) in enumerate(zip(obstacles, near_s, strict=True)):
            obs[j, KW.BOX.near] = x0 + a * stride_m
            obs[j, KW.BOX.far] = obs[j, KW.BOX.near] + ob.width_u * u
            obs[j, KW.BOX.height] = ob.height_u * u
        self.obs = obs
        self.near_local_m = float(obs[0, KW.BOX.near]) if len(obstacles) else x0

    def set_stride(self, stride_m: float) -> None:
        self.set_obstacles(self.obstacles, self.near_s, stride_m)

    def place(self, course: Course) -> None:
        """A course's obstacles and timeout (as `course.place` does for the leg)."""
        self.set_obstacles(list(course.obstacles), list(course.near_s), self.stride_m)
        self.timeout_s = C.timeout_s(self.cfg, course.length_s)

    def start_belt_x(self, d0: float) -> float:
        """Belt position that puts the first near face d0 S ahead of the foot, m."""
        return d0 * self.stride_m - self.near_local_m if self.obstacles else 0.0


def world_params(cfg: Config, stride_m: float, timeout_s: float) -> np.ndarray:
    """The kinematic world's parameter vector (`kinematic.WORLD_PARAM`)."""
    u = cfg.model.unit_length
    wp = np.zeros(KW.N_WP)
    wp[KW.WORLD_PARAM.dt] = cfg.world.timestep
    wp[KW.WORLD_PARAM.tau_flex] = cfg.model.tau_flex
    wp[KW.WORLD_PARAM.hip_m] = HIP_HEIGHT_U * u
    wp[KW.WORLD_PARAM.speed_m] = cfg.model.belt_speed * u
    wp[KW.WORLD_PARAM.ground_tol_m] = cfg.world.ground_tolerance * u
    wp[KW.WORLD_PARAM.stride_m] = stride_m
    wp[KW.WORLD_PARAM.period] = cfg.controller.period
    wp[KW.WORLD_PARAM.timeout_s] = timeout_s
    return wp


class KinematicRunner(RunnerCore):
    """The kinematic leg, its controller and the compiled loop, reused trial after trial."""

    def __init__(self, cfg: Config, params: StepperParams, obstacles: list[Obstacle] | None = None,
                 weights: np.ndarray | None = None, seed: int = 0, log_every: int = 0) -> None:
        cfg = world_config(cfg)
        if params.dt != cfg.world.timestep:
            raise ValueError(f"the controller steps {params.dt} s but the kinematic world "
                             f"{cfg.world.timestep} s (build params with params_for)")
        self.course_mode = cfg.course.enabled and obstacles is None
        if self.course_mode:
            timeout_cycles = math.ceil(C.max_timeout_s(cfg, params.stride_m)
                                       / cfg.controller.period)
            obstacles = []
        else:
            if obstacles is None:
                obstacles = [Obstacle(cfg.trial.scale)]
            timeout_cycles = cfg.trial.timeout_cycles
        self.physics = KinematicGround(cfg, obstacles, params.stride_m)
        self._hold(cfg, params, weights, seed, log_every, timeout_cycles, cfg.world.timestep)
        self.ws = np.zeros(KW.N_WS)

    def _place(self, course: Course) -> float:
        self.physics.place(course)
        return self.physics.timeout_s

    def _start(self, d0: float) -> None:
        g = self.physics
        self._wp = world_params(self.cfg, g.stride_m, g.timeout_s)
        KW.world_reset(self.ws, self._ts, self._wp, g.obs, g.start_belt_x(d0))

    def _loop(self, ctl: ControllerArrays, buf: K.Buffers, lim: K.Limits) -> tuple[int, ...]:
        leg = KW.KinematicLeg(self._wp, self.ws, self.physics.obs)
        return run_loop(KW.run_kinematic_trial, leg, self._ts, ctl, buf, lim)

    def _diverged(self, code: int) -> str | None:
        if code < 0 or not np.all(np.isfinite(self.stepper.w)):
            return "the kinematic world diverged (non-finite state)"
        return None

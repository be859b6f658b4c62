"""One trial (a "learning cycle", MODEL.md §4) on the physical leg, and its result."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.controllers import REFLEX_NAMES, ControllerArrays, ElegantStepper, StepperParams
from elegant_mj.errors import SimulationError
from elegant_mj.sim import course as C
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S
from elegant_mj.sim.cancel import between_trials
from elegant_mj.sim.course import Course
from elegant_mj.sim.model import Obstacle
from elegant_mj.sim.warm_up import run_loop


@dataclass
class TrialResult:
    d0: float
    outcome: str
    footfalls: list[float]
    reflexes: list[dict[str, Any]]
    bl: list[float]
    dbl: list[float]
    physics_steps: int
    frames: np.ndarray | None = field(default=None, repr=False)
    course: Course | None = None
    """The trial's course, if it ran one (`course.enabled`)."""

    @property
    def error(self) -> bool:
        return len(self.reflexes) > 0

    def record(self, trial: int) -> dict[str, Any]:
        """The trial's line in trials.jsonl."""
        return {
            "trial": trial,
            "d0": self.d0,
            "error": self.error,
            "reflexes": self.reflexes,
            "footfalls": self.footfalls,
            "bl": self.bl,
            "dbl": self.dbl,
            "outcome": self.outcome,
            "physics_steps": self.physics_steps,
            **self._course_record(),
        }

    def _course_record(self) -> dict[str, Any]:
        """A course trial's extra keys: the course, and reflexes and footfalls per obstacle."""
        if self.course is None:
            return {}
        per = C.per_obstacle(self.course, self.footfalls, self.reflexes, self.outcome)
        return {"course": self.course.describe(), "obstacles": per,
                "obstacle_errors": sum(1 for o in per if o["error"]),
                "obstacles_cleared": sum(1 for o in per if o["cleared"])}


def d0_for_trial(cfg: Config, seed: int, trial_index: int) -> float:
    """Start distance of trial `trial_index` (0-based), S. Depends only on (seed, index), so a
    resumed run and a dm_control rollout draw the same starts."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xD0, trial_index]))
    return float(rng.uniform(cfg.trial.d0_min, cfg.trial.d0_max))


class RunnerCore:
    """What a runner of either world holds: the controller, the buffers its compiled loop
    fills, and how their counts become a `TrialResult`."""

    def _hold(self, cfg: Config, params: StepperParams, weights: np.ndarray | None, seed: int,
              log_every: int, timeout_cycles: int, step_s: float) -> None:
        self.cfg = cfg
        self.max_steps = round(timeout_cycles * cfg.controller.period / step_s) + 2
        self.stepper = ElegantStepper(params, weights=weights, seed=seed,
                                      max_steps=self.max_steps)
        self.log_every = int(log_every)
        self.context: str | None = None
        """Where a divergence happened, for its error message (default: the trial's start)."""
        n_frames = self.max_steps // self.log_every + 2 if self.log_every > 0 else 1
        self._frames = np.zeros((n_frames, K.N_FIELDS))
        self._footfalls = np.zeros(max(S.MAX_FOOTFALLS, timeout_cycles + 16))
        self._reflexes = np.zeros((S.MAX_REFLEXES, 4))  # kind, t, cycle, obstacle
        self._cycles = np.zeros((timeout_cycles + 8, K.N_CYCLE_FIELDS))
        self._ts = np.zeros(S.N_TS)
        """The monitor's state (`sensing.MONITOR`): clock, stance, counts and outcome."""
        self.step_s = step_s

    @property
    def weights(self) -> np.ndarray:
        return self.stepper.w

    def _where(self, d0: float) -> str:
        return self.context or f"of a trial starting {d0:.3f} S from the obstacle"

    def run(self, d0: float, max_steps: int | None = None, extra_steps: int = 0,
            course: Course | None = None) -> TrialResult:
        """One trial from d0. `extra_steps` > 0 walks on after the trial's end, for figures:
        frames and the per-cycle lists then include what follows; outcome, footfalls, reflexes
        and physics_steps are those at the end. In course mode the trial runs `course`, by
        default the one drawn from (seed, trial) for the stepper's next trial."""
        between_trials()  # a cancelled unit stops here (sim.cancel)
        st = self.stepper
        limit = self.max_steps
        if self.course_mode:
            if course is None:
                course = C.draw_course(self.cfg, st.seed, st.trials_started,
                                       self.physics.stride_m)
            limit = min(limit, round(self._place(course) / self.step_s) + 2)
        elif course is not None:
            raise ValueError("this runner was built for fixed obstacles, not courses")
        self._start(d0)
        st.reset()
        n = K.Counts(*self._loop(
            st.arrays, K.Buffers(self._footfalls, self._reflexes, self._cycles, self._frames),
            K.Limits(self.log_every, limit if max_steps is None else max_steps,
                     int(extra_steps))))
        code = int(self._ts[S.MONITOR.outcome])
        what = self._diverged(code)
        if what is not None:
            raise SimulationError(f"{what} at t = {self._ts[S.MONITOR.t]:.3f} s "
                                  f"{self._where(d0)}")
        return self._result(d0, code, n, course)

    # What each world's runner supplies.
    def _place(self, course: Course) -> float:
        """Put `course` in the world; returns its timeout, s."""
        raise NotImplementedError

    def _start(self, d0: float) -> None:
        """The world at the start of a trial from d0 (the monitor's state in `_ts`)."""
        raise NotImplementedError

    def _loop(self, ctl: ControllerArrays, buf: K.Buffers, lim: K.Limits) -> tuple[int, ...]:
        """The world's compiled loop over one trial: `kernel.Counts`' fields."""
        raise NotImplementedError

    def _diverged(self, code: int) -> str | None:
        """What diverged after a trial that ended with outcome `code`, or None."""
        raise NotImplementedError

    def _result(self, d0: float, code: int, n: K.Counts, course: Course | None) -> TrialResult:
        """The loop's buffers as the trial's `TrialResult` (reflex rows of kind, t, cycle,
        obstacle; cycle rows of `kernel.CYCLE`)."""
        n_ff = min(n.footfalls, self._footfalls.shape[0])
        n_rf = min(n.reflexes, self._reflexes.shape[0])
        events = [{"kind": REFLEX_NAMES[int(r[0])], "t": round(float(r[1]), 6),
                   "cycle": int(r[2])} for r in self._reflexes[:n_rf]]
        if course is not None:
            for r, row in zip(events, self._reflexes[:n_rf], strict=True):
                r["obstacle"] = int(row[3])
        cyc = self._cycles[:n.cycles]
        return TrialResult(
            d0=d0,
            outcome=S.OUTCOME_NAMES[code] if code else "running",
            footfalls=[float(x) for x in self._footfalls[:n_ff]],
            reflexes=events,
            bl=[float(x) for x in cyc[:, K.CYCLE.bl]],
            dbl=[float(x) for x in cyc[:, K.CYCLE.dbl]],
            physics_steps=int(n.end),
            frames=self._frames[:n.frames].copy() if self.log_every > 0 else None,
            course=course,
        )


class TrialRunner(RunnerCore):
    """The leg, its controller and the compiled loop, reused trial after trial."""

    def __init__(self, cfg: Config, params: StepperParams, obstacles: list[Obstacle] | None = None,
                 weights: np.ndarray | None = None, seed: int = 0, log_every: int = 0) -> None:
        from elegant_mj.sim.physics import LegPhysics  # MuJoCo: the physical world's only

        self.course_mode = cfg.course.enabled and obstacles is None
        """Each trial runs a course drawn from (seed, trial) (`course.enabled`)."""
        if self.course_mode:
            # Built once with every box; each trial places its course (`sim.course`).
            boxes = [Obstacle(0.2, gap_u=1.0)] * cfg.course.max_obstacles
            self.physics = LegPhysics.build(cfg, boxes, stride_m=params.stride_m,
                                            belt_end_m=C.belt_end_m(cfg, params.stride_m))
            timeout_cycles = math.ceil(C.max_timeout_s(cfg, params.stride_m)
                                       / cfg.controller.period)
        else:
            self.physics = LegPhysics.build(cfg, obstacles, stride_m=params.stride_m)
            timeout_cycles = cfg.trial.timeout_cycles
        self._hold(cfg, params, weights, seed, log_every, timeout_cycles, cfg.model.timestep)

    def _place(self, course: Course) -> float:
        C.place(self.physics, course)
        return float(self.physics.tp[S.TRIAL_PARAM.timeout_s])

    def _start(self, d0: float) -> None:
        self.physics.reset_trial(d0)

    def _loop(self, ctl: ControllerArrays, buf: K.Buffers, lim: K.Limits) -> tuple[int, ...]:
        return run_loop(K.run_trial, self.physics.leg(), self._ts, ctl, buf, lim)

    def _diverged(self, code: int) -> str | None:
        bad = self.physics.diverged()
        if bad is not None or code < 0:
            return f"physics diverged ({bad or 'non-finite state'})"
        return None

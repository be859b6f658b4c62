"""The elegant-stepping task as a native Gymnasium environment: `elegant_mj/Stepping-v0`.

    import gymnasium as gym
    import elegant_mj.env  # registers the id
    env = gym.make("elegant_mj/Stepping-v0", obstacle_scale=1.2)

The same episode as the dm_control task (`episode.Episode`: the batch loop's monitor, the
"fell" ending and the reward of docs/ENV.md), acted on every `control_timestep` seconds
(default `env.control_timestep`, 0.01 s: the paper's dt) with the physics steps in between run
in compiled code at constant Lift. `control_timestep=model.timestep` is one physics step per
action: with the batch runner's start (`reset(options={"d0": ...})`) and the float64 values
of `observation_dict()`, the built-in controller reproduces the batch runner bit for bit.
Spaces, reward terms and `info` are tabled in docs/ENV.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from elegant_mj.controllers import REFLEX_NAMES
from elegant_mj.env.dm_task import observe
from elegant_mj.env.episode import Episode
from elegant_mj.env.loading import calibration_for, integer, real, resolve_config
from elegant_mj.env.physics import OBSERVATION_KEYS, ElegantPhysics
from elegant_mj.errors import ArgumentError, SimulationError
from elegant_mj.sim import sensing as S

VIDEO_CAMERA = "side"


class SteppingEnv(gym.Env[np.ndarray, np.ndarray]):
    """One trial per episode. Action: one number in [-1, 1], mapped linearly to Lift in
    [0, hip limit + stance preload] (the servo set-points the hip can reach)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}
    RESET_OPTIONS: ClassVar[tuple[str, ...]] = ("d0",)

    def __init__(self, obstacle_scale: float | None = None,
                 control_timestep: float | None = None, render_mode: str | None = None,
                 **options: Any) -> None:
        self._closed = True  # until built: close() and __del__ of a refused env are no-ops
        known = {"config", "preset", "overrides", "calibration", "reward"}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ArgumentError(f"unknown option(s) {', '.join(unknown)} for SteppingEnv "
                                f"(known: obstacle_scale, control_timestep, render_mode, "
                                f"{', '.join(sorted(known))})")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ArgumentError(f"render_mode must be None or 'rgb_array', got "
                                f"{render_mode!r}")
        self.render_mode = render_mode
        cfg = resolve_config(obstacle_scale, None, options)
        if control_timestep is not None:
            cfg.env.control_timestep = real("control_timestep", control_timestep)
        dt = cfg.model.timestep
        n_sub = round(cfg.env.control_timestep / dt)
        if n_sub < 1 or not math.isclose(n_sub * dt, cfg.env.control_timestep, rel_tol=1e-9):
            raise ArgumentError(f"control_timestep {cfg.env.control_timestep} s is not a "
                                f"positive multiple of model.timestep {dt} s")
        self.cfg = cfg
        self.n_sub = n_sub
        self.calibration = calibration_for(cfg, options.get("calibration"))
        self.physics = ElegantPhysics.build(cfg, stride_m=self.calibration.stride_m)
        self.episode = Episode(cfg, self.physics)
        lo, hi = self.physics.observation_bounds()
        self.observation_space = gym.spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                                dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        m = self.physics.model
        q_hi = float(m.jnt_range[m.name2id("hip", "joint")][1])
        self.lift_max = q_hi + cfg.model.stance_preload
        """Lift at action +1: the servo set-point at the hip's upper limit."""
        self._obs = np.empty((len(OBSERVATION_KEYS), 1))
        self._ready = False
        self._last_steps = 0
        self._closed = False

    # ---- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """New trial. d0 ~ U[d0_min, d0_max] from `np_random`, or `options={"d0": S}`."""
        self._check_open("reset")
        super().reset(seed=None if seed is None else integer("seed", seed))
        if options is None:
            options = {}
        if not isinstance(options, Mapping):
            raise ArgumentError(f"reset options must be a dict, got {type(options).__name__}")
        bad = sorted(map(str, set(options) - set(self.RESET_OPTIONS)))
        if bad:
            raise ArgumentError(f"unknown reset option(s) {', '.join(bad)} "
                                f"(known: {', '.join(self.RESET_OPTIONS)})")
        t = self.cfg.trial
        if "d0" in options:
            d0 = real("reset option d0", options["d0"])
            if not t.d0_min <= d0 <= t.d0_max:
                raise ArgumentError(f"reset option d0 must be in [{t.d0_min}, {t.d0_max}] S, "
                                    f"got {options['d0']!r}")
        else:
            d0 = float(self.np_random.uniform(t.d0_min, t.d0_max))
        self.physics.reset_trial(d0)
        self.physics.bind_views()
        self.episode.start(d0)
        self._on_reset(options)
        self._ready = True
        self._last_steps = 0
        return self._observation(), self._info(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        # SB3 and others may send values just outside the box; clip as MuJoCo clamps ctrl.
        u = self._checked_action(action)
        lift = 0.5 * (u + 1.0) * self.lift_max
        before = self.episode.steps
        event = self.episode.step(lift, self.n_sub)
        self._last_steps = self.episode.steps - before
        problem = self.physics.diverged()
        if problem is not None:
            self._ready = False
            raise SimulationError(f"physics diverged ({problem}) at t = "
                                  f"{self.physics.data.time:.3f} s (d0 = "
                                  f"{self.episode.d0:.3f} S)")
        ep = self.episode
        truncated = ep.truncated
        terminated = not ep.running and not truncated
        if terminated or truncated:
            self._ready = False
        return self._observation(), ep.reward(), terminated, truncated, self._info(event)

    def render(self) -> np.ndarray | None:
        self._check_open("render")
        if self.render_mode != "rgb_array":
            return None
        return self.physics.render(height=360, width=640, camera_id=VIDEO_CAMERA)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._ready = False
            self.physics.free()

    def _check_open(self, call: str) -> None:
        if self._closed:
            raise RuntimeError(f"{call}() on a closed SteppingEnv; make a new one "
                               f"(gymnasium.make)")

    # ---- helpers ---------------------------------------------------------------------------
    def _checked_action(self, action: Any) -> float:
        """The action's one number, clipped to the action space; refused before a reset."""
        self._check_open("step")
        if not self._ready:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.size != 1 or not math.isfinite(float(a[0])):
            raise ValueError(f"the action is one finite number, got {action!r}")
        lo, hi = float(self.action_space.low[0]), float(self.action_space.high[0])
        return min(hi, max(lo, float(a[0])))

    def _on_reset(self, options: dict[str, Any]) -> None:
        """After the episode's start, before the first observation (subclasses' hook)."""

    def observation_dict(self) -> dict[str, np.ndarray]:
        """The float64 values the observation was rounded from, as (1,) arrays by key (what
        `controllers.ElegantStepper.act` reads)."""
        out = np.empty((len(OBSERVATION_KEYS), 1))
        observe(self.physics.sd, self.physics.act, self.physics.idx, self.episode.ts, out)
        return dict(zip(OBSERVATION_KEYS, out, strict=True))

    def lift_of(self, action: float) -> float:
        """The Lift an action maps to."""
        return 0.5 * (min(1.0, max(-1.0, float(action))) + 1.0) * self.lift_max

    def _observation(self) -> np.ndarray:
        observe(self.physics.sd, self.physics.act, self.physics.idx, self.episode.ts, self._obs)
        return self._obs[:, 0].astype(np.float32)

    def _info(self, event: int) -> dict[str, Any]:
        ep = self.episode
        n_reflexes = int(ep.ts[S.MONITOR.n_reflex])
        return {"outcome": ep.outcome, "d0": ep.d0, "reflex": REFLEX_NAMES[event],
                "reflexes": n_reflexes, "error": n_reflexes > 0, "physics_steps": ep.steps,
                "physics_steps_this_step": self._last_steps, "reward_terms": ep.step_terms()}

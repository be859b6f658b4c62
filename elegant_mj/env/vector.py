"""`SteppingVectorEnv`: N legs in one process, stepped by one compiled call (no pipes).

    from elegant_mj.env.vector import SteppingVectorEnv
    envs = SteppingVectorEnv(8, task="bl", obstacle_scale=1.2)   # or task="lift"
    obs, info = envs.reset(seed=0)
    obs, rew, term, trunc, info = envs.step(actions)             # actions: (8, 1) float32

A `gymnasium.vector.VectorEnv` with `AutoresetMode.SAME_STEP` (the convention SB3's vector
envs use): a leg whose episode ended this step is reset at once; its last observation and
info are in `info["final_obs"]` / `info["final_info"]`, masked by `info["_final_obs"]`.
Each leg is a whole `SteppingEnv` / `SteppingBLEnv` (its reset, spaces, info and episode
record are that env's); the vector env only lays their per-episode arrays side by side, as
rows of one array each, so that `vector_step` steps every leg in one call.
"""

from __future__ import annotations

from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from elegant_mj.env import vector_step as V
from elegant_mj.env.bl_env import SteppingBLEnv
from elegant_mj.env.episode import EPISODE
from elegant_mj.env.gym_env import SteppingEnv
from elegant_mj.errors import ArgumentError, ConfigError, SimulationError
from elegant_mj.sim import sensing as S
from elegant_mj.sim.native import MJ_STEP

TASKS: dict[str, type[SteppingEnv]] = {"lift": SteppingEnv, "bl": SteppingBLEnv}
WARNINGS = np.array([int(mujoco.mjtWarning.mjWARN_BADQACC),
                     int(mujoco.mjtWarning.mjWARN_BADQVEL),
                     int(mujoco.mjtWarning.mjWARN_BADQPOS)])
"""The instability warnings `LegPhysics.diverged` checks."""


class SteppingVectorEnv(VectorEnv):
    """N in-process legs of one task ("lift": Stepping-v0, "bl": SteppingBL-v0)."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, task: str = "lift", **env_kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) \
                or num_envs < 1:
            raise ConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if task not in TASKS:
            raise ConfigError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
        cls = TASKS[task]
        first = cls(**env_kwargs)
        kw = {**env_kwargs, "calibration": first.calibration}
        self.envs: list[SteppingEnv] = [first] + [cls(**kw) for _ in range(num_envs - 1)]
        self.task = task
        self.num_envs = int(num_envs)
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self._bind()

    # ---- layout --------------------------------------------------------------------------------
    def _bind(self) -> None:
        """Stack each leg's episode (and controller) arrays as rows and point the legs at
        their rows, so that the legs' own methods and the compiled step share them."""
        envs = self.envs
        eps = [e.episode for e in envs]
        for name in ("ts", "es", "footfalls", "reflexes", "terms", "totals"):
            rows = np.stack([getattr(ep, name) for ep in eps])
            setattr(self, f"_{name}", rows)
            for ep, row in zip(eps, rows, strict=True):
                setattr(ep, name, row)
        self._tp = np.stack([e.physics.tp for e in envs])
        if self.task == "bl":
            cs = [e.controller for e in envs]  # type: ignore[attr-defined]
            for name in ("s", "stm", "act_trace", "w", "noise"):
                rows = np.stack([getattr(c, name) for c in cs])
                setattr(self, f"_c_{name}", rows)
                for c, row in zip(cs, rows, strict=True):
                    setattr(c, name, row)
            self._sense = np.stack([e._sense for e in envs])  # type: ignore[attr-defined]
            for e, row in zip(envs, self._sense, strict=True):
                e._sense = row  # type: ignore[attr-defined]
        ph = envs[0].physics
        m = ph.model.ptr
        self._sizes = np.array([m.nsensordata, m.nu, m.na, m.nq, m.nv,
                                ph.data.ptr.warning.number.shape[0]], dtype=np.int64)
        self._ptrs = np.zeros((self.num_envs, V.N_PTR), dtype=np.int64)
        for i in range(self.num_envs):
            self._point(i)
        n = self.num_envs
        self._events = np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n)
        self._bad = np.zeros(n, dtype=np.bool_)
        k = self.single_observation_space.shape[0]
        self._obs = np.zeros((n, k, 1)) if self.task == "lift" else np.zeros((n, k))
        self._ready = False

    def _point(self, i: int) -> None:
        ph = self.envs[i].physics
        d = ph.data.ptr
        self._ptrs[i] = (ph.model.ptr._address, d._address, d.sensordata.ctypes.data,
                         d.ctrl.ctypes.data, d.act_dot.ctypes.data, d.act.ctypes.data,
                         d.qpos.ctypes.data, d.qvel.ctypes.data,
                         d.warning.number.ctypes.data)

    def __getstate__(self) -> dict[str, Any]:
        # The legs pickle whole (each its own copy of its rows); addresses are rebuilt.
        return {"envs": self.envs, "task": self.task, "num_envs": self.num_envs,
                "ready": self._ready}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init_from(state["envs"], state["task"])
        self._ready = state["ready"]

    def __init_from(self, envs: list[SteppingEnv], task: str) -> None:
        self.envs, self.task, self.num_envs = envs, task, len(envs)
        self.single_observation_space = envs[0].observation_space
        self.single_action_space = envs[0].action_space
        self.observation_space = batch_space(envs[0].observation_space, self.num_envs)
        self.action_space = batch_space(envs[0].action_space, self.num_envs)
        self._bind()

    # ---- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every leg. An int seed s seeds leg i with s + i (Gymnasium's convention)."""
        self._check_open("reset")
        if seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        elif isinstance(seed, list | tuple):
            seeds = list(seed)  # each checked by its leg's reset
            if len(seeds) != self.num_envs:
                raise ConfigError(f"reset got {len(seeds)} seeds for {self.num_envs} envs")
        else:
            raise ArgumentError(f"seed must be an integer, a list of {self.num_envs} seeds or "
                                f"None, got {seed!r}")
        obs = np.empty(self.observation_space.shape, dtype=np.float32)
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds, strict=True)):
            obs[i], info = env.reset(seed=s, options=options)
            self._point(i)
            infos = self._add_info(infos, info, i)
        self._ready = True
        return obs, infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        self._check_open("step")
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        a = self._checked_actions(actions)
        lo = float(self.single_action_space.low[0])
        hi = float(self.single_action_space.high[0])
        u = np.clip(a[:, 0], lo, hi)
        e0 = self.envs[0]
        common = (MJ_STEP, self._ptrs, self._sizes, e0.physics.idx, self._tp, self._ts,
                  self._footfalls, self._reflexes, self._es, e0.episode.w, self._terms)
        if self.task == "lift":
            lifts = 0.5 * (u + 1.0) * e0.lift_max  # SteppingEnv.lift_of, vectorised
            V.lift_vector_step(*common, lifts, e0.n_sub, e0.physics.muscle_id,
                               e0.physics.belt_id, WARNINGS, self._events, self._steps,
                               self._bad, self._obs)
            obs = self._obs[:, :, 0].astype(np.float32)
        else:
            b: SteppingBLEnv = e0  # type: ignore[assignment]
            V.bl_vector_step(*common, b.controller.p, self._c_s, self._c_stm,
                             self._c_act_trace, self._c_w, self._c_noise, self._sense, u,
                             b.n_max, b.until_touchdown, b.physics.muscle_id,
                             b.physics.belt_id, WARNINGS, self._events, self._steps,
                             self._bad, self._obs)
            obs = self._obs.astype(np.float32)
        self._totals += self._terms
        if self._bad.any():
            i = int(np.flatnonzero(self._bad)[0])
            env = self.envs[i]
            self._ready = False
            raise SimulationError(f"physics diverged in env {i} ({env.physics.diverged()}) at "
                                  f"t = {env.physics.data.time:.3f} s (d0 = "
                                  f"{env.episode.d0:.3f} S)")
        rewards = self._terms.sum(axis=1)
        term = np.zeros(self.num_envs, dtype=np.bool_)
        trunc = np.zeros(self.num_envs, dtype=np.bool_)
        infos: dict[str, Any] = {}
        done = ((self._ts[:, S.MONITOR.outcome] != S.OUTCOME.running)
                | (self._es[:, EPISODE.fell] > 0.0))
        for i in np.flatnonzero(done):
            env = self.envs[i]
            ep = env.episode
            trunc[i] = ep.truncated
            term[i] = not trunc[i]
            env._last_steps = int(self._steps[i])
            final = env._info(int(self._events[i]))
            final["episode_return"] = ep.episode_return
            infos = self._add_info(infos, {"final_obs": obs[i].copy(), "final_info": final}, i)
            obs[i], _ = env.reset()
            self._point(i)
        return obs, rewards, term, trunc, infos

    def _check_open(self, what: str) -> None:
        # The compiled step reads each leg's MuJoCo data through raw addresses: after close
        # they point at freed memory (a step there was a segmentation fault).
        if self.closed:
            raise RuntimeError(f"{what}() on a closed SteppingVectorEnv; make a new one")

    def _checked_actions(self, actions: Any) -> np.ndarray:
        n = self.num_envs
        want = f"actions must be {n} finite numbers, shape ({n}, 1)"
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{want}; got {actions!r:.80}") from None
        if a.size != n or a.ndim > 2 or (a.ndim == 2 and a.shape[1] != 1):
            raise ValueError(f"{want}; got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{want}; got {a.reshape(-1).tolist()}")
        return a.reshape(n, 1)

    def close_extras(self, **kwargs: Any) -> None:
        self._ready = False
        for env in self.envs:
            env.close()

    @property
    def physics_steps_last(self) -> np.ndarray:
        """Physics steps each leg took in the last `step` (float64, (num_envs,))."""
        return self._steps


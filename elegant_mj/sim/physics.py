"""The leg on its treadmill as a dm_control `Physics`, with named helpers and index maps.

The batch runner and the dm_control environment both use this class: one model, one set of
sensor addresses, one reset sequence.
"""

from __future__ import annotations

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco.wrapper import MjModel

from elegant_mj.config import Config
from elegant_mj.sim import sensing as S
from elegant_mj.sim.kernel import Leg
from elegant_mj.sim.model import FIRST_OBSTACLE_LOCAL_M, XML_UNIT, Obstacle, build_model
from elegant_mj.sim.native import MJ_STEP, profiling_timer


class LegPhysics(dm_mujoco.Physics):
    """dm_control Physics of the leg scene. Build it with `LegPhysics.build(cfg)`."""

    cfg: Config
    obstacles: list[Obstacle]
    stride_m: float
    idx: np.ndarray
    tp: np.ndarray

    @classmethod
    def build(cls, cfg: Config, obstacles: list[Obstacle] | None = None,
              stride_m: float = 1.0, belt_end_m: float | None = None) -> LegPhysics:
        if obstacles is None:
            obstacles = [Obstacle(cfg.trial.scale)]
        physics = cls.from_model(MjModel(build_model(cfg, obstacles, belt_end_m)))
        physics.configure(cfg, obstacles, stride_m)
        return physics

    def configure(self, cfg: Config, obstacles: list[Obstacle], stride_m: float) -> None:
        """Build the index maps into sensordata and the trial parameters, once."""
        profiling_timer(False)  # a fifth of every step's cost, for figures nothing reads
        self.cfg = cfg
        self.obstacles = list(obstacles)
        m = self.model.ptr
        adr = {m.sensor(i).name: int(m.sensor_adr[i]) for i in range(m.nsensor)}
        idx = np.zeros(S.SENSOR.obs0 + 2 * len(obstacles), dtype=np.int64)
        idx[S.SENSOR.q] = adr["hip_q"]
        idx[S.SENSOR.qdot] = adr["hip_qdot"]
        idx[S.SENSOR.foot_z] = adr["foot_pos"] + 2
        idx[S.SENSOR.belt_x] = adr["belt_x"]
        idx[S.SENSOR.belt_v] = adr["belt_v"]
        idx[S.SENSOR.range] = adr["range"]
        idx[S.SENSOR.foot_belt] = adr["foot_belt"]
        idx[S.SENSOR.n_obs] = len(obstacles)
        for j in range(len(obstacles)):
            idx[S.SENSOR.obs0 + 2 * j] = adr[f"foot_obstacle{j}"]
            idx[S.SENSOR.obs0 + 2 * j + 1] = adr[f"shank_obstacle{j}"]
        self.idx = idx
        self.muscle_id = m.actuator("muscle").id
        self.belt_id = m.actuator("belt_drive").id
        self.belt_qpos = int(m.jnt_qposadr[m.joint("belt").id])
        self.hip_qpos = int(m.jnt_qposadr[m.joint("hip").id])
        self.knee_qpos = int(m.jnt_qposadr[m.joint("knee").id])
        k = cfg.model.unit_length / XML_UNIT
        if obstacles:
            g0 = m.geom("obstacle0")
            self.near_local_m = float(m.geom_pos[g0.id][0] - m.geom_size[g0.id][0])
            gl = m.geom(f"obstacle{len(obstacles) - 1}")
            self.far_local_m = float(m.geom_pos[gl.id][0] + m.geom_size[gl.id][0])
        else:
            self.near_local_m = FIRST_OBSTACLE_LOCAL_M * k + 1e3
            self.far_local_m = self.near_local_m
        eye = m.site("eye").id
        self.range_offset_m = float(m.site_pos[eye][0])
        self.unit_m = cfg.model.unit_length
        self.set_stride(stride_m)

    def set_stride(self, stride_m: float) -> None:
        cfg = self.cfg
        self.stride_m = float(stride_m)
        tp = np.zeros(S.N_TP)
        tp[S.TRIAL_PARAM.dt] = cfg.model.timestep
        tp[S.TRIAL_PARAM.period] = cfg.controller.period
        tp[S.TRIAL_PARAM.stride_m] = self.stride_m
        tp[S.TRIAL_PARAM.near_local_m] = self.near_local_m
        tp[S.TRIAL_PARAM.far_local_m] = self.far_local_m
        tp[S.TRIAL_PARAM.belt_speed_m] = cfg.model.belt_speed * cfg.model.unit_length
        tp[S.TRIAL_PARAM.debounce] = cfg.trial.debounce
        tp[S.TRIAL_PARAM.timeout_s] = cfg.trial.timeout_cycles * cfg.controller.period
        tp[S.TRIAL_PARAM.stall_s] = cfg.trial.stall_cycles * cfg.controller.period
        tp[S.TRIAL_PARAM.top_nz] = 0.7
        self.tp = tp

    # ---- reset -----------------------------------------------------------------------------
    def place_obstacle(self, d0_strides: float) -> None:
        """Put the first obstacle's near face d0 strides ahead of the foot, foot down."""
        if self.obstacles:
            self.data.qpos[self.belt_qpos] = d0_strides * self.stride_m - self.near_local_m
        else:
            self.data.qpos[self.belt_qpos] = 0.0
        self.data.qpos[self.hip_qpos] = 0.0
        self.data.qpos[self.knee_qpos] = 0.0
        self.data.qvel[:] = 0.0
        self.data.act[:] = 0.0
        self.data.ctrl[:] = 0.0

    def reset_trial(self, d0_strides: float) -> None:
        """The same sequence as dm_control's `reset_context` around `initialize_episode`."""
        self.reset()
        self.place_obstacle(d0_strides)
        self.after_reset()

    def leg(self) -> Leg:
        """The model, data and index maps as the compiled loop takes them (`kernel.run_trial`)."""
        d = self.data.ptr
        return Leg(MJ_STEP, self.model.ptr._address, d._address, d.sensordata, d.ctrl,
                   d.act_dot, d.qpos, d.qvel, d.act, self.idx, self.tp, self.muscle_id,
                   self.belt_id, self.knee_qpos)

    # ---- named helpers (the environment's obstacle force; the rangefinder, for tests) ------
    def range(self) -> float:
        """Rangefinder reading, m; -1 when nothing is in sight (sensor `range`)."""
        return float(self.data.sensordata[self.idx[S.SENSOR.range]])

    def obstacle_contact(self) -> tuple[bool, float]:
        """(any foot or shank contact with an obstacle, total normal force in N)."""
        found, force = S.obstacle_contact(self.data.sensordata, self.idx)
        return bool(found), float(force)

    def belt_position(self) -> float:
        """Belt slide position, m (sensor `belt_x`)."""
        return float(self.data.sensordata[self.idx[S.SENSOR.belt_x]])

    def diverged(self) -> str | None:
        """Name of the first MuJoCo instability warning raised so far, or None."""
        import mujoco

        for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQPOS):
            if self.data.ptr.warning[int(w)].number > 0:
                return w.name
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "non-finite state"
        return None

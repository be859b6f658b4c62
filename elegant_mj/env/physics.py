"""`LegPhysics` with what the environments need: cached views, the action's range, the
observations' physical bounds, and pickling that keeps the index maps."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.sim import sensing as S
from elegant_mj.sim.model import Obstacle
from elegant_mj.sim.physics import LegPhysics

OBSERVATION_KEYS = ("range", "foot_height", "hip_angle", "hip_velocity", "flex", "foot_down",
                    "obstacle_force", "reflex")
HIP_ANGLE_RANGE = math.pi / 2
"""rad: the hip-angle reading saturates at +-pi/2 (thigh horizontal), an encoder's stated
range. The joint range [0, 1.3] is a soft limit that q passes when the muscle drives the hip
into it at speed (1.47 rad under Lift 20 at scale 1.5), so it cannot be the bound; nothing
short of a horizontal thigh is a physical stop."""
HEIGHT_MARGIN_M = 1e-3
"""m beyond the leg's reach that the foot-height bound allows (rounding, contact softness)."""
HIP_VELOCITY_RANGE = 100.0
"""rad/s: the hip-velocity reading saturates here, like a real encoder's rate range. The
policies of docs/ENV.md stay below about 20 rad/s, so the clip is never reached in practice."""
OBSTACLE_FORCE_RANGE = 1000.0
"""N: the obstacle-force reading saturates here (a load cell's range); steady contact is below
10 N."""
SENSOR_RANGES = (HIP_ANGLE_RANGE, HIP_VELOCITY_RANGE, OBSTACLE_FORCE_RANGE)


class ElegantPhysics(LegPhysics):
    """`LegPhysics` with the few helpers the tasks need to act.

    The per-step helpers work on cached views of MjData's arrays: dm_control's wrapper builds
    a new view on every attribute access, which would cost more than the task's own work.
    """

    def configure(self, cfg: Config, obstacles: list[Obstacle], stride_m: float) -> None:
        super().configure(cfg, obstacles, stride_m)
        self.bind_views()
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None

    def bind_views(self) -> None:
        """(Re)bind the cached views; the tasks call this at every reset."""
        d = self.data
        self.sd = d.sensordata
        self.ctrl = d.ctrl
        self.act = d.act
        self.act_dot = d.act_dot

    # dm_control pickles only MjData (`Physics.__getstate__`): the index maps and trial
    # parameters that `configure` derives from the configuration are rebuilt from it, and
    # `legacy_step` (set by the Environment; a copy would fall back to the split legacy step
    # and drift from the original) is carried over.
    def __getstate__(self) -> Any:
        return (super().__getstate__(), self.cfg, self.obstacles, self.stride_m,
                self.legacy_step)

    def __setstate__(self, state: Any) -> None:
        data, cfg, obstacles, stride_m, legacy_step = state
        super().__setstate__(data)
        self.legacy_step = legacy_step
        self.configure(cfg, obstacles, stride_m)

    def lift_range(self) -> tuple[float, float]:
        """The muscle's ctrlrange: the bounds of Lift."""
        lo, hi = self.model.actuator_ctrlrange[self.muscle_id]
        return float(lo), float(hi)

    def set_lift(self, lift: float) -> None:
        """Muscle command (ctrl of actuator `muscle`); MuJoCo clamps it to the ctrlrange."""
        self.ctrl[self.muscle_id] = lift

    def gate_belt(self, down: float) -> None:
        """Belt speed command from the monitor's stance flag: toward the leg in swing, 0 in
        stance (`sensing.belt_command`)."""
        self.ctrl[self.belt_id] = S.belt_command(down, self.tp)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of each observation, in OBSERVATION_KEYS order, from the model.

        range: -1 (nothing in sight) to the farthest start plus one stride; foot height: the
        hip's height over the belt -/+ the leg's reach (hip to foot site, leg straight);
        flex: the activation range; stance and reflex: their codes; hip angle, hip velocity
        and obstacle force: their sensor ranges (the readings saturate there; the physics
        has no bound of its own: the joint limit is soft).
        """
        if self._bounds is not None:
            return self._bounds[0].copy(), self._bounds[1].copy()
        m = self.model.ptr
        # Forward kinematics of the straight leg on a scratch copy: self's state is untouched.
        import mujoco

        scratch = mujoco.MjData(m)
        mujoco.mj_forward(m, scratch)
        hip = scratch.xpos[m.joint("hip").bodyid[0]]
        foot = scratch.site_xpos[m.site("foot").id]
        # The hip is fixed in the world and `foot_pos` is the foot site's world z, so the foot
        # stays within the leg's reach of the hip's height whatever the joints do.
        reach = float(np.linalg.norm(hip - foot))
        hip_z = float(hip[2])
        act_lo, act_hi = (float(x) for x in m.actuator_actrange[self.muscle_id])
        far_m = (self.cfg.trial.d0_max + 1.0) * self.stride_m
        q, v, f = SENSOR_RANGES
        low = np.array([-1.0, hip_z - reach - HEIGHT_MARGIN_M, -q, -v, act_lo, 0.0, 0.0, 0.0])
        high = np.array([far_m, hip_z + reach + HEIGHT_MARGIN_M, q, v, act_hi, 1.0, f, 2.0])
        self._bounds = (low, high)
        return low.copy(), high.copy()

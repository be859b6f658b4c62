"""Model builder: the scene of `models/` plus obstacle boxes and their contact sensors.

The XML in `models/` is written for one paper unit u = 0.05 m. The builder applies the
configuration (time step, muscle time constant, servo gains, belt limits) and, if
`unit_length` differs, scales the geometry: lengths by k, masses by k^3, servo gains by k^5
(inertia) and belt force by k^4 (geometric similarity; gravity is left at 9.81).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from elegant_mj.config import Config
from elegant_mj.config.declare import SCALE
from elegant_mj.files import write_text_atomic
from elegant_mj.models import models_dir

if TYPE_CHECKING:  # MuJoCo is imported where a model is built: the kinematic world never is
    import mujoco

MODELS_DIR = models_dir()
SCENE_XML = MODELS_DIR / "scene.xml"
XML_UNIT = 0.05
"""Metres per paper unit that the XML files are written in."""

OBSTACLE_WIDTH_U = 0.2
OBSTACLE_HEIGHT_U = 1.0
OBSTACLE_DEPTH_M = 0.08
FIRST_OBSTACLE_LOCAL_M = 1.0
"""Belt-frame x of the first obstacle's near face, m (before unit scaling)."""


@functools.cache
def _con_data() -> int:
    """Contact-sensor data: found, force (3, contact frame, normal first), dist, normal (3)."""
    import mujoco

    f = mujoco.mjtConDataField
    bits = 0
    for x in (f.mjCONDATA_FOUND, f.mjCONDATA_FORCE, f.mjCONDATA_DIST, f.mjCONDATA_NORMAL):
        bits |= 1 << int(x)
    return bits


REDUCE_NETFORCE = 3
REDUCE_MINDIST = 1


@dataclass(frozen=True)
class Obstacle:
    """A box fixed on the belt. `gap_u` is the belt distance from the previous obstacle's far
    face (or, for the first, from the course start) to this one's near face, in u."""

    scale: float
    gap_u: float = 0.0

    @property
    def width_u(self) -> float:
        return OBSTACLE_WIDTH_U * self.scale

    @property
    def height_u(self) -> float:
        return OBSTACLE_HEIGHT_U * self.scale


def _scale_spec(spec: mujoco.MjSpec, k: float) -> None:
    if k == 1.0:
        return
    for body in spec.bodies:
        body.pos = np.asarray(body.pos) * k
        if body.mass:
            body.mass = body.mass * k**3
    for geom in spec.geoms:
        geom.pos = np.asarray(geom.pos) * k
        geom.size = np.asarray(geom.size) * k
        ft = np.asarray(geom.fromto)
        if np.all(np.isfinite(ft)):
            geom.fromto = ft * k
        if geom.mass and geom.mass > 0:
            geom.mass = geom.mass * k**3
    for site in spec.sites:
        site.pos = np.asarray(site.pos) * k
        site.size = np.asarray(site.size) * k


def build_spec(cfg: Config, obstacles: list[Obstacle] | None = None,
               belt_end_m: float | None = None) -> mujoco.MjSpec:
    """The scene with `obstacles` (default: one of `cfg.trial.scale`) and all sensors.

    `belt_end_m` lengthens the belt to reach that belt-frame x, m (for courses, whose far end
    passes under the leg; the default belt covers one obstacle's trial). It also turns off
    MuJoCo's midphase (the belt body's precomputed bounding-volume tree), so that obstacle
    boxes can be moved and resized through the model's fields, trial after trial
    (`elegant_mj.sim.course`); the broadphase still prunes by each geom's own bounds."""
    import mujoco

    if obstacles is None:
        obstacles = [Obstacle(cfg.trial.scale)]
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    m = cfg.model
    k = m.unit_length / XML_UNIT
    _scale_spec(spec, k)
    spec.option.timestep = m.timestep

    muscle = spec.actuator("muscle")
    kp = m.servo_kp * k**5
    kv = m.servo_kv * k**5
    muscle.dynprm[0] = m.tau_flex
    muscle.gainprm[0] = kp
    # force = kp act - kp preload - kp q - kv qdot: the servo set-point is Flex - preload.
    muscle.biasprm[0] = -kp * m.stance_preload
    muscle.biasprm[1] = -kp
    muscle.biasprm[2] = -kv
    # Saturate at 0.4 rad of servo error: strong, but not a rigid kinematic drive.
    muscle.forcerange = np.array([-0.4 * kp, 0.4 * kp])

    belt_v = m.belt_speed * m.unit_length
    drive = spec.actuator("belt_drive")
    flim = m.belt_force_limit * k**4
    drive.forcerange = np.array([-flim, flim])
    drive.ctrlrange = np.array([-2.0 * belt_v - 1e-6, 2.0 * belt_v + 1e-6])

    belt = spec.body("belt")
    if belt_end_m is not None:
        g = spec.geom("belt")
        start = float(g.pos[0] - g.size[0])
        end = max(float(g.pos[0] + g.size[0]), belt_end_m)
        g.size = np.array([(end - start) / 2, g.size[1], g.size[2]])
        g.pos = np.array([(end + start) / 2, g.pos[1], g.pos[2]])
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
    x = FIRST_OBSTACLE_LOCAL_M * k
    for i, ob in enumerate(obstacles):
        if not math.isfinite(ob.scale) or ob.scale not in SCALE:
            raise ValueError(f"obstacle scale {ob.scale} is outside {SCALE}")
        x += ob.gap_u * m.unit_length if i else 0.0
        w = ob.width_u * m.unit_length
        h = ob.height_u * m.unit_length
        belt.add_geom(
            default=spec.find_default("obstacle"), name=f"obstacle{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX, size=[w / 2, OBSTACLE_DEPTH_M * k / 2, h / 2],
            pos=[x + w / 2, 0.0, h / 2])
        x += w

    def contact_sensor(name: str, geom: str, other: str, reduce: int) -> None:
        s = spec.add_sensor()
        s.name = name
        s.type = mujoco.mjtSensor.mjSENS_CONTACT
        s.objtype = mujoco.mjtObj.mjOBJ_GEOM
        s.objname = geom
        s.reftype = mujoco.mjtObj.mjOBJ_GEOM
        s.refname = other
        s.intprm[0] = _con_data()
        s.intprm[1] = reduce
        s.intprm[2] = 1

    contact_sensor("foot_belt", "foot", "belt", REDUCE_MINDIST)
    for i in range(len(obstacles)):
        contact_sensor(f"foot_obstacle{i}", "foot", f"obstacle{i}", REDUCE_NETFORCE)
        contact_sensor(f"shank_obstacle{i}", "shank", f"obstacle{i}", REDUCE_NETFORCE)
    return spec


def build_model(cfg: Config, obstacles: list[Obstacle] | None = None,
                belt_end_m: float | None = None) -> mujoco.MjModel:
    return build_spec(cfg, obstacles, belt_end_m).compile()


def scene_xml(cfg: Config, obstacles: list[Obstacle] | None = None) -> str:
    """The compiled scene as one standalone MJCF document."""
    spec = build_spec(cfg, obstacles)
    spec.compile()
    return spec.to_xml()


def export_xml(cfg: Config, path: str | Path, obstacles: list[Obstacle] | None = None) -> None:
    """Write the compiled scene as one standalone MJCF file."""
    write_text_atomic(path, scene_xml(cfg, obstacles))

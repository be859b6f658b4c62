"""The 3D scene: entities in the leg's own frames, read from the compiled MuJoCo model.

Foxglove's idiom: every drawn body is a `SceneEntity` in the frame of the MuJoCo body that
carries it (`thigh`, `shank`, `belt`, or `world` for the fixed pelvis), `frame_locked`, at its
MJCF size; `/tf` moves the frames every logged frame, and `/scene` is sent only when something
the entities show changes (see `SceneStates`). Capsules are drawn as a cylinder of the capsule's
length with a sphere at each end (Foxglove has no capsule primitive): MuJoCo keeps a capsule's
radius in `geom_size[0]` and its half-length in `geom_size[1]`.

Frames (`/tf`, see `encode.TF_TRANSFORMS`): world -> thigh (the hip joint, rotating about -y by
q), thigh -> shank (the knee), shank -> foot (the foot site), world -> belt (sliding by belt_x),
world -> range_hit (the rangefinder's hit point on the obstacle, at the eye when nothing is in
sight).

State shown by colour and markers: the foot turns green in stance and a translucent green
`stance` sphere (`STANCE_MARKER_U` across, in frame `foot`) marks it, since the foot itself is
only 4 mm across; an obstacle turns yellow while the foot or shank touches it; the `range`
line is the rangefinder's line of sight and the `range_hit` sphere its reading, shown only
while something is in sight.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from elegant_mj.config import Config
from elegant_mj.logs.wire import padded_varint_bytes
from elegant_mj.sim import kernel as K
from elegant_mj.sim.model import build_model

TOUCHED_RGBA = (1.0, 0.82, 0.1, 1.0)
STANCE_RGBA = (0.25, 0.75, 0.35, 1.0)
STANCE_MARKER_RGBA = (0.25, 0.75, 0.35, 0.45)
RAY_RGBA = (0.2, 0.6, 1.0, 0.8)
SIGHT_RGBA = (0.2, 0.6, 1.0, 0.25)
STANCE_MARKER_U = 0.3
"""Diameter of the stance marker, u (15 mm at the default unit)."""
HIT_MARKER_U = 0.12
"""Diameter of the range reading's marker, u."""
SIGHT_LENGTH_U = 12.0
"""Drawn length of the rangefinder's line of sight, u (the camera shows about 12 u)."""
LINE_WIDTH_U = 0.03
FRAMED_BODIES = ("thigh", "shank", "belt")
"""Bodies with a frame of their own in /tf; geoms of other bodies are drawn in `world`."""


@dataclass(frozen=True)
class Shape:
    """One primitive in its entity's frame: `kind` is "cube", "cylinder", "sphere" or "line"
    (a line from `pos` along the frame's x axis by `size[0]`)."""

    kind: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    """Foxglove order: x, y, z, w."""
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Entity:
    id: str
    frame: str
    shapes: tuple[Shape, ...]
    rgba: tuple[float, float, float, float]


_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _fox_quat(q: np.ndarray) -> tuple[float, float, float, float]:
    """MuJoCo (w, x, y, z) to Foxglove (x, y, z, w)."""
    return float(q[1]), float(q[2]), float(q[3]), float(q[0])


def _geom_shapes(m: mujoco.MjModel, j: int, pos: np.ndarray, quat: np.ndarray) -> list[Shape]:
    """The primitives of geom j at pose (pos, MuJoCo quat) in its entity's frame."""
    size = m.geom_size[j]
    p = tuple(map(float, pos))
    q = _fox_quat(quat)
    t = mujoco.mjtGeom(int(m.geom_type[j]))
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return [Shape("cube", p, q, tuple(2.0 * float(s) for s in size))]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        d = 2.0 * float(size[0])
        return [Shape("sphere", p, q, (d, d, d))]
    if t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        r, half = float(size[0]), float(size[1])
        out = [Shape("cylinder", p, q, (2 * r, 2 * r, 2 * half))]
        if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, quat)
            axis = rot.reshape(3, 3)[:, 2]
            for sign in (-1.0, 1.0):
                c = tuple(float(v) for v in pos + sign * half * axis)
                out.append(Shape("sphere", c, q, (2 * r, 2 * r, 2 * r)))
        return out
    raise ValueError(f"geom {m.geom(j).name!r} has type {t}, which the scene cannot draw")


def _hinge_about_minus_y(m: mujoco.MjModel, joint: str) -> None:
    if not np.allclose(m.joint(joint).axis, (0.0, -1.0, 0.0)):
        raise ValueError(f"joint {joint} must turn about -y for the planar /tf encoding")


@dataclass(frozen=True)
class LegGeometry:
    """What /tf and /scene need from the compiled model (unit scaling applied)."""

    hip: tuple[float, float, float]
    """Thigh frame origin (the hip joint) in world."""
    knee: tuple[float, float, float]
    """Shank frame origin (the knee) in the thigh frame."""
    foot: tuple[float, float, float]
    """The foot site in the shank frame."""
    belt: tuple[float, float, float]
    """Belt frame origin in world at belt_x = 0."""
    eye: tuple[float, float, float]
    """The rangefinder's site in world; it looks along +x."""
    unit_m: float
    entities: tuple[Entity, ...]
    obstacles: tuple[tuple[str, float, float], ...]
    """(entity id, near x, far x) of each obstacle, in the belt frame."""
    hidden: tuple[str, ...] = ()
    """Entity ids every /scene deletes: a course's parked boxes, which an earlier trial of the
    same log may have drawn (a SceneUpdate replaces entities by id, it does not drop the rest)."""

    @classmethod
    def from_model(cls, m: mujoco.MjModel, unit_m: float) -> LegGeometry:
        for joint in ("hip", "knee"):
            _hinge_about_minus_y(m, joint)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)  # qpos0: every joint at 0
        ents: list[Entity] = []
        obstacles = []
        for j in range(m.ngeom):
            name = m.geom(j).name or f"geom{j}"
            body = m.body(int(m.geom_bodyid[j])).name
            if body in FRAMED_BODIES:
                frame, pos, quat = body, m.geom_pos[j].copy(), m.geom_quat[j].copy()
            else:
                quat = np.zeros(4)
                mujoco.mju_mat2Quat(quat, d.geom_xmat[j])
                frame, pos = "world", d.geom_xpos[j].copy()
            rgba = tuple(float(x) for x in m.geom_rgba[j])
            ents.append(Entity(name, frame, tuple(_geom_shapes(m, j, pos, quat)), rgba))
            if name.startswith("obstacle"):
                half = float(m.geom_size[j][0])
                obstacles.append((name, float(pos[0]) - half, float(pos[0]) + half))
        eye = tuple(float(x) for x in d.site("eye").xpos)
        if not np.allclose(d.site("eye").xmat.reshape(3, 3)[:, 2], (1.0, 0.0, 0.0)):
            raise ValueError("the rangefinder must look along +x")
        dm = unit_m
        ents.append(Entity("stance", "foot", (Shape("sphere", (0.0, 0.0, 0.0), _IDENTITY,
                                                    (STANCE_MARKER_U * dm,) * 3),),
                           STANCE_MARKER_RGBA))
        ents.append(Entity("range", "world", (Shape("line", eye, _IDENTITY,
                                                    (SIGHT_LENGTH_U * dm, 0.0, 0.0)),),
                           SIGHT_RGBA))
        ents.append(Entity("range_hit", "range_hit", (Shape("sphere", (0.0, 0.0, 0.0),
                                                            _IDENTITY, (HIT_MARKER_U * dm,) * 3),),
                           RAY_RGBA))
        return cls(hip=tuple(float(x) for x in d.body("thigh").xpos),
                   knee=tuple(float(x) for x in m.body("shank").pos),
                   foot=tuple(float(x) for x in m.site("foot").pos),
                   belt=tuple(float(x) for x in d.body("belt").xpos),
                   eye=eye, unit_m=unit_m, entities=tuple(ents), obstacles=tuple(obstacles))

    @classmethod
    def from_config(cls, cfg: Config, obstacles: list[Any] | None = None) -> LegGeometry:
        """The scene of `cfg` with `obstacles` (default: one of `trial.scale`)."""
        return cls.from_model(build_model(cfg, obstacles), cfg.model.unit_length)

    @classmethod
    def for_course(cls, cfg: Config, stride_m: float) -> LegGeometry:
        """The course model's scene (`course.max_obstacles` boxes on the lengthened belt, as
        `TrialRunner` builds it), each box where it was built: `with_course` then places them
        for one trial."""
        from elegant_mj.sim import course as C
        from elegant_mj.sim.model import Obstacle

        boxes = [Obstacle(0.2, gap_u=1.0)] * cfg.course.max_obstacles
        m = build_model(cfg, boxes, belt_end_m=C.belt_end_m(cfg, stride_m))
        return cls.from_model(m, cfg.model.unit_length)

    def with_course(self, cfg: Config, course: Any, stride_m: float) -> LegGeometry:
        """This scene (of `for_course`) with its boxes where `course` puts them
        (`sim.course.boxes`) and the unused ones hidden: one trial of a course run."""
        from elegant_mj.sim import course as C

        boxes = [e for e in self.entities if e.id.startswith("obstacle")]
        drawn, spans, hidden = [], [], []
        for e, (half, pos, on) in zip(boxes, C.boxes(cfg, course, stride_m, len(boxes)),
                                      strict=True):
            if not on:
                hidden.append(e.id)
                continue
            shape = Shape("cube", tuple(float(v) for v in pos), _IDENTITY,
                          tuple(2.0 * float(v) for v in half))
            drawn.append(Entity(e.id, e.frame, (shape,), e.rgba))
            spans.append((e.id, float(pos[0] - half[0]), float(pos[0] + half[0])))
        rest = [e for e in self.entities if not e.id.startswith("obstacle")]
        return dataclasses.replace(self, entities=(*rest, *drawn), obstacles=tuple(spans),
                                   hidden=tuple(hidden))

    @classmethod
    def from_physics(cls, physics: Any) -> LegGeometry:
        """From a `LegPhysics` (or any dm_control Physics of this scene)."""
        return cls.from_model(physics.model.ptr, physics.cfg.model.unit_length)


# ---- what the scene shows, frame by frame -------------------------------------------------------
def foot_x(geom: LegGeometry, frames: np.ndarray) -> np.ndarray:
    """World x of the foot site: hinges about -y turn local -z toward +x."""
    q = frames[:, K.FRAME.q]
    a2 = q + frames[:, K.FRAME.knee]
    return (geom.hip[0] - geom.knee[2] * np.sin(q) - geom.foot[2] * np.sin(a2)
            + geom.knee[0] * np.cos(q) + geom.foot[0] * np.cos(a2))


def touched_obstacle(geom: LegGeometry, frames: np.ndarray) -> np.ndarray:
    """Index of the obstacle being touched per frame, or -1. The contact sensors report all
    obstacles together, so contact goes to the obstacle nearest the foot."""
    found = frames[:, K.FRAME.obs_found] > 0.5
    out = np.full(len(frames), -1, np.int64)
    if not geom.obstacles or not found.any():  # most trials touch nothing
        return out
    x = (foot_x(geom, frames) - geom.belt[0] - frames[:, K.FRAME.belt_x])[:, None]
    lo = np.array([o[1] for o in geom.obstacles])[None, :]
    hi = np.array([o[2] for o in geom.obstacles])[None, :]
    gap = np.maximum(np.maximum(lo - x, x - hi), 0.0)
    nearest = np.argmin(gap, axis=1)
    out[found] = nearest[found]
    return out


def scene_keys(geom: LegGeometry, frames: np.ndarray) -> np.ndarray:
    """An integer per frame naming what the scene shows: stance, something in sight, and which
    obstacle is touched. /scene is sent where it changes."""
    stance = (frames[:, K.FRAME.down] > 0.5).astype(np.int64)
    sight = (frames[:, K.FRAME.range] >= 0.0).astype(np.int64)
    return stance + 2 * sight + 4 * (touched_obstacle(geom, frames) + 1)


def changes(keys: np.ndarray) -> np.ndarray:
    """Indices of the frames whose key differs from the previous frame's (always frame 0)."""
    if len(keys) == 0:
        return np.zeros(0, np.int64)
    return np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1]]))


# ---- SceneUpdate messages ------------------------------------------------------------------
def _set_pose(pose: Any, s: Shape) -> None:
    pose.position.x, pose.position.y, pose.position.z = s.pos
    o = pose.orientation
    o.x, o.y, o.z, o.w = s.quat


def _set_rgba(c: Any, rgba: tuple[float, ...]) -> None:
    c.r, c.g, c.b, c.a = rgba


def _add_entity(update: SceneUpdate, e: Entity, rgba: tuple[float, ...], unit_m: float) -> None:
    ent = update.entities.add(frame_id=e.frame, id=e.id, frame_locked=True)
    for s in e.shapes:
        if s.kind == "line":
            prim = ent.lines.add(thickness=LINE_WIDTH_U * unit_m)
            _set_pose(prim.pose, Shape(s.kind, (0.0, 0.0, 0.0), _IDENTITY, s.size))
            a, b = prim.points.add(), prim.points.add()
            a.x, a.y, a.z = s.pos
            b.x, b.y, b.z = s.pos[0] + s.size[0], s.pos[1], s.pos[2]
        else:
            prim = {"cube": ent.cubes, "sphere": ent.spheres, "cylinder": ent.cylinders}[
                s.kind].add()
            _set_pose(prim.pose, s)
            prim.size.x, prim.size.y, prim.size.z = s.size
            if s.kind == "cylinder":
                prim.bottom_scale = prim.top_scale = 1.0
        _set_rgba(prim.color, rgba)


_SEC_MARK = 2**34 + 0x5A5A5
_NSEC_MARK = 2**28 + 0x3C3C3
"""Placeholder timestamps, each a 5-byte varint: a scene is serialized once per key with these,
and each message swaps in the real time as padded 5-byte varints (same length, valid
protobuf), because serializing a dozen entities costs tens of microseconds a message."""
_NANOS_TAG = bytes([2 << 3])
"""google.protobuf.Timestamp's `nanos` (field 2, a varint), right after `seconds` (field 1)."""


def _stamp(sec: int, nsec: int) -> bytes:
    """A Timestamp's fields as every scene entity carries them: seconds, then nanos."""
    return padded_varint_bytes(sec) + _NANOS_TAG + padded_varint_bytes(nsec)


@functools.lru_cache(maxsize=16)
def _templates(geom: LegGeometry) -> dict[int, list[bytes]]:
    """The serialized scene of each key seen so far, per geometry (frozen, so hashable), cut
    at its timestamps: shared by every log of the process on that geometry, since a template
    costs about 0.16 ms and a log of short runs would build each again. A course trial has
    its own geometry."""
    return {}


class SceneStates:
    """The /scene message of each scene key, built once and stamped per use. Every message
    holds the whole scene (and deletes the markers that are off), so that the latest /scene
    alone is right after a seek: Foxglove and Lichtblick replay only the last message of a
    topic when playback jumps."""

    def __init__(self, geom: LegGeometry) -> None:
        self.geom = geom
        self._cache = _templates(geom)

    def build(self, key: int, time_ns: int = 0) -> SceneUpdate:
        """The SceneUpdate of `key` (see `scene_keys`), every entity stamped `time_ns`."""
        stance, sight, touched = bool(key & 1), bool(key & 2), key // 4 - 1
        touched_id = self.geom.obstacles[touched][0] if touched >= 0 else None
        update = SceneUpdate()
        for hidden in self.geom.hidden:
            update.deletions.add(type=SceneEntityDeletion.MATCHING_ID, id=hidden)
        for e in self.geom.entities:
            on = {"stance": stance, "range_hit": sight}.get(e.id, True)
            if not on:
                update.deletions.add(type=SceneEntityDeletion.MATCHING_ID, id=e.id)
                continue
            rgba = e.rgba
            if e.id == "foot" and stance:
                rgba = STANCE_RGBA
            elif e.id == touched_id:
                rgba = TOUCHED_RGBA
            elif e.id == "range" and sight:
                rgba = RAY_RGBA
            _add_entity(update, e, rgba, self.geom.unit_m)
        sec, nsec = divmod(int(time_ns), 1_000_000_000)
        for item in (*update.entities, *update.deletions):
            item.timestamp.seconds, item.timestamp.nanos = sec, nsec
        return update

    def _template(self, key: int) -> list[bytes]:
        """The key's message cut at each stamp (seconds, the nanos tag, nanos, as placeholders
        in 5-byte varints): the pieces between which `message` puts the real stamp."""
        update = self.build(key)
        for item in (*update.entities, *update.deletions):
            item.timestamp.seconds, item.timestamp.nanos = _SEC_MARK, _NSEC_MARK
        parts = update.SerializeToString().split(_stamp(_SEC_MARK, _NSEC_MARK))
        if len(parts) - 1 != len(update.entities) + len(update.deletions):
            raise ValueError("scene placeholder timestamps are not unique in the encoding")
        return parts

    def message(self, key: int, time_ns: int) -> bytes:
        parts = self._cache.get(key)
        if parts is None:
            parts = self._cache[key] = self._template(key)
        return _stamp(*divmod(int(time_ns), 1_000_000_000)).join(parts)

"""MCAP logs of learning runs and rollouts, for review in Foxglove (docs/FOXGLOVE.md).

One file per run (`<run dir>/log.mcap`), not one per trial: Foxglove opens one file at a time,
and the things worth reviewing span trials (the weights and burst length changing as the errors
stop). Trials are laid end to end on one timeline and marked, so that one trial is easy to find.

Time. Log time is simulation time in nanoseconds, never wall-clock time. Trial k starts at the
first whole second at least `gap_s` (1 s) after trial k-1 ended (trial 1 at 1 s); within a trial
the log time is the trial start plus the simulated time since the trial started.

Topics (all messages of a frame share its log time; a frame is every `log_every`-th physics step,
`log.rate_hz` = 100 Hz by default):
- `/scene` foxglove.SceneUpdate: pelvis, thigh, shank, foot, belt, obstacle(s) and the
  rangefinder ray, posed from the simulation. An obstacle turns yellow while the leg touches it;
  the foot turns green in stance.
- `/tf` foxglove.FrameTransforms: world -> hip -> knee -> foot, and world -> belt.
- `/leg/state` elegant_mj.LegState and `/controller` elegant_mj.ControllerState (protobuf, flat
  numeric fields; units in the channel metadata).
- `/reflex` foxglove.Log, one per pp/pe event, level WARNING, with trial and cycle.
- `/weights` JSON: the weights at the end of each trial as flat fields w00, w01, ...
- `/trial` JSON: {"event": "start"} at the start of each trial, and a summary at its end.
Metadata: `config` (every resolved field), `run` (seed, rates, time layout), `versions`, and at
close `trials` (each trial's start and end). Attachments: config.toml, calibration.json.

Cost. Frames arrive a trial at a time (the closed loop is compiled), so a trial is encoded with
numpy column writes into fixed-layout protobuf templates (`_Wire`) and written as whole chunks
by `mcap_tools.ChunkWriter`, flushed after every trial: `kill -9` loses at most the running
trial. `elegant-mj bench` reports the overhead (`logging_overhead_fraction`).
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.metadata
import json
import math
import os
import platform
import signal
import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from mcap_protobuf.schema import build_file_descriptor_set

from elegant_mj.config import Config, to_dict
from elegant_mj.controllers import layout as L
from elegant_mj.logs.mcap_tools import (
    CHUNK_SIZE,
    LOG_TIME_AT,
    MAGIC,
    MESSAGE_HEADER,
    PUBLISH_TIME_AT,
    Block,
    ChunkWriter,
    LogFileError,
    copy_log,
    message_record,
    signals_deferred,
)
from elegant_mj.sim import kernel as K
from elegant_mj.sim.model import XML_UNIT, build_model

GAP_S = 1.0
"""Simulated seconds of silence between two trials on the log's timeline (at least)."""
TOPICS = ("/scene", "/tf", "/leg/state", "/controller", "/reflex", "/weights", "/trial")
TOUCHED_RGBA = (1.0, 0.82, 0.1, 1.0)
STANCE_RGBA = (0.25, 0.75, 0.35, 1.0)
RAY_RGBA = (0.2, 0.6, 1.0, 0.8)
REFLEX_LONG = {"pp": "paw placement", "pe": "paw extension"}


def log_every_for(cfg: Config) -> int:
    """Physics steps per logged frame for `log.rate_hz` (at least 1)."""
    return max(1, round(1.0 / (cfg.log.rate_hz * cfg.model.timestep)))


# ---- fixed-layout protobuf ------------------------------------------------------------------
def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def padded_varint(values: np.ndarray) -> np.ndarray:
    """Each value (0 <= v < 2**35) as a 5-byte varint, (n, 5) uint8. Protobuf decoders accept
    over-long varints; a fixed width keeps every message of a type the same length."""
    v = np.asarray(values, dtype=np.uint64)
    out = np.empty((len(v), 5), np.uint8)
    for i in range(4):
        out[:, i] = ((v >> np.uint64(7 * i)) & np.uint64(0x7F)) | np.uint64(0x80)
    out[:, 4] = (v >> np.uint64(28)) & np.uint64(0x7F)
    return out


_WT_VARINT, _WT_I64, _WT_LEN, _WT_I32 = 0, 1, 2, 5
_VARINT_TYPES = (FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_INT32,
                 FieldDescriptor.TYPE_UINT32, FieldDescriptor.TYPE_UINT64,
                 FieldDescriptor.TYPE_ENUM)


class _Wire:
    """Protobuf wire bytes of one message in a fixed layout, built field by field against its
    descriptor (so field numbers and types come from the schema, not from this file).

    Fields named with `slot=` vary per frame; `slots` maps them to (byte offset, kind). They are
    written even at their default value, at a fixed width: doubles and sfixed32 as such, bools
    as one byte, varints padded to 5 bytes. Constant doubles at 0 are left out."""

    def __init__(self, descriptor: Descriptor) -> None:
        self.d = descriptor
        self.buf = bytearray()
        self.slots: dict[str, tuple[int, str]] = {}

    def _tag(self, name: str, wire: int, types: tuple[int, ...]) -> FieldDescriptor:
        f = self.d.fields_by_name[name]
        if f.type not in types:
            raise TypeError(f"{self.d.full_name}.{name} has type {f.type}, not {types}")
        self.buf += _varint(f.number << 3 | wire)
        return f

    def _slot(self, slot: str | None, kind: str) -> None:
        if slot is not None:
            if slot in self.slots:
                raise ValueError(f"duplicate slot {slot}")
            self.slots[slot] = (len(self.buf), kind)

    def double(self, name: str, value: float = 0.0, slot: str | None = None) -> None:
        if slot is None and value == 0.0:
            return  # a constant default is left out, as protobuf itself would
        self._tag(name, _WT_I64, (FieldDescriptor.TYPE_DOUBLE,))
        self._slot(slot, "f8")
        self.buf += struct.pack("<d", value)

    def sfixed32(self, name: str, value: int = 0, slot: str | None = None) -> None:
        self._tag(name, _WT_I32, (FieldDescriptor.TYPE_SFIXED32,))
        self._slot(slot, "i4")
        self.buf += struct.pack("<i", value)

    def boolean(self, name: str, value: bool = False, slot: str | None = None) -> None:
        self._tag(name, _WT_VARINT, (FieldDescriptor.TYPE_BOOL,))
        self._slot(slot, "b1")
        self.buf.append(1 if value else 0)

    def varint(self, name: str, value: int = 0, slot: str | None = None) -> None:
        self._tag(name, _WT_VARINT, _VARINT_TYPES)
        self._slot(slot, "v5")
        self.buf += padded_varint(np.array([value]))[0].tobytes()

    def string(self, name: str, value: str) -> None:
        self._tag(name, _WT_LEN, (FieldDescriptor.TYPE_STRING,))
        data = value.encode()
        self.buf += _varint(len(data)) + data

    def message(self, name: str, build: Callable[[_Wire], None]) -> None:
        f = self._tag(name, _WT_LEN, (FieldDescriptor.TYPE_MESSAGE,))
        child = _Wire(f.message_type)
        build(child)
        self.buf += _varint(len(child.buf))
        base = len(self.buf)
        for key, (off, kind) in child.slots.items():
            if key in self.slots:
                raise ValueError(f"duplicate slot {key}")
            self.slots[key] = (base + off, kind)
        self.buf += child.buf


_KIND_FORMAT = {"f8": "<f8", "u8": "<u8", "i4": "<i4", "b1": "u1", "v5": ("u1", (5,))}


class _RowTemplate:
    """Message records of one frame, side by side in one byte row: for each (channel, message)
    a Message record header (sequence 0, times as slots) and the message's `_Wire` bytes.

    `fill(values)` stamps out n rows and writes each slot as one strided column of a structured
    view, so a whole trial costs a few numpy calls per slot rather than a Python loop per
    message."""

    def __init__(self, parts: list[tuple[int, str, _Wire]]) -> None:
        buf = bytearray()
        slots: dict[str, tuple[int, str]] = {}
        self.channels: list[int] = []
        self.offsets: list[int] = []
        for channel, prefix, wire in parts:
            self.channels.append(channel)
            self.offsets.append(len(buf))
            slots[f"{prefix}:log"] = (len(buf) + LOG_TIME_AT, "u8")
            slots[f"{prefix}:pub"] = (len(buf) + PUBLISH_TIME_AT, "u8")
            buf += message_record(channel, 0, bytes(wire.buf))[:MESSAGE_HEADER]
            base = len(buf)
            for key, (off, kind) in wire.slots.items():
                slots[f"{prefix}:{key}"] = (base + off, kind)
            buf += wire.buf
        self.data = np.frombuffer(bytes(buf), np.uint8)
        self.names = list(slots)
        self.dtype = np.dtype({"names": self.names,
                               "formats": [_KIND_FORMAT[slots[k][1]] for k in self.names],
                               "offsets": [slots[k][0] for k in self.names],
                               "itemsize": len(self.data)})

    def fill(self, n: int, values: dict[str, Any]) -> np.ndarray:
        """(n, row length) bytes with every slot set from `values` (arrays of n, or scalars;
        "v5" slots take (n, 5) bytes from `padded_varint`)."""
        rows = np.tile(self.data, (n, 1))
        fields = rows.view(self.dtype).reshape(n)
        for name in self.names:
            fields[name] = values[name]
        return rows


def _timestamp(w: _Wire, prefix: str) -> None:
    w.varint("seconds", 0, slot=f"{prefix}.sec")
    w.varint("nanos", 0, slot=f"{prefix}.nsec")


def _vec3(w: _Wire, xyz: tuple[float, float, float], prefix: str | None = None) -> None:
    for axis, v in zip("xyz", xyz, strict=True):
        w.double(axis, v, slot=f"{prefix}.{axis}" if prefix and axis != "y" else None)


def _quat_y(w: _Wire, prefix: str | None) -> None:
    """A rotation about the y axis (the leg is planar): x = z = 0, y and w per frame."""
    w.double("x", 0.0)
    w.double("y", 0.0, slot=f"{prefix}.qy" if prefix else None)
    w.double("z", 0.0)
    w.double("w", 1.0, slot=f"{prefix}.qw" if prefix else None)


def _rgba(w: _Wire, rgba: tuple[float, ...], prefix: str | None) -> None:
    for ch, v in zip("rgba", rgba, strict=True):
        w.double(ch, v, slot=f"{prefix}.{ch}" if prefix else None)


# ---- custom flat messages ---------------------------------------------------------------------
_D, _I, _B = FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_SFIXED32, FieldDescriptor.TYPE_BOOL
LEG_STATE_FIELDS: tuple[tuple[str, int, str], ...] = (
    ("t", _D, "s since the trial started"), ("trial", _I, "trial index, from 1"),
    ("q", _D, "hip flexion, rad"), ("qdot", _D, "hip angular velocity, rad/s"),
    ("knee", _D, "knee angle, rad (about -2 q)"), ("flex", _D, "muscle activation Flex"),
    ("H", _D, "foot height above the belt, u"), ("foot_z", _D, "foot height, m"),
    ("foot_down", _B, "stance (contact sensors)"), ("belt_x", _D, "belt position, m"),
    ("belt_v", _D, "belt velocity, m/s (negative: toward the leg)"),
    ("range", _D, "rangefinder reading, m (-1: nothing in sight)"),
    ("distance", _D, "foot to the obstacle's near face, S"),
    ("obstacle_contact", _B, "foot or shank touches an obstacle"),
    ("obstacle_force", _D, "obstacle contact normal force, N"),
)
CONTROLLER_FIELDS: tuple[tuple[str, int, str], ...] = (
    ("t", _D, "s since the trial started"), ("trial", _I, "trial index, from 1"),
    ("cycle", _I, "CPG cycle since the trial started, from 0"),
    ("phi", _D, "CPG phase in [0, 1)"), ("lift", _D, "CPG Lift output"),
    ("phase", _D, "CPG Phase pulse output"), ("bl", _D, "burst length, fraction of P"),
    ("dbl", _D, "Delta bl, the BLN's correction"),
    ("cell", _I, "active range cell (-1: none)"),
    ("lift_reflex", _B, "lift reflex armed for this swing"),
    ("pp_active", _B, "paw-placement response active"),
)


def _flat_messages() -> tuple[descriptor_pb2.FileDescriptorProto, dict[str, Any]]:
    """The file descriptor of elegant_mj.LegState and elegant_mj.ControllerState, and classes."""
    fd = descriptor_pb2.FileDescriptorProto(name="elegant_mj/log.proto", package="elegant_mj",
                                            syntax="proto3")
    for name, fields in (("LegState", LEG_STATE_FIELDS), ("ControllerState", CONTROLLER_FIELDS)):
        m = fd.message_type.add(name=name)
        for number, (fname, ftype, _) in enumerate(fields, start=1):
            m.field.add(name=fname, number=number, type=ftype,
                        label=FieldDescriptor.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fd)
    classes = {n: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"elegant_mj.{n}"))
               for n in ("LegState", "ControllerState")}
    return fd, classes


FLAT_FILE, FLAT_CLASSES = _flat_messages()
LegState = FLAT_CLASSES["LegState"]
ControllerState = FLAT_CLASSES["ControllerState"]


def _flat_schema() -> bytes:
    return descriptor_pb2.FileDescriptorSet(file=[FLAT_FILE]).SerializeToString()


def _flat_wire(cls: Any, fields: tuple[tuple[str, int, str], ...]) -> _Wire:
    w = _Wire(cls.DESCRIPTOR)
    for fname, ftype, _ in fields:
        {_D: w.double, _I: w.sfixed32, _B: w.boolean}[ftype](fname, slot=fname)
    return w


# ---- geometry -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Entity:
    """A scene primitive: `shape` in body `body`'s frame at (x, z) = `local`."""

    id: str
    shape: str
    """"cube", "cylinder", "sphere" or "arrow"."""
    body: str
    """"world", "thigh", "shank" or "belt"."""
    local: tuple[float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class LegGeometry:
    """What the scene draws, read from the compiled MuJoCo model (so unit scaling applies)."""

    hip_z: float
    thigh_m: float
    shank_m: float
    unit_m: float
    entities: tuple[Entity, ...]

    @classmethod
    def from_model(cls, m: mujoco.MjModel, unit_m: float) -> LegGeometry:
        def geom(name: str) -> tuple[np.ndarray, tuple[float, float, float], tuple[float, ...]]:
            g = m.geom(name).id
            full = tuple(2 * float(x) for x in m.geom_size[g])
            return m.geom_pos[g], (full[0], full[1], full[2]), tuple(map(float, m.geom_rgba[g]))

        pelvis_z = float(m.body("pelvis").pos[2])
        hip_z = pelvis_z + float(m.body("thigh").pos[2])
        belt = m.body("belt").pos
        ents: list[Entity] = []
        pos, size, rgba = geom("pelvis")
        ents.append(Entity("pelvis", "cube", "world", (float(pos[0]), pelvis_z + float(pos[2])),
                           size, rgba))
        for name in ("thigh", "shank"):
            pos, (d, _, half2), rgba = geom(name)  # capsule: radius, half-length
            ents.append(Entity(name, "cylinder", name, (float(pos[0]), float(pos[2])),
                               (d, d, half2 + d), rgba))
        pos, (d, _, _), rgba = geom("foot")
        ents.append(Entity("foot", "sphere", "shank", (float(pos[0]), float(pos[2])),
                           (d, d, d), rgba))
        for j in range(m.ngeom):
            name = m.geom(j).name
            if name == "belt" or name.startswith("obstacle"):
                pos, size, rgba = geom(name)
                ents.append(Entity(name, "cube", "belt", (float(belt[0] + pos[0]),
                                                          float(belt[2] + pos[2])), size, rgba))
        eye = m.site("eye").pos
        k = unit_m / XML_UNIT
        ents.append(Entity("range", "arrow", "world", (float(eye[0]), float(eye[2])),
                           (0.0, 0.002 * k, 0.005 * k), RAY_RGBA))
        return cls(hip_z, float(-m.body("shank").pos[2]), float(-m.site("foot").pos[2]), unit_m,
                   tuple(ents))

    @classmethod
    def from_config(cls, cfg: Config, obstacles: list[Any] | None = None) -> LegGeometry:
        """The scene of `cfg` with `obstacles` (default: one of `trial.scale`)."""
        return cls.from_model(build_model(cfg, obstacles), cfg.model.unit_length)

    @classmethod
    def from_physics(cls, physics: Any) -> LegGeometry:
        """From a `LegPhysics` (or any dm_control Physics of this scene)."""
        return cls.from_model(physics.model.ptr, physics.cfg.model.unit_length)

    def obstacles(self) -> list[Entity]:
        return [e for e in self.entities if e.id.startswith("obstacle")]


def _body_poses(geom: LegGeometry, frames: np.ndarray) -> dict[str, tuple[Any, ...]]:
    """(origin x, origin z, cos a, sin a, quaternion y, quaternion w) of each body per frame,
    a being its rotation about -y (the hinge axes are 0 -1 0)."""
    q = frames[:, K.F_Q]
    a2 = q + frames[:, K.F_KNEE]
    n = len(frames)
    zero, one = np.zeros(n), np.ones(n)
    c1, s1 = np.cos(q), np.sin(q)
    return {
        "world": (zero, zero, one, zero, zero, one),
        "thigh": (zero, np.full(n, geom.hip_z), c1, s1, -np.sin(q / 2), np.cos(q / 2)),
        "shank": (geom.thigh_m * s1, geom.hip_z - geom.thigh_m * c1, np.cos(a2), np.sin(a2),
                  -np.sin(a2 / 2), np.cos(a2 / 2)),
        "belt": (frames[:, K.F_BELT_X], zero, one, zero, zero, one),
    }


def _place(pose: tuple[Any, ...], local: tuple[float, float]) -> tuple[Any, Any, Any, Any]:
    """World (x, z, quaternion y, quaternion w) of a point at `local` in a body at `pose`."""
    ox, oz, c, s, qy, qw = pose
    lx, lz = local
    # Rotation about -y by a: x' = x cos a - z sin a, z' = x sin a + z cos a.
    return ox + lx * c - lz * s, oz + lx * s + lz * c, qy, qw


# ---- templates --------------------------------------------------------------------------------
_SHAPE_FIELD = {"cube": "cubes", "cylinder": "cylinders", "sphere": "spheres", "arrow": "arrows"}


def _moves(e: Entity) -> bool:
    return e.body != "world"


def _rotates(e: Entity) -> bool:
    return e.body in ("thigh", "shank")


def _recolours(e: Entity) -> bool:
    return e.id == "foot" or e.id.startswith("obstacle") or e.shape == "arrow"


def _pose(w: _Wire, e: Entity) -> None:
    w.message("position", partial(_vec3, xyz=(e.local[0], 0.0, e.local[1]),
                                  prefix=e.id if _moves(e) else None))
    w.message("orientation", partial(_quat_y, prefix=e.id if _rotates(e) else None))


def _primitive(w: _Wire, e: Entity) -> None:
    w.message("pose", partial(_pose, e=e))
    if e.shape == "arrow":
        w.double("shaft_length", 0.0, slot=f"{e.id}.shaft")
        w.double("shaft_diameter", e.size[1])
        w.double("head_length", 0.0, slot=f"{e.id}.head")
        w.double("head_diameter", 2.5 * e.size[1])
    else:
        w.message("size", partial(_vec3, xyz=e.size))
    if e.shape == "cylinder":
        w.double("bottom_scale", 1.0)
        w.double("top_scale", 1.0)
    w.message("color", partial(_rgba, rgba=e.rgba, prefix=e.id if _recolours(e) else None))


def _entity(w: _Wire, e: Entity) -> None:
    w.message("timestamp", partial(_timestamp, prefix=e.id))
    w.string("frame_id", "world")
    w.string("id", e.id)
    w.message(_SHAPE_FIELD[e.shape], partial(_primitive, e=e))


def _scene_wire(geom: LegGeometry) -> _Wire:
    w = _Wire(SceneUpdate.DESCRIPTOR)
    for e in geom.entities:
        w.message("entities", partial(_entity, e=e))
    return w


TF_FRAMES = (("world", "hip"), ("hip", "knee"), ("knee", "foot"), ("world", "belt"))


def _transform(w: _Wire, parent: str, child: str, translation: tuple[float, float, float],
               slot_x: bool, rotates: bool) -> None:
    w.message("timestamp", partial(_timestamp, prefix=child))
    w.string("parent_frame_id", parent)
    w.string("child_frame_id", child)

    def trans(v: _Wire) -> None:
        v.double("x", translation[0], slot=f"{child}.x" if slot_x else None)
        v.double("y", translation[1])
        v.double("z", translation[2])

    w.message("translation", trans)
    w.message("rotation", partial(_quat_y, prefix=child if rotates else None))


def _tf_wire(geom: LegGeometry) -> _Wire:
    w = _Wire(FrameTransforms.DESCRIPTOR)
    specs = {"hip": ((0.0, 0.0, geom.hip_z), False, True),
             "knee": ((0.0, 0.0, -geom.thigh_m), False, True),
             "foot": ((0.0, 0.0, -geom.shank_m), False, False),
             "belt": ((0.0, 0.0, 0.0), True, False)}
    for parent, child in TF_FRAMES:
        tr, slot_x, rotates = specs[child]
        w.message("transforms", partial(_transform, parent=parent, child=child, translation=tr,
                                        slot_x=slot_x, rotates=rotates))
    return w


# ---- per-trial encoding -------------------------------------------------------------------------


class _Encoder:
    """Frames (kernel layout) -> a `Block` of /scene, /tf, /leg/state and /controller records."""

    def __init__(self, geom: LegGeometry, period: float, channels: dict[str, int]) -> None:
        self.geom = geom
        self.period = period
        self.template = _RowTemplate([
            (channels["/scene"], "scene", _scene_wire(geom)),
            (channels["/tf"], "tf", _tf_wire(geom)),
            (channels["/leg/state"], "state", _flat_wire(LegState, LEG_STATE_FIELDS)),
            (channels["/controller"], "ctrl", _flat_wire(ControllerState, CONTROLLER_FIELDS))])
        self._stamps = [n[:-len(".sec")] for n in self.template.names if n.endswith(".sec")]

    def encode(self, trial: int, frames: np.ndarray, ns: np.ndarray) -> Block:
        v: dict[str, Any] = {}
        for prefix in ("scene", "tf", "state", "ctrl"):
            v[f"{prefix}:log"] = v[f"{prefix}:pub"] = ns
        sec = padded_varint(ns // 1_000_000_000)
        nsec = padded_varint(ns % 1_000_000_000)
        for stamp in self._stamps:
            v[f"{stamp}.sec"], v[f"{stamp}.nsec"] = sec, nsec
        self._scene(v, frames)
        self._tf(v, frames)
        self._state(v, trial, frames)
        self._controller(v, trial, frames)
        rows = self.template.fill(len(frames), v)
        return Block(rows, self.template.channels, self.template.offsets, ns)

    def _scene(self, v: dict[str, Any], frames: np.ndarray) -> None:
        poses = _body_poses(self.geom, frames)
        touched = self._touched(frames)
        for e in self.geom.entities:
            key = f"scene:{e.id}"
            if _moves(e):
                x, z, qy, qw = _place(poses[e.body], e.local)
                v[f"{key}.x"], v[f"{key}.z"] = x, z
                if _rotates(e):
                    v[f"{key}.qy"], v[f"{key}.qw"] = qy, qw
            if e.id == "foot":
                _colour(v, key, frames[:, K.F_DOWN] > 0.5, STANCE_RGBA, e.rgba)
            elif e.id in touched:
                _colour(v, key, touched[e.id], TOUCHED_RGBA, e.rgba)
            elif e.shape == "arrow":
                self._ray(v, key, e, frames[:, K.F_RANGE])

    def _touched(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """Per obstacle, whether it is the one being touched: contact is reported for all
        obstacles together, so it is given to the obstacle nearest the leg (x = 0)."""
        obs = self.geom.obstacles()
        found = frames[:, K.F_OBS_FOUND] > 0.5
        if len(obs) <= 1:
            return {e.id: found for e in obs}
        bx = frames[:, K.F_BELT_X][:, None]
        lo = bx + np.array([e.local[0] - e.size[0] / 2 for e in obs])[None, :]
        hi = bx + np.array([e.local[0] + e.size[0] / 2 for e in obs])[None, :]
        gap = np.maximum(np.maximum(lo, -hi), 0.0)
        nearest = np.argmin(gap, axis=1)
        return {e.id: found & (nearest == j) for j, e in enumerate(obs)}

    @staticmethod
    def _ray(v: dict[str, Any], key: str, e: Entity, rng: np.ndarray) -> None:
        seen = rng >= 0.0
        length = np.where(seen, rng, 0.0)
        head = np.minimum(length, e.size[2])
        v[f"{key}.shaft"] = length - head
        v[f"{key}.head"] = head
        _colour(v, key, seen, e.rgba, (*e.rgba[:3], 0.0))  # hidden when nothing is in sight

    @staticmethod
    def _tf(v: dict[str, Any], frames: np.ndarray) -> None:
        for child, angle in (("hip", frames[:, K.F_Q]), ("knee", frames[:, K.F_KNEE])):
            v[f"tf:{child}.qy"] = -np.sin(angle / 2)
            v[f"tf:{child}.qw"] = np.cos(angle / 2)
        v["tf:belt.x"] = frames[:, K.F_BELT_X]

    def _state(self, v: dict[str, Any], trial: int, frames: np.ndarray) -> None:
        v["state:t"] = frames[:, K.F_TIME]
        v["state:trial"] = trial
        for name, col in (("q", K.F_Q), ("qdot", K.F_QDOT), ("knee", K.F_KNEE),
                          ("flex", K.F_FLEX), ("foot_z", K.F_FOOT_Z), ("belt_x", K.F_BELT_X),
                          ("belt_v", K.F_BELT_V), ("range", K.F_RANGE), ("distance", K.F_DIST),
                          ("obstacle_force", K.F_OBS_FORCE)):
            v[f"state:{name}"] = frames[:, col]
        v["state:H"] = frames[:, K.F_FOOT_Z] / self.geom.unit_m
        v["state:foot_down"] = frames[:, K.F_DOWN] > 0.5
        v["state:obstacle_contact"] = frames[:, K.F_OBS_FOUND] > 0.5

    def _controller(self, v: dict[str, Any], trial: int, frames: np.ndarray) -> None:
        t = frames[:, K.F_TIME]
        cycles = np.floor(t / self.period + 1e-9)
        v["ctrl:t"] = t
        v["ctrl:trial"] = trial
        v["ctrl:cycle"] = cycles
        v["ctrl:phi"] = np.clip(t / self.period - cycles, 0.0, 1.0)  # t accumulates rounding
        for name, col in (("lift", K.F_LIFT), ("phase", K.F_PHASE), ("bl", K.F_BL),
                          ("dbl", K.F_DBL)):
            v[f"ctrl:{name}"] = frames[:, col]
        v["ctrl:cell"] = np.nan_to_num(frames[:, K.F_CELL], nan=-1.0)
        v["ctrl:lift_reflex"] = frames[:, K.F_LIFT_REFLEX] > 0.5
        v["ctrl:pp_active"] = frames[:, K.F_PP] > 0.5


def _colour(v: dict[str, Any], key: str, on: np.ndarray, rgba_on: tuple[float, ...],
            rgba_off: tuple[float, ...]) -> None:
    for ch, a, b in zip("rgba", rgba_on, rgba_off, strict=True):
        v[f"{key}.{ch}"] = np.where(on, a, b)


# ---- sparse messages --------------------------------------------------------------------------
TRIAL_SCHEMA: dict[str, Any] = {
    "title": "elegant_mj.Trial", "type": "object",
    "description": "Trial start ({event: start}) and end summary ({event: end}).",
    "properties": {
        "trial": {"type": "integer"}, "event": {"type": "string", "enum": ["start", "end"]},
        "kind": {"type": "string"}, "d0": {"type": "number"},
        "outcome": {"type": "string"}, "error": {"type": "boolean"},
        "n_reflexes": {"type": "integer"}, "pp": {"type": "integer"}, "pe": {"type": "integer"},
        "errors_total": {"type": "integer"}, "duration_s": {"type": "number"},
        "start_s": {"type": "number"}, "end_s": {"type": "number"},
        "physics_steps": {"type": "integer"},
        "reflexes": {"type": "array", "items": {"type": "object"}},
        "footfalls": {"type": "array", "items": {"type": "number"}},
        "bl": {"type": "array", "items": {"type": "number"}},
        "dbl": {"type": "array", "items": {"type": "number"}},
    },
}


def weight_names(n: int) -> list[str]:
    width = max(2, len(str(n - 1)))
    return [f"w{i:0{width}d}" for i in range(n)]


def _weights_schema(n: int) -> dict[str, Any]:
    props: dict[str, Any] = {"trial": {"type": "integer"}, "norm": {"type": "number"}}
    props.update({k: {"type": "number"} for k in weight_names(n)})
    return {"title": "elegant_mj.Weights", "type": "object", "properties": props,
            "description": "BLN weights after the trial, one field per range cell."}


def _plain(x: Any) -> Any:
    """JSON-ready: numpy scalars and arrays to Python, non-finite floats to null (JSON has no
    NaN, and Foxglove's parser rejects it)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _json(data: dict[str, Any]) -> bytes:
    return json.dumps(_plain(data), separators=(",", ":"), allow_nan=False).encode()


def reflex_log(kind: str, trial: int, cycle: int, t: float, time_ns: int) -> bytes:
    """A /reflex foxglove.Log message (`mcap_tools.REFLEX_TEXT` parses the text back)."""
    msg = Log(level=Log.Level.WARNING, name=f"reflex.{kind}", file="elegant_mj", line=0,
              message=f"{kind} ({REFLEX_LONG.get(kind, kind)}): trial {trial}, cycle {cycle}, "
                      f"t = {t:.3f} s")
    msg.timestamp.seconds = time_ns // 1_000_000_000
    msg.timestamp.nanos = time_ns % 1_000_000_000
    return msg.SerializeToString()


def reflexes_from_frames(frames: np.ndarray, period: float) -> list[dict[str, Any]]:
    """Reflex events in the frames' F_REFLEX column: complete only for undecimated frames."""
    out = []
    for row in frames[frames[:, K.F_REFLEX] > 0]:
        t = float(row[K.F_TIME])
        out.append({"kind": L.REFLEX_NAMES[int(row[K.F_REFLEX])], "t": round(t, 6),
                    "cycle": math.floor(t / period + 1e-9)})
    return out


# ---- metadata ---------------------------------------------------------------------------------
VERSION_PACKAGES = ("elegant-mj", "numpy", "mujoco", "dm-control", "numba", "mcap",
                    "mcap-protobuf-support", "foxglove-schemas-protobuf", "protobuf",
                    "zstandard")


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in VERSION_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _flat_config(cfg: Config) -> dict[str, str]:
    out: dict[str, str] = {}

    def walk(d: dict[str, Any], prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = json.dumps(v)

    walk(to_dict(cfg), "")
    return out


def _calibration_dict(calibration: Any) -> dict[str, Any] | None:
    if calibration is None:
        return None
    return calibration.to_dict() if hasattr(calibration, "to_dict") else dict(calibration)


# ---- the logger -------------------------------------------------------------------------------
def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


class McapRunLogger:
    """One MCAP log for a run of trials or episodes. See the module docstring for the layout.

    `learn(cfg, out, logger=...)` calls `trial()` after every trial. Rollouts call `episode()`
    with frames in the kernel's layout (`kernel.write_frame` writes them; `rollout.FrameRecorder`
    collects them from the dm_control environment). Always `close()` (or use `with`): the file
    is valid only once closed, and closing is what `log recover` redoes for a file that was not.

    resume: if `path` already holds a log (an interrupted run being resumed), its trials before
    the first trial logged now are copied into the new file first, so that a resumed run has one
    continuous log. The old file is kept as `<path>.prev` until the copy is complete.
    """

    def __init__(self, path: str | Path, cfg: Config, *, log_every: int | None = None,
                 geometry: LegGeometry | None = None, calibration: Any = None,
                 seed: int | None = None, source: str = "learn", gap_s: float = GAP_S,
                 chunk_size: int = CHUNK_SIZE, resume: bool = True,
                 install_sigterm: bool = True) -> None:
        self.path = Path(path)
        self.cfg = cfg
        self.log_every = log_every_for(cfg) if log_every is None else int(log_every)
        self.geometry = geometry or LegGeometry.from_config(cfg)
        self._gap_ns = _ns(gap_s)
        self._dt = cfg.model.timestep
        self._n_cells = cfg.controller.n_cells
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._prev = self._set_aside_previous() if resume else None
        self._w = ChunkWriter(self.path, library=f"elegant-mj {package_versions()['elegant-mj']}"
                              f" (mcap {importlib.metadata.version('mcap')})",
                              chunk_size=chunk_size)
        self._ch = self._register_channels()
        self._encoder = _Encoder(self.geometry, cfg.controller.period, self._ch)
        self._write_metadata(seed if seed is not None else cfg.run.seed, calibration, source)
        self._next_ns = self._gap_ns
        self._errors = 0
        self._trials: dict[int, tuple[int, int, str]] = {}
        self._closed = False
        self._old_sigterm = _install_sigterm() if install_sigterm else None
        atexit.register(self.close)

    # -- setup ----------------------------------------------------------------------------------
    def _set_aside_previous(self) -> Path | None:
        prev = self.path.with_name(self.path.name + ".prev")
        if prev.exists():
            # A resume was interrupted while copying: `prev` is still the whole old log.
            self.path.unlink(missing_ok=True)
            return prev
        if self.path.exists() and self.path.stat().st_size > len(MAGIC):
            os.replace(self.path, prev)
            return prev
        return None

    def _register_channels(self) -> dict[str, int]:
        w = self._w
        ch: dict[str, int] = {}
        for topic, cls in (("/scene", SceneUpdate), ("/tf", FrameTransforms)):
            sid = w.add_schema(cls.DESCRIPTOR.full_name, "protobuf",
                               build_file_descriptor_set(cls).SerializeToString())
            ch[topic] = w.add_channel(topic, "protobuf", sid)
        for topic, cls, fields in (("/leg/state", LegState, LEG_STATE_FIELDS),
                                   ("/controller", ControllerState, CONTROLLER_FIELDS)):
            sid = w.add_schema(cls.DESCRIPTOR.full_name, "protobuf",
                               _flat_schema())
            ch[topic] = w.add_channel(topic, "protobuf", sid,
                                      {name: unit for name, _, unit in fields})
        sid = w.add_schema(Log.DESCRIPTOR.full_name, "protobuf",
                           build_file_descriptor_set(Log).SerializeToString())
        ch["/reflex"] = w.add_channel("/reflex", "protobuf", sid)
        for topic, schema in (("/weights", _weights_schema(self._n_cells)),
                              ("/trial", TRIAL_SCHEMA)):
            sid = w.add_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            ch[topic] = w.add_channel(topic, "json", sid)
        return ch

    def _write_metadata(self, seed: int, calibration: Any, source: str) -> None:
        import tomli_w

        cfg = self.cfg
        cal = _calibration_dict(calibration)
        run = {"source": source, "seed": str(seed), "scale": str(cfg.trial.scale),
               "preset": cfg.preset,
               "timestep_s": str(self._dt), "log_every": str(self.log_every),
               "frame_rate_hz": f"{1.0 / (self.log_every * self._dt):g}",
               "gap_s": f"{self._gap_ns / 1e9:g}",
               "time": "log time = simulation time in ns; trial k starts at the first whole "
                       "second >= gap_s after trial k-1 ends; never wall-clock"}
        if source == "learn":
            run["trials"] = str(cfg.run.trials)
        if cal is not None:
            run["stride_m"] = str(cal.get("stride_m"))
        self._w.add_metadata("run", run)
        self._w.add_metadata("config", _flat_config(cfg))
        self._w.add_metadata("versions", package_versions())
        self._w.add_attachment("config.toml", "application/toml",
                               tomli_w.dumps(to_dict(cfg)).encode())
        if cal is not None:
            self._w.add_attachment("calibration.json", "application/json",
                                   json.dumps(cal, indent=2).encode())

    # -- resume ---------------------------------------------------------------------------------
    def _adopt_previous(self, first: int | None) -> None:
        """Copy the old log's messages from before trial `first` (None: all of them)."""
        prev, self._prev = self._prev, None
        if prev is None:
            return
        cut: list[int] = []
        last = [0]

        def keep(topic: str, log_time: int, data: bytes) -> bool:
            if cut and log_time >= cut[0]:
                return False
            if topic == "/trial":
                msg = json.loads(data)
                k = int(msg["trial"])
                if msg.get("event") == "start" and first is not None and k >= first:
                    cut.append(log_time)
                    return False
                self._note_copied(msg, k, log_time)
            last[0] = max(last[0], log_time)
            return True

        try:
            copy_log(prev, self._w, keep=keep, channels=self._ch)
        except LogFileError:
            pass  # nothing readable in the old log: start afresh
        if last[0]:
            self._next_ns = self._start_after(last[0])
        prev.unlink(missing_ok=True)

    def _note_copied(self, msg: dict[str, Any], k: int, log_time: int) -> None:
        start = self._trials.get(k, (log_time, log_time, ""))[0]
        if msg.get("event") == "start":
            self._trials[k] = (log_time, log_time, "unfinished")
        else:
            self._trials[k] = (start, log_time, str(msg.get("outcome")))
            self._errors = int(msg.get("errors_total", self._errors))

    def _start_after(self, end_ns: int) -> int:
        return -(-(end_ns + self._gap_ns) // 1_000_000_000) * 1_000_000_000

    # -- logging --------------------------------------------------------------------------------
    def trial(self, index: int, result: Any, weights: np.ndarray | None = None) -> None:
        """Log one finished trial: a `TrialResult` (frames, reflexes, record()) and the weights
        after it. This is the `logger` hook of `elegant_mj.sim.runner.learn`."""
        summary = result.record(index) if hasattr(result, "record") else {}
        steps = getattr(result, "physics_steps", None)
        self.episode(index, result.frames, reflexes=list(result.reflexes), weights=weights,
                     summary=summary, duration_s=steps * self._dt if steps else None)

    def episode(self, index: int, frames: np.ndarray | None, *,
                reflexes: list[dict[str, Any]] | None = None, weights: np.ndarray | None = None,
                summary: dict[str, Any] | None = None, duration_s: float | None = None,
                kind: str = "trial") -> None:
        """Log one trial or episode.

        frames: (n, kernel.N_FIELDS) float array in the kernel's frame layout, times (F_TIME)
            in s since the episode started; None or empty logs only the markers.
        reflexes: [{"kind": "pp"|"pe", "t": s, "cycle": int}]; None reads them from the
            frames' F_REFLEX column (complete only if every physics step is a frame).
        weights: logged on /weights at the episode's end, if given.
        summary: extra fields for the /trial end message (e.g. `TrialResult.record()`).
        duration_s: the episode's simulated length; default: the last frame's time.
        """
        self._check_open()
        self._adopt_previous(index)
        f = np.zeros((0, K.N_FIELDS)) if frames is None else np.asarray(frames, np.float64)
        if f.ndim != 2 or f.shape[1] != K.N_FIELDS:
            raise ValueError(f"frames must have shape (n, {K.N_FIELDS}), got {f.shape}")
        if reflexes is None:
            reflexes = reflexes_from_frames(f, self._encoder.period)
        start = self._next_ns
        frame_ns = start + np.round(f[:, K.F_TIME] * 1e9).astype(np.int64)
        length = duration_s if duration_s is not None else (f[-1, K.F_TIME] if len(f) else 0.0)
        end = max(start + _ns(length), int(frame_ns[-1]) if len(f) else start)
        errors = self._errors + int(bool(reflexes))
        record = self._end_record(index, kind, summary or {}, reflexes, start, end, errors)
        sparse = self._sparse(index, kind, start, end, reflexes, weights, record, summary or {})
        # Ctrl-C waits the few ms until the trial is in the file: all of it or none.
        with signals_deferred():
            frames_block = self._encoder.encode(index, f, frame_ns) if len(f) else None
            self._w.write(_merge(frames_block, frame_ns, sparse))
        self._errors = errors
        self._trials[index] = (start, end, str(record["outcome"]))
        self._next_ns = self._start_after(end)

    def _end_record(self, index: int, kind: str, summary: dict[str, Any],
                    reflexes: list[dict[str, Any]], start: int, end: int,
                    errors: int) -> dict[str, Any]:
        kinds = [r["kind"] for r in reflexes]
        rec: dict[str, Any] = {k: v for k, v in summary.items() if k != "trial"}
        rec.update({"trial": index, "event": "end", "kind": kind,
                    "outcome": summary.get("outcome", "ended"), "error": bool(reflexes),
                    "n_reflexes": len(reflexes), "pp": kinds.count("pp"),
                    "pe": kinds.count("pe"), "errors_total": errors,
                    "reflexes": reflexes, "start_s": start / 1e9, "end_s": end / 1e9,
                    "duration_s": (end - start) / 1e9})
        return rec

    def _sparse(self, index: int, kind: str, start: int, end: int,
                reflexes: list[dict[str, Any]], weights: np.ndarray | None,
                record: dict[str, Any], summary: dict[str, Any]) -> list[tuple[int, Block]]:
        """(log time, block) of the trial's non-frame messages, in time order."""
        head: dict[str, Any] = {"trial": index, "event": "start", "kind": kind,
                                "start_s": start / 1e9}
        if "d0" in summary:
            head["d0"] = summary["d0"]
        out = [(start, Block.message(self._ch["/trial"], start, _json(head)))]
        for r in sorted(reflexes, key=lambda r: r["t"]):
            t_ns = min(start + _ns(float(r["t"])), end)
            data = reflex_log(str(r["kind"]), index, int(r["cycle"]), float(r["t"]), t_ns)
            out.append((t_ns, Block.message(self._ch["/reflex"], t_ns, data)))
        if weights is not None:
            w = np.asarray(weights, np.float64).ravel()
            msg: dict[str, Any] = {"trial": index, "norm": float(np.linalg.norm(w))}
            msg.update(zip(weight_names(len(w)), (float(x) for x in w), strict=True))
            out.append((end, Block.message(self._ch["/weights"], end, _json(msg))))
        out.append((end, Block.message(self._ch["/trial"], end, _json(record))))
        return out

    def flush(self) -> None:
        """Every `trial()` already ends with a flush to the OS; this is for symmetry."""

    def close(self) -> None:
        """Finish the file (summary, footer). Safe to call twice, and after any error."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        try:
            with contextlib.suppress(Exception):
                self._adopt_previous(None)  # a resumed run with no new trial keeps the old ones
            with contextlib.suppress(Exception):
                self._w.add_metadata("trials", {
                    str(k): f"{s / 1e9:.3f} {e / 1e9:.3f} {o}"
                    for k, (s, e, o) in sorted(self._trials.items())})
            self._w.close()
        finally:
            _restore_sigterm(self._old_sigterm)

    def _check_open(self) -> None:
        if self._closed:
            raise LogFileError(f"MCAP log {self.path} is already closed")

    def __enter__(self) -> McapRunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _merge(frames: Block | None, frame_ns: np.ndarray,
           sparse: list[tuple[int, Block]]) -> list[Block]:
    """The frame block cut around the sparse messages so that all come in log-time order. The
    first sparse message (the trial's start marker) goes before frames of the same time, the
    others after them."""
    if frames is None:
        return [b for _, b in sparse]
    out: list[Block] = []
    a = 0
    for i, (t, block) in enumerate(sparse):
        b = int(np.searchsorted(frame_ns, t, side="left" if i == 0 else "right"))
        if b > a:
            out.append(frames.slice(a, b))
            a = b
        out.append(block)
    if a < len(frame_ns):
        out.append(frames.slice(a, len(frame_ns)))
    return out


def _sigterm_to_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _install_sigterm() -> Any:
    """Make SIGTERM raise KeyboardInterrupt (so the log is closed) where nobody handles it yet,
    e.g. in a worker process; the CLI installs its own. Returns what to restore, or None."""
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return None
    signal.signal(signal.SIGTERM, _sigterm_to_interrupt)
    return signal.SIG_DFL


def _restore_sigterm(old: Any) -> None:
    if old is not None and threading.current_thread() is threading.main_thread():
        with contextlib.suppress(ValueError):
            if signal.getsignal(signal.SIGTERM) is _sigterm_to_interrupt:
                signal.signal(signal.SIGTERM, old)


# ---- entry points for learn / experiment / rollout --------------------------------------------
def run_logger(cfg: Config, path: str | Path, **kwargs: Any) -> McapRunLogger:
    """The logger of one learning run, writing `path` (the CLI's `learn --mcap`)."""
    if "calibration" not in kwargs:
        from elegant_mj.sim.calibration import calibrate

        kwargs["calibration"] = calibrate(cfg)  # cached: learn() reuses it
    return McapRunLogger(path, cfg, **kwargs)


@contextlib.contextmanager
def optional_logger(cfg: Config, path: str | Path, **kwargs: Any) -> Iterator[Any]:
    """`run_logger(cfg, path)` if `cfg.log.mcap`, else None; closed on leaving the block."""
    logger = run_logger(cfg, path, **kwargs) if cfg.log.mcap else None
    try:
        yield logger
    finally:
        if logger is not None:
            logger.close()

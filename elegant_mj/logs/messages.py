"""The log's message types: the flat protobuf messages, the JSON schemas, and small encoders.

`/leg/state` (elegant_mj.LegState) and `/controller` (elegant_mj.ControllerState) are flat
protobuf messages built from the field tables below, so that Foxglove's Plot panel can use any
field and the units travel in the channel metadata. `/weights` and `/trial` are JSON with a
JSON schema; `/reflex` is the well-known foxglove.Log.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Log_pb2 import Log
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor

from elegant_mj.controllers import layout as L
from elegant_mj.sim import kernel as K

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


def flat_schema() -> bytes:
    """The FileDescriptorSet of both flat messages (MCAP's protobuf schema encoding)."""
    return descriptor_pb2.FileDescriptorSet(file=[FLAT_FILE]).SerializeToString()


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


def weights_schema(n: int) -> dict[str, Any]:
    props: dict[str, Any] = {"trial": {"type": "integer"}, "norm": {"type": "number"}}
    props.update({k: {"type": "number"} for k in weight_names(n)})
    return {"title": "elegant_mj.Weights", "type": "object", "properties": props,
            "description": "BLN weights after the trial, one field per range cell; logged "
                           "when they differ from the last logged weights."}


def weights_message(trial: int, w: np.ndarray) -> dict[str, Any]:
    msg: dict[str, Any] = {"trial": trial, "norm": float(np.linalg.norm(w))}
    msg.update(zip(weight_names(len(w)), (float(x) for x in w), strict=True))
    return msg


def weights_from_message(msg: dict[str, Any]) -> np.ndarray:
    """The weight vector of a /weights message (JSON floats round-trip exactly)."""
    keys = sorted((k for k in msg if re.fullmatch(r"w\d+", k)), key=lambda k: int(k[1:]))
    return np.array([float(msg[k]) for k in keys], np.float64)


def plain(x: Any) -> Any:
    """JSON-ready: numpy scalars and arrays to Python, non-finite floats to null (JSON has no
    NaN, and Foxglove's parser rejects it)."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [plain(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _numpy_value(x: Any) -> Any:
    if isinstance(x, np.generic | np.ndarray):
        return plain(x)
    raise TypeError(f"{type(x).__name__} is not JSON serializable")


def to_json(data: dict[str, Any]) -> bytes:
    """`plain(data)` as compact JSON. The encoder takes Python values as they are (numpy through
    `default`) and raises on a non-finite float, which only then sends the whole message
    through `plain` (a trial's end record is a few hundred values: walking them all first cost
    a tenth of the logging)."""
    try:
        return json.dumps(data, separators=(",", ":"), allow_nan=False,
                          default=_numpy_value).encode()
    except ValueError:
        return json.dumps(plain(data), separators=(",", ":"), allow_nan=False).encode()


REFLEX_LONG = {"pp": "paw placement", "pe": "paw extension"}
REFLEX_TEXT = re.compile(r"trial (?P<trial>\d+), cycle (?P<cycle>-?\d+)")
"""Parses the trial and cycle back out of a /reflex message."""


def reflex_log(kind: str, trial: int, cycle: int, t: float, time_ns: int) -> bytes:
    """A /reflex foxglove.Log message."""
    msg = Log(level=Log.Level.WARNING, name=f"reflex.{kind}", file="elegant_mj", line=0,
              message=f"{kind} ({REFLEX_LONG.get(kind, kind)}): trial {trial}, cycle {cycle}, "
                      f"t = {t:.3f} s")
    msg.timestamp.seconds = time_ns // 1_000_000_000
    msg.timestamp.nanos = time_ns % 1_000_000_000
    return msg.SerializeToString()


def reflexes_from_frames(frames: np.ndarray, period: float) -> list[dict[str, Any]]:
    """Reflex events in the frames' FRAME.reflex column: complete only for undecimated frames."""
    out = []
    for row in frames[frames[:, K.FRAME.reflex] > 0]:
        t = float(row[K.FRAME.time])
        out.append({"kind": L.REFLEX_NAMES[int(row[K.FRAME.reflex])], "t": round(t, 6),
                    "cycle": math.floor(t / period + 1e-9)})
    return out

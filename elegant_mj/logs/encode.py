"""Frames (kernel layout) to the per-frame payloads: /tf, /leg/state and /controller.

One `FrameEncoder.encode` call turns a whole trial of frames into an (n, width) byte array:
row i holds frame i's three messages side by side (`wire.Template`), ready for the writer.
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.descriptor import FieldDescriptor

from elegant_mj.logs.messages import (
    CONTROLLER_FIELDS,
    LEG_STATE_FIELDS,
    ControllerState,
    LegState,
)
from elegant_mj.logs.scene import LegGeometry
from elegant_mj.logs.wire import Template, Wire, padded_varint
from elegant_mj.sim import kernel as K

FRAME_TOPICS = ("/tf", "/leg/state", "/controller")
TF_TRANSFORMS = (("world", "thigh"), ("thigh", "shank"), ("shank", "foot"), ("world", "belt"),
                 ("world", "range_hit"))
_ROTATES = ("thigh", "shank")
_SLIDES = ("belt", "range_hit")


def _timestamp(w: Wire, prefix: str) -> None:
    w.varint("seconds", 0, slot=f"{prefix}.sec")
    w.varint("nanos", 0, slot=f"{prefix}.nsec")


def _transform(w: Wire, parent: str, child: str, xyz: tuple[float, float, float]) -> None:
    w.message("timestamp", partial(_timestamp, prefix=child))
    w.string("parent_frame_id", parent)
    w.string("child_frame_id", child)

    def translation(v: Wire) -> None:
        v.double("x", xyz[0], slot=f"{child}.x" if child in _SLIDES else None)
        v.double("y", xyz[1])
        v.double("z", xyz[2])

    def rotation(v: Wire) -> None:  # a hinge about -y: x = z = 0, y and w per frame
        turns = child in _ROTATES
        v.double("y", 0.0, slot=f"{child}.qy" if turns else None)
        v.double("w", 1.0, slot=f"{child}.qw" if turns else None)

    w.message("translation", translation)
    w.message("rotation", rotation)


def tf_wire(geom: LegGeometry) -> Wire:
    origin = {"thigh": geom.hip, "shank": geom.knee, "foot": geom.foot, "belt": geom.belt,
              "range_hit": geom.eye}
    w = Wire(FrameTransforms.DESCRIPTOR)
    for parent, child in TF_TRANSFORMS:
        w.message("transforms", partial(_transform, parent=parent, child=child,
                                        xyz=origin[child]))
    return w


def _flat_wire(cls: Any, fields: tuple[tuple[str, int, str], ...]) -> Wire:
    w = Wire(cls.DESCRIPTOR)
    put = {FieldDescriptor.TYPE_DOUBLE: w.double, FieldDescriptor.TYPE_SFIXED32: w.sfixed32,
           FieldDescriptor.TYPE_BOOL: w.boolean}
    for fname, ftype, _ in fields:
        put[ftype](fname, slot=fname)
    return w


class FrameEncoder:
    """Frames -> (n, width) rows of /tf, /leg/state, /controller payloads (`bounds` of each)."""

    def __init__(self, geom: LegGeometry, period: float) -> None:
        self.geom = geom
        self.period = period
        self.template = Template([("tf", tf_wire(geom)),
                                  ("state", _flat_wire(LegState, LEG_STATE_FIELDS)),
                                  ("ctrl", _flat_wire(ControllerState, CONTROLLER_FIELDS))])
        self.bounds = self.template.bounds
        self._stamps = [n[:-len(".sec")] for n in self.template.names if n.endswith(".sec")]

    def encode(self, trial: int, frames: np.ndarray, ns: np.ndarray) -> np.ndarray:
        v: dict[str, Any] = {}
        sec = padded_varint(ns // 1_000_000_000)
        nsec = padded_varint(ns % 1_000_000_000)
        for stamp in self._stamps:
            v[f"{stamp}.sec"], v[f"{stamp}.nsec"] = sec, nsec
        self._tf(v, frames)
        self._state(v, trial, frames)
        self._controller(v, trial, frames)
        return self.template.fill(len(frames), v)

    def _tf(self, v: dict[str, Any], frames: np.ndarray) -> None:
        for child, angle in (("thigh", frames[:, K.FRAME.q]), ("shank", frames[:, K.FRAME.knee])):
            v[f"tf:{child}.qy"] = -np.sin(angle / 2)
            v[f"tf:{child}.qw"] = np.cos(angle / 2)
        v["tf:belt.x"] = self.geom.belt[0] + frames[:, K.FRAME.belt_x]
        rng = frames[:, K.FRAME.range]
        v["tf:range_hit.x"] = self.geom.eye[0] + np.where(rng >= 0.0, rng, 0.0)

    def _state(self, v: dict[str, Any], trial: int, frames: np.ndarray) -> None:
        v["state:t"] = frames[:, K.FRAME.time]
        v["state:trial"] = trial
        for name, col in (("q", K.FRAME.q), ("qdot", K.FRAME.qdot), ("knee", K.FRAME.knee),
                          ("flex", K.FRAME.flex), ("foot_z", K.FRAME.foot_z),
                          ("belt_x", K.FRAME.belt_x), ("belt_v", K.FRAME.belt_v),
                          ("range", K.FRAME.range), ("distance", K.FRAME.dist),
                          ("obstacle_force", K.FRAME.obs_force)):
            v[f"state:{name}"] = frames[:, col]
        v["state:H"] = frames[:, K.FRAME.foot_z] / self.geom.unit_m
        v["state:foot_down"] = frames[:, K.FRAME.down] > 0.5
        v["state:obstacle_contact"] = frames[:, K.FRAME.obs_found] > 0.5

    def _controller(self, v: dict[str, Any], trial: int, frames: np.ndarray) -> None:
        t = frames[:, K.FRAME.time]
        cycles = np.floor(t / self.period + 1e-9)
        v["ctrl:t"] = t
        v["ctrl:trial"] = trial
        v["ctrl:cycle"] = cycles
        v["ctrl:phi"] = np.clip(t / self.period - cycles, 0.0, 1.0)  # t accumulates rounding
        for name, col in (("lift", K.FRAME.lift), ("phase", K.FRAME.phase), ("bl", K.FRAME.bl),
                          ("dbl", K.FRAME.dbl)):
            v[f"ctrl:{name}"] = frames[:, col]
        v["ctrl:cell"] = np.nan_to_num(frames[:, K.FRAME.cell], nan=-1.0)
        v["ctrl:lift_reflex"] = frames[:, K.FRAME.lift_reflex] > 0.5
        v["ctrl:pp_active"] = frames[:, K.FRAME.pp] > 0.5


@lru_cache(maxsize=16)
def frame_encoder(geom: LegGeometry, period: float) -> FrameEncoder:
    """The encoder of a geometry and CPG period, built once per process (0.7 ms: every log of
    an experiment's short runs would build the same one again); an encoder keeps no state
    between calls."""
    return FrameEncoder(geom, period)

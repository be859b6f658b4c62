"""The channels of a run's log: Foxglove's well-known protobuf schemas, the flat numeric
messages and the JSON-schema topics (docs/FOXGLOVE.md)."""

from __future__ import annotations

import functools
import json
from typing import Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap_protobuf.schema import build_file_descriptor_set

from elegant_mj.logs.messages import (
    CONTROLLER_FIELDS,
    LEG_STATE_FIELDS,
    TRIAL_SCHEMA,
    flat_schema,
    weights_schema,
)

Spec = tuple[str, str, str, bytes, str, dict[str, str]]
"""A channel: topic, schema name, schema encoding, schema data, message encoding, metadata."""


def _proto(topic: str, name: str, data: bytes, metadata: dict[str, str] | None = None) -> Spec:
    return topic, name, "protobuf", data, "protobuf", metadata or {}


def _json(topic: str, schema: dict[str, Any]) -> Spec:
    return topic, schema["title"], "jsonschema", json.dumps(schema).encode(), "json", {}


@functools.cache
def channel_specs(n_cells: int) -> tuple[Spec, ...]:
    """Every channel of the log, in `TOPICS` order. Built once per process and cell count:
    serializing the descriptor sets is 0.26 ms, paid by every log otherwise."""
    fds = {cls: build_file_descriptor_set(cls).SerializeToString()
           for cls in (SceneUpdate, FrameTransforms, Log)}
    return (
        _proto("/scene", "foxglove.SceneUpdate", fds[SceneUpdate]),
        _proto("/tf", "foxglove.FrameTransforms", fds[FrameTransforms]),
        _proto("/leg/state", "elegant_mj.LegState", flat_schema(),
               {name: unit for name, _, unit in LEG_STATE_FIELDS}),
        _proto("/controller", "elegant_mj.ControllerState", flat_schema(),
               {name: unit for name, _, unit in CONTROLLER_FIELDS}),
        _proto("/reflex", "foxglove.Log", fds[Log]),
        _json("/weights", weights_schema(n_cells)),
        _json("/trial", TRIAL_SCHEMA),
    )

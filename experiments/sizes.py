"""Sizes of experiments and studies, declared like the configuration (`config.declare.param`):
each size's type, unit and range once, in a frozen dataclass per experiment; one resolver
layers the preset, a JSON environment variable and the caller's overrides, then checks every
value against its declaration before anything runs.

Sizes come from JSON, so they are checked strictly: a bool is not a count (`true` is not 1),
text is not a number, and a count is an integer, never 3.0.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields
from typing import Any

from elegant_mj.config.declare import check, declaration, kind_of
from elegant_mj.errors import ConfigError


def _is(x: Any, kind: str) -> bool:
    if isinstance(x, bool):
        return False
    return isinstance(x, int) if kind == "int" else isinstance(x, int | float)


def _strict(path: str, kind: str, value: Any) -> Any:
    """`value` if JSON gave it the declared kind, else a ConfigError naming `path`."""
    if kind in ("int", "float"):
        if _is(value, kind):
            return value
        what = "a positive integer" if kind == "int" else "a number"
        raise ConfigError(f"size {path} must be {what}, got {value!r}")
    item = kind.removeprefix("list[").removesuffix("]")
    if isinstance(value, list) and all(_is(x, item) for x in value):
        return list(value)
    what = "positive integers" if item == "int" else "numbers"
    raise ConfigError(f"size {path} must list {what}, got {value!r}")


def check_sizes(cls: type, values: dict[str, Any], name: str) -> dict[str, Any]:
    """One experiment's `values` checked against `cls`'s declarations, as a plain dict in
    declaration order (as results.json records it)."""
    out: dict[str, Any] = {}
    for f in fields(cls):
        path = f"{name}.{f.name}"
        v = _strict(path, kind_of(f), values[f.name])
        check(f"size {path}", v, declaration(f))
        out[f.name] = v
    return out


def env_layer(var: str, names: list[str]) -> dict[str, Any]:
    """The JSON object in $`var` (experiment name -> sizes), its shape checked; {} if unset."""
    text = os.environ.get(var)
    if not text:
        return {}
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"${var} is not valid JSON: {exc}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ConfigError(f"${var} must map experiment names to objects of sizes "
                          f"(choose from {', '.join(names)})")
    return data


def resolve(presets: dict[str, Any], layers: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every experiment's preset (a sizes dataclass instance), each layer (experiment name ->
    sizes) set over it, checked."""
    values = {name: asdict(p) for name, p in presets.items()}
    for layer in layers:
        if not isinstance(layer, dict):
            raise ConfigError("sizes must map experiment names to objects of sizes")
        for name, sizes in layer.items():
            if name not in values or not isinstance(sizes, dict):
                raise ConfigError(f"unknown experiment in sizes: {name!r} "
                                  f"(choose from {', '.join(values)})")
            for k, v in sizes.items():
                if k not in values[name]:
                    raise ConfigError(f"unknown size {name}.{k} (choose from "
                                      f"{', '.join(values[name])})")
                values[name][k] = v
    return {name: check_sizes(type(presets[name]), v, name) for name, v in values.items()}

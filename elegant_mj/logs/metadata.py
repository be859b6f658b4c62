"""The log's metadata records: resolved configuration, package versions, calibration."""

from __future__ import annotations

import functools
import importlib.metadata
import json
import platform
from typing import Any

from elegant_mj.config import Config, to_dict

VERSION_PACKAGES = ("elegant-mj", "numpy", "mujoco", "dm-control", "numba", "foxglove-sdk",
                    "mcap", "mcap-protobuf-support", "foxglove-schemas-protobuf", "protobuf",
                    "zstandard")


@functools.cache
def _versions() -> tuple[tuple[str, str], ...]:
    # importlib.metadata parses each package's METADATA file: about 35 ms for these eleven,
    # which an experiment of many short runs would pay per log. They do not change while the
    # process runs.
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in VERSION_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return tuple(out.items())


def package_versions() -> dict[str, str]:
    return dict(_versions())


def flat_config(cfg: Config) -> dict[str, str]:
    """Every resolved configuration field as `section.key` -> JSON text."""
    out: dict[str, str] = {}

    def walk(d: dict[str, Any], prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = json.dumps(v)

    walk(to_dict(cfg), "")
    return out


def calibration_dict(calibration: Any) -> dict[str, Any] | None:
    if calibration is None:
        return None
    return calibration.to_dict() if hasattr(calibration, "to_dict") else dict(calibration)


def config_toml(cfg: Config) -> bytes:
    import tomli_w

    return tomli_w.dumps(to_dict(cfg)).encode()

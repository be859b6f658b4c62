"""The log's metadata records: resolved configuration, package versions, calibration."""

from __future__ import annotations

import importlib.metadata
import json
import platform
from typing import Any

from elegant_mj.config import Config, to_dict

VERSION_PACKAGES = ("elegant-mj", "numpy", "mujoco", "dm-control", "numba", "foxglove-sdk",
                    "mcap", "mcap-protobuf-support", "foxglove-schemas-protobuf", "protobuf",
                    "zstandard")


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in VERSION_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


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

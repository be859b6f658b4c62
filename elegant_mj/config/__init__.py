"""Typed, validated configuration: one dataclass tree, loadable from TOML, overridable per field.

Every default documents its unit and where it comes from; `docs/MODEL_DEVIATIONS.md` lists the
ones that differ from the paper and why. `paper_preset()` gives the paper's literal constants.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from elegant_mj.config.io import (
    apply_overrides,
    load_toml,
    merge_dict,
    save_toml,
    set_value,
    to_dict,
)
from elegant_mj.config.presets import PRESETS, paper_preset
from elegant_mj.config.schema import (
    CompareConfig,
    Config,
    ControllerConfig,
    CourseConfig,
    EnvConfig,
    LogConfig,
    ModelConfig,
    RunConfig,
    TrialConfig,
    WorldConfig,
)
from elegant_mj.config.validate import DECLARED, validate
from elegant_mj.errors import ConfigError

__all__ = [
    "PRESETS",
    "CompareConfig",
    "Config",
    "ControllerConfig",
    "CourseConfig",
    "EnvConfig",
    "LogConfig",
    "ModelConfig",
    "RunConfig",
    "TrialConfig",
    "WorldConfig",
    "apply_overrides",
    "load_toml",
    "merge_dict",
    "paper_preset",
    "physics_key",
    "resolve",
    "save_toml",
    "set_value",
    "to_dict",
    "validate",
]


def resolve(preset: str = "default", config_file: str | Path | None = None,
            overrides: list[str] | None = None) -> Config:
    """Preset, then TOML file, then `--set` overrides, then validation."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    cfg = PRESETS[preset]()
    if config_file is not None:
        cfg = load_toml(config_file, base=cfg if preset != "default" else None)
    apply_overrides(cfg, overrides or [])
    return validate(cfg)


CALIBRATION_VERSION = 3
"""Bumped when the calibration itself changes (what it measures or how), so that cached
calibrations of older code are not used. Part of every cache key: changing it invalidates
every user's calibration cache."""


def physics_key(cfg: Config) -> str:
    """Hash of everything that determines the calibration (amplitudes and stride length): the
    fields declared `calibration=True` (the model section and the CPG's shape), and the MJCF
    files themselves."""
    from elegant_mj.models import models_dir

    models = models_dir()
    xml = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
           for p in sorted(models.glob("*.xml"))}
    relevant: dict[str, Any] = {"mjcf": xml, "version": CALIBRATION_VERSION}
    for key, (_f, p) in DECLARED.items():
        section, name = key.split(".") if "." in key else ("", key)
        # The world section counts in the kinematic world only: physical keys stay as they were.
        if p.calibration and (section != "world" or cfg.world.kind != "physical"):
            relevant.setdefault(section, {})[name] = getattr(getattr(cfg, section), name)
    blob = json.dumps(relevant, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]

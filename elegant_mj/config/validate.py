"""Validation: every field's range and choices, and the relations between fields."""

from __future__ import annotations

from elegant_mj.config.compare import flatten as _flatten
from elegant_mj.config.declare import check, declared
from elegant_mj.config.io import to_dict
from elegant_mj.config.schema import Config
from elegant_mj.errors import ConfigError

DECLARED = declared(Config)
"""Every field of the configuration by dotted path, with its declaration."""


def validate(cfg: Config) -> Config:
    """Check every field against its declaration (range, choices) and the relations between
    fields; raise ConfigError."""
    flat = _flatten(to_dict(cfg))
    for key, (_f, p) in DECLARED.items():
        check(key, flat[key], p)
    c = cfg.controller
    if c.bl_min > c.bl_max:
        raise ConfigError(f"controller.bl_min ({c.bl_min}) exceeds controller.bl_max ({c.bl_max})")
    if c.bl_max + c.softness >= 1.0:
        raise ConfigError("controller.bl_max + controller.softness must stay below 1 (one period)")
    if cfg.trial.d0_min > cfg.trial.d0_max:
        raise ConfigError(f"trial.d0_min ({cfg.trial.d0_min}) exceeds trial.d0_max "
                          f"({cfg.trial.d0_max})")
    if c.lift_reflex_height < c.peak_height:
        raise ConfigError("controller.lift_reflex_height must be at least controller.peak_height")
    if c.pp_lift_height < c.lift_reflex_height:
        raise ConfigError("controller.pp_lift_height must be at least "
                          "controller.lift_reflex_height")
    co = cfg.course
    if co.min_obstacles > co.max_obstacles:
        raise ConfigError(f"course.min_obstacles ({co.min_obstacles}) exceeds "
                          f"course.max_obstacles ({co.max_obstacles})")
    if co.height_min > co.height_max:
        raise ConfigError(f"course.height_min ({co.height_min}) exceeds course.height_max "
                          f"({co.height_max})")
    if co.gap_min > co.gap_max:
        raise ConfigError(f"course.gap_min ({co.gap_min}) exceeds course.gap_max ({co.gap_max})")
    return cfg


"""The paper's literal constants that cannot run even in its own world, and the reading used
instead: the one declaration that the kinematic world and the reproduction report both read.

`--preset paper` in the kinematic world uses every literal constant of the Appendix. For each
one listed here the literal value disables the mechanism it belongs to in the paper's own
world too; `world_config` replaces it by its reading (unless `world.literal_readings` is off),
and `elegant_mj.sim.literal_evidence` measures, in a run, why the literal cannot run.
docs/KINEMATIC.md gives the numbers.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from elegant_mj.config import Config, set_value
from elegant_mj.config.compare import flatten
from elegant_mj.config.io import to_dict


@dataclass(frozen=True)
class LiteralReading:
    """A literal constant (one or more config keys), the reading run instead, and why."""

    name: str
    """The paper's symbol, as the report names it."""
    keys: tuple[str, ...]
    literal: tuple[Any, ...]
    reading: tuple[Any, ...]
    read_as: str
    """What the reading means, in words."""
    why: str
    """What the literal does in the kinematic world (measured by `literal_evidence`)."""


READINGS: tuple[LiteralReading, ...] = (
    LiteralReading(
        name="tau_FLEX", keys=("model.tau_flex",), literal=(5.0,), reading=(0.05,),
        read_as="5 Euler steps of dt = 0.01 s: 0.05 s",
        why="a 5 s muscle holds the foot in the air: it never comes down, the ground never "
            "stops and the stance gate never opens"),
    LiteralReading(
        name="bl+ = bl-", keys=("controller.bl_min", "controller.bl_max"), literal=(0.3, 0.3),
        reading=(0.05, 0.55),
        read_as="a window of +-0.3 about T_bl = 0.25, kept above 0.05: [0.05, 0.55]",
        why="equal saturation bounds freeze bl at 0.3: the learned weights cannot change "
            "any stride"),
    LiteralReading(
        name="x_act traces s_i (eq. 4)", keys=("controller.trace_source",),
        literal=("synapse",), reading=("stm",),
        read_as="the trace follows the presynaptic STM activity x_STM",
        why="a trace of s_i = w_i x_STM is 0 while w = 0, so eq. 7 never changes a weight"),
)


def _holds(flat: dict[str, Any], r: LiteralReading) -> bool:
    return all(flat[k] == v for k, v in zip(r.keys, r.literal, strict=True))


def readings_applied(cfg: Config) -> list[LiteralReading]:
    """The readings `world_config` applies to `cfg`: kinematic world, readings on, and the
    configuration holds the literal value."""
    if cfg.world.kind != "kinematic" or not cfg.world.literal_readings:
        return []
    flat = flatten(to_dict(cfg))
    return [r for r in READINGS if _holds(flat, r)]


def world_config(cfg: Config) -> Config:
    """The configuration the kinematic world runs: `cfg`, each literal that cannot run there
    replaced by its reading. `cfg` itself if none applies (always in the physical world)."""
    applied = readings_applied(cfg)
    if not applied:
        return cfg
    out = copy.deepcopy(cfg)
    for r in applied:
        for k, v in zip(r.keys, r.reading, strict=True):
            set_value(out, k, v)
    return out


def describe(cfg: Config) -> list[dict[str, Any]]:
    """The readings applied to `cfg`, as the report and calibration.json list them."""
    return [{"name": r.name, "keys": list(r.keys), "literal": list(r.literal),
             "reading": list(r.reading), "read_as": r.read_as, "why": r.why}
            for r in readings_applied(cfg)]

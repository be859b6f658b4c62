"""The grids of `elegant-mj sweep`: which model parameters it varies, one at a time, and over
which values (issue 19). Each axis names a configuration field; its values are checked by the
configuration's own validation (`config.validate`, which reads the field's declared range),
so no range is restated here.

In the kinematic world (MODEL.md §8) `model.tau_flex` is the Euler muscle's constant,
Flex <- Flex + dt/tau_FLEX (-Flex + Lift) with dt = 0.01 s: the grid's 0.02, 0.03 and 0.05 s
are 2, 3 and 5 Euler steps. 0.05 s is the reading of the paper's literal 5.0 as 5 steps
(`elegant_mj.sim.literals`); dt/tau <= 0.5 keeps every value a stable, monotone decay.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass
from typing import Any

from elegant_mj.config import Config, set_value, validate
from elegant_mj.config.compare import flatten
from elegant_mj.config.io import to_dict
from elegant_mj.errors import ConfigError


@dataclass(frozen=True)
class Axis:
    """One parameter of the sweep and the values it takes (the others stay at the base)."""

    key: str
    """Dotted configuration field, e.g. `controller.epsilon`."""
    name: str
    """As the report and figures name it."""
    unit: str
    values: tuple[float, ...]

    @property
    def short(self) -> str:
        """The field's own name (`epsilon`), as point directories are named."""
        return self.key.rsplit(".", 1)[-1]


GRID: tuple[Axis, ...] = (
    # 1.5 u is the first specification's; 2.0 u the default (MODEL.md §5).
    Axis("controller.lift_reflex_height", "lift-reflex height", "u",
         (1.5, 1.75, 2.0, 2.25, 2.5)),
    # The paper's 0.1 and the calibrated default 2.5, with the span between and above.
    Axis("controller.epsilon", "ε", "1", (0.1, 0.5, 1.0, 2.0, 2.5, 4.0)),
    # a_act: the default 0.3 between a sixth and twice it.
    Axis("controller.learning_rate", "a_act", "1", (0.05, 0.1, 0.3, 0.6)),
    Axis("model.tau_flex", "τ_FLEX", "s", (0.02, 0.03, 0.05)),
    Axis("controller.lift_reflex_range", "lift-reflex range", "S", (0.8, 1.0, 1.2)),
)


def grid_dict(grid: tuple[Axis, ...]) -> list[dict[str, Any]]:
    return [{**asdict(a), "values": list(a.values)} for a in grid]




def with_values(cfg: Config, changes: dict[str, float]) -> Config:
    """A validated copy of `cfg` with `changes` (dotted keys) set: a ConfigError names a
    value outside its field's declared range."""
    c = copy.deepcopy(cfg)
    for key, v in changes.items():
        set_value(c, key, v)
    try:
        return validate(c)
    except ConfigError as exc:
        raise ConfigError(f"sweep grid: {', '.join(f'{k} = {v:g}' for k, v in changes.items())}"
                          f" is not a valid setting ({exc})") from None


def check_grid(cfg: Config, grid: tuple[Axis, ...]) -> None:
    """Every grid value valid for `cfg` (its field's declared range), every axis with at
    least two distinct values, no field twice."""
    keys = [a.key for a in grid]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"sweep grid names a field twice: {keys}")
    flat = flatten(to_dict(cfg))
    for a in grid:
        if a.key not in flat:
            raise ConfigError(f"sweep grid: no configuration field {a.key!r}")
        if len(set(a.values)) < 2 or len(set(a.values)) != len(a.values):
            raise ConfigError(f"sweep grid: {a.key} needs two or more distinct values, got "
                              f"{list(a.values)}")
        for v in a.values:
            with_values(cfg, {a.key: v})


def point_name(base: Config, changes: dict[str, float]) -> str:
    """A point's directory: its fields that differ from `base`, sorted (`default` if none), so
    that the same setting reached from two axes (or the search) is one point."""
    flat = flatten(to_dict(base))
    diff = sorted((k.rsplit(".", 1)[-1], v) for k, v in changes.items() if flat[k] != v)
    return ",".join(f"{k}={v:g}" for k, v in diff) or "default"

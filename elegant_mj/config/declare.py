"""One declaration per parameter: `param(default, unit=..., range=..., choices=...,
calibration=...)` is a dataclass field whose metadata holds everything else the project needs
to know of it. Validation, coercion, error messages, the calibration key and the help of the
command line all read it from here (`declared`, `check`, `coerce`), so a range or a choice is
written once, in the dataclass that declares the field.

Plain dataclasses, not pydantic: the configuration is imported by every command before the
heavy libraries, and `dataclasses` is already loaded by then (pydantic v2 adds about 0.1-0.2 s
of import); `dataclasses.asdict` keeps the field order, so config.toml round trips byte for
byte as before.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, Field, dataclass, field, fields, is_dataclass
from typing import Any

from elegant_mj.errors import ConfigError


@dataclass(frozen=True)
class Range:
    """The interval a number must lie in, closed unless `lo_open`/`hi_open`."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return bool(above and below)

    def __str__(self) -> str:
        return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                f"{')' if self.hi_open else ']'}")

    def dash(self) -> str:
        """As help texts write it: `0.2-1.5`."""
        return f"{self.lo:g}-{self.hi:g}"


SCALE = Range(0.2, 1.5)
"""Obstacle scale (height / 1.0 u): the paper's range, and the range the model builds."""
COUNT = Range(1, 10**7)
"""Trials or seeds of one run or experiment: more is a typo, not a plan."""


@dataclass(frozen=True)
class Param:
    """What a field's declaration says besides its name, type and default."""

    unit: str = ""
    range: Range | None = None
    """For a list, the range of every item."""
    choices: tuple[str, ...] | None = None
    calibration: bool = False
    """Part of the calibration key (`config.physics_key`): changing it recalibrates."""
    min_items: int = 0
    """For a list: the fewest items."""
    decimals: int | None = None
    """For a list whose items name run directories (`h0.2-seed-000`): the decimals of those
    names, at which no two items may look the same, or their runs would share a directory."""


def param(default: Any, *, unit: str = "", range: Range | None = None,
          choices: tuple[str, ...] | None = None, calibration: bool = False,
          min_items: int = 0, decimals: int | None = None) -> Any:
    """A dataclass field with its declaration. A list default is copied for each instance."""
    meta = {"param": Param(unit, range, choices, calibration, min_items, decimals)}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


KINDS = ("bool", "int", "float", "str", "list[int]", "list[float]")


def declaration(f: Field[Any]) -> Param:
    return f.metadata.get("param", Param())


def declared(cls: Any, prefix: str = "") -> dict[str, tuple[Field[Any], Param]]:
    """Every leaf field of a dataclass tree by dotted path, with its declaration."""
    out: dict[str, tuple[Field[Any], Param]] = {}
    for f in fields(cls):
        sub = f.default_factory if f.default_factory is not MISSING else None
        if sub is not None and is_dataclass(sub):
            out.update(declared(sub, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = (f, declaration(f))
    return out


def kind_of(f: Field[Any]) -> str:
    t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    if t not in KINDS:
        raise TypeError(f"field {f.name} has an undeclared kind {t!r}")  # a schema bug
    return t


def _number(path: str, value: Any, integer: bool) -> int | float:
    """`value` as an int or float; bools and strings that are not numbers are refused."""
    what = "an integer" if integer else "a number"
    if isinstance(value, bool):
        raise ConfigError(f"{path} must be {what}, got {value!r}")
    if isinstance(value, str):
        try:
            value = int(value) if integer else float(value)
        except ValueError:
            raise ConfigError(f"{path} must be {what}, got {value!r}") from None
    if integer:
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{path} must be {what}, got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    raise ConfigError(f"{path} must be {what}, got {value!r}")


def coerce(path: str, f: Field[Any], value: Any) -> Any:
    """`value` converted to the field's declared type, or a ConfigError naming `path`."""
    kind = kind_of(f)
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{path} must be true or false, got {value!r}")
    if kind in ("int", "float"):
        return _number(path, value, kind == "int")
    if kind == "str" and isinstance(value, str):
        return value
    raise ConfigError(f"{path} must be a string, got {value!r}")


def check(path: str, value: Any, p: Param) -> None:
    """Raise ConfigError unless `value` lies in the declared range and choices."""
    items = value if isinstance(value, list) else [value]
    if isinstance(value, list) and len(value) < p.min_items:
        raise ConfigError(f"{path} must list at least {p.min_items} value(s), got {value!r}")
    for v in items:
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{path} must be a finite number, got {v}")
        if p.range is not None and v not in p.range:
            raise ConfigError(f"{path} = {v} is out of range {p.range}")
        if p.choices is not None and v not in p.choices:
            raise ConfigError(f"{path} = {v!r} is not one of {', '.join(p.choices)}")
    if p.decimals is not None and isinstance(value, list):
        seen: dict[str, Any] = {}
        for v in value:
            tag = f"{v:.{p.decimals}f}"
            if tag in seen:
                raise ConfigError(f"{path} lists {seen[tag]!r} and {v!r}, which would share "
                                  f"their runs' directories (both {tag} at {p.decimals} "
                                  f"decimal(s)); give values that differ there")
            seen[tag] = v

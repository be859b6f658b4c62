"""Setting fields by dotted path, `--set key=value` overrides, and TOML load/save."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

import tomli_w

from elegant_mj.config.declare import coerce
from elegant_mj.config.presets import PRESETS
from elegant_mj.config.schema import Config
from elegant_mj.errors import ConfigError
from elegant_mj.files import write_text_atomic


def short_repr(value: Any, limit: int = 60) -> str:
    """repr() cut to one readable piece of an error line."""
    r = repr(value)
    return r if len(r) <= limit else r[: limit - 3] + "..."


_ATOMS = (str, int, float, type(None))


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    return value if isinstance(value, _ATOMS) else copy.deepcopy(value)


def to_dict(cfg: Config) -> dict[str, Any]:
    """`dataclasses.asdict(cfg)`, without its deep copy of every leaf: the fields hold plain
    numbers, strings and booleans, and asdict costs 0.3 ms a call, which every log and every
    unit of a batch pays several times (a test checks the two agree)."""
    return _plain(cfg)


def _field_types(obj: Any) -> dict[str, Any]:
    return {f.name: f for f in fields(obj)}


def set_value(cfg: Config, path: str, value: Any) -> None:
    """Set one field by its dotted path (`controller.epsilon`), coercing and checking its type."""
    parts = path.split(".")
    obj: Any = cfg
    for i, part in enumerate(parts):
        known = _field_types(obj)
        if part not in known:
            where = ".".join(parts[:i]) or "the top level"
            names = ", ".join(sorted(known))
            raise ConfigError(f"unknown configuration key {path!r} (in {where}: {names})")
        if i == len(parts) - 1:
            current = getattr(obj, part)
            if dataclasses.is_dataclass(current):
                raise ConfigError(f"{path} is a section; set one of its fields")
            setattr(obj, part, coerce(path, known[part], value))
        else:
            obj = getattr(obj, part)
            if not dataclasses.is_dataclass(obj):
                raise ConfigError(f"unknown configuration key {path!r}")


def _parse_literal(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ConfigError(f"--set value nested too deeply: {short_repr(text)}") from None


def apply_overrides(cfg: Config, overrides: list[str]) -> None:
    """Apply `key=value` strings, as given to `--set`."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        set_value(cfg, key.strip(), _parse_literal(text.strip()))


def _merge(cfg: Config, data: dict[str, Any], prefix: str = "") -> None:
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            obj: Any = cfg
            for part in path.split("."):
                known = _field_types(obj)
                if part not in known or not dataclasses.is_dataclass(getattr(obj, part)):
                    raise ConfigError(f"unknown configuration section {path!r}")
                obj = getattr(obj, part)
            _merge(cfg, value, prefix=f"{path}.")
        else:
            set_value(cfg, path, value)


def merge_dict(cfg: Config, data: dict[str, Any]) -> Config:
    """Apply a nested dict (as read from TOML) onto `cfg`; unknown keys raise ConfigError."""
    _merge(cfg, data)
    return cfg


MAX_CONFIG_BYTES = 1 << 20
"""A configuration file is a few kB; anything past 1 MiB is not one (and /dev/zero never ends)."""


def read_toml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """Parse a TOML file; every way it can be unreadable or malformed is a ConfigError."""
    p = Path(path)
    try:
        if not p.is_file():
            kind = "a directory" if p.is_dir() else "not a regular file"
            if not p.exists():
                raise ConfigError(f"{what} {p} does not exist")
            raise ConfigError(f"{what} {p} is {kind}")
        with open(p, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{what} {p} is larger than {MAX_CONFIG_BYTES >> 20} MiB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {p} is not UTF-8 text (byte {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"malformed TOML in {p}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"malformed TOML in {p}: tables or arrays nested too deeply") from None


def load_toml(path: str | Path, base: Config | None = None, what: str = "config file") -> Config:
    """Load a TOML file over `base` (or over the preset the file names, or the defaults)."""
    p = Path(path)
    data = read_toml(p, what)
    preset = data.get("preset")
    if preset is not None and (not isinstance(preset, str) or preset not in PRESETS):
        raise ConfigError(f"preset in {p} must be one of {', '.join(PRESETS)}, got "
                          f"{short_repr(preset)}")
    if base is None:
        base = PRESETS[preset or "default"]()
    try:
        _merge(base, data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return base


def save_toml(cfg: Config, path: str | Path) -> None:
    """Write the configuration atomically: a failed write leaves the old file as it was."""
    write_text_atomic(Path(path), tomli_w.dumps(to_dict(cfg)))

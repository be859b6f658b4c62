"""Field-by-field comparison of two configurations (what `--resume` checks)."""

from __future__ import annotations

from typing import Any

from elegant_mj.config.io import short_repr, to_dict
from elegant_mj.config.schema import Config


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"controller": {"epsilon": 1}} -> {"controller.epsilon": 1}."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def differences(saved: Config, new: Config) -> list[tuple[str, Any, Any]]:
    """(dotted key, saved value, new value) for every field that differs, sorted by key."""
    a, b = flatten(to_dict(saved)), flatten(to_dict(new))
    return [(k, a.get(k), b.get(k)) for k in sorted(a.keys() | b.keys()) if a.get(k) != b.get(k)]


def describe(diffs: list[tuple[str, Any, Any]]) -> str:
    """One phrase naming every differing field with both values."""
    return ", ".join(f"{k} (saved {short_repr(a, 30)}, given {short_repr(b, 30)})"
                     for k, a, b in diffs)

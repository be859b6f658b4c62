"""Each parameter is declared once (`config.declare.param`): its range, choices and
calibration flag live in its declaration, every check reads them from there, and no module
restates a declared range."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import re
from pathlib import Path

import pytest

from elegant_mj.config import Config, physics_key, save_toml, validate
from elegant_mj.config.declare import SCALE, Param, Range, declaration
from elegant_mj.config.validate import DECLARED
from elegant_mj.errors import ConfigError
from elegant_mj.experiments import reproduce_sizes
from elegant_mj.experiments.studies import course, gating, noise

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ("elegant_mj", "experiments", "controllers", "models")
DECLARING = {"elegant_mj/config/declare.py", "elegant_mj/config/schema.py"}
SIZE_CLASSES = (reproduce_sizes.QuickLearningSizes, reproduce_sizes.FootstepVarianceSizes,
                reproduce_sizes.WeightsSizeSizes, gating.Sizes, course.Sizes, noise.Sizes)


def _declared_ranges() -> list[Range]:
    out = [p.range for _f, p in DECLARED.values() if p.range is not None]
    out += [declaration(f).range for cls in SIZE_CLASSES for f in dataclasses.fields(cls)
            if declaration(f).range is not None]
    return [*out, SCALE]


def _generic(x: float) -> bool:
    """0, 1, 2, 0.5 and powers of ten stand in code for many things besides a range."""
    return x in (0.0, 1.0, 2.0, 0.5) or (
        x > 0 and abs(math.log10(x) - round(math.log10(x))) < 1e-9)


_NUM = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def restatements(text: str, ranges: list[Range]) -> list[tuple[int, str]]:
    """Lines of `text` that write a declared range's bounds side by side: two numbers with
    at most a short operator-and-name text between them (`0.2 <= x <= 1.5`, `[0.2, 1.5]`,
    `0.2-1.5`), in code, strings and comments alike. Ranges of generic numbers only
    ((0, 1], [1, 1000]) are left out: those pairs stand for many other things."""
    pairs = {(float(r.lo), float(r.hi)) for r in ranges
             if not (_generic(r.lo) and _generic(r.hi))}
    hits = []
    for n, line in enumerate(text.splitlines(), 1):
        nums = list(_NUM.finditer(line))
        for a, b in itertools.pairwise(nums):
            between = line[a.end():b.start()]
            if len(between) <= 25 and not set(between) & set("\"'{}:#"):
                if (float(a.group()), float(b.group())) in pairs:
                    hits.append((n, line.strip()))
    return hits


def test_no_module_restates_a_declared_range():
    ranges = _declared_ranges()
    found = []
    for d in LIBRARY:
        for path in sorted((ROOT / d).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel not in DECLARING:
                found += [f"{rel}:{n}: {line}" for n, line in
                          restatements(path.read_text(encoding="utf-8"), ranges)]
    assert not found, "declared ranges restated (read them from the declaration):\n" + (
        "\n".join(found))


def test_the_scan_finds_the_forms_a_range_was_restated_in():
    ranges = [SCALE]
    for text in ("if not (0.2 <= ob.scale <= 1.5):", 'help="obstacle scale, 0.2-1.5"',
                 'raise ValueError(f"outside [0.2, 1.5]")', "# scales 0.2 to 1.5"):
        assert restatements(text, ranges), text
    assert not restatements("x = [0.2, 0.6, 1.0, 1.4]; y = 1.5", ranges)


def test_every_field_is_declared_with_a_range_or_choices():
    for key, (f, p) in DECLARED.items():
        assert isinstance(p, Param), key
        if f.type in ("int", "float"):
            assert p.range is not None, f"{key} has no declared range"
        elif f.type == "str":
            assert p.choices, f"{key} has no declared choices"


@pytest.mark.parametrize("key", [k for k, (_f, p) in DECLARED.items() if p.range is not None])
def test_validation_reads_each_declared_range(key, monkeypatch):
    f, p = DECLARED[key]
    section, name = key.split(".") if "." in key else ("", key)
    cfg = Config()
    obj = getattr(cfg, section) if section else cfg
    default = getattr(obj, name)
    # A declaration that excludes the default must make validation refuse it, naming the
    # declared range: no other copy of the range decides.
    narrowed = dataclasses.replace(p, range=Range(default, default, lo_open=True))
    monkeypatch.setitem(DECLARED, key, (f, narrowed))
    with pytest.raises(ConfigError, match=re.escape(f"{key} = ")):
        validate(copy.deepcopy(cfg))
    monkeypatch.setitem(DECLARED, key, (f, p))
    validate(cfg)  # the real declaration accepts the default


def test_choices_are_read_from_the_declaration(monkeypatch):
    f, p = DECLARED["controller.gate"]
    monkeypatch.setitem(DECLARED, "controller.gate", (f, dataclasses.replace(p, choices=("x",))))
    with pytest.raises(ConfigError, match="not one of x"):
        validate(Config())


@pytest.mark.parametrize("key", [k for k, (f, _p) in DECLARED.items()
                                 if f.type in ("int", "float") and "." in k])
def test_the_calibration_key_follows_the_calibration_flags(key):
    """Changing a field changes the calibration key exactly when it is declared
    `calibration=True` (the key of every other setting stays: users' caches stay valid)."""
    _f, p = DECLARED[key]
    section, name = key.split(".")
    base = Config()
    if section == "world":  # the world's fields count in the kinematic world only
        base.world.kind = "kinematic"
    cfg = copy.deepcopy(base)
    obj = getattr(cfg, section)
    old = getattr(obj, name)
    new = old + 1 if isinstance(old, int) else old * 0.9 + 0.001
    if p.range is not None and new not in p.range:
        new = old - 1 if isinstance(old, int) else old * 0.9
    setattr(obj, name, new)
    assert (physics_key(cfg) != physics_key(base)) == p.calibration, key


def test_the_physical_worlds_keys_ignore_the_world_section():
    cfg = Config()
    cfg.world.timestep = 0.005
    assert physics_key(cfg) == physics_key(Config())
    cfg.world.kind = "kinematic"
    assert physics_key(cfg) != physics_key(Config())


def test_config_round_trips_through_toml_unchanged(tmp_path):
    from elegant_mj.config import load_toml, paper_preset

    for cfg in (Config(), paper_preset()):
        save_toml(cfg, tmp_path / "c.toml")
        back = load_toml(tmp_path / "c.toml")
        assert dataclasses.asdict(back) == dataclasses.asdict(cfg)
        save_toml(back, tmp_path / "d.toml")
        assert (tmp_path / "c.toml").read_bytes() == (tmp_path / "d.toml").read_bytes()


def test_to_dict_is_asdict():
    """`to_dict` skips asdict's deep copy of each leaf: the same dict, every value of the same
    type, and a copy (changing it leaves the configuration alone)."""
    from elegant_mj.config import paper_preset, to_dict

    cfg = paper_preset()
    cfg.course.enabled = True
    for c in (Config(), cfg):
        got, want = to_dict(c), dataclasses.asdict(c)
        assert repr(got) == repr(want)  # repr: a tuple is not a list, 1 is not 1.0
        got["controller"]["epsilon"] = -1.0
        assert c.controller.epsilon != -1.0

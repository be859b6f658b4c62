"""A unit of work (experiments/units.py): a frozen Unit, shipped to workers as its plain wire
form and rebuilt there, where a misspelt or missing key is an error."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.experiments.units import Unit, on_wire, unit_spec


def _unit(tmp_path, **kw) -> Unit:
    return unit_spec(Config(), tmp_path, "u", changes={"run.seed": 3}, **kw)


def test_the_wire_form_is_the_old_plain_dict_and_round_trips(tmp_path):
    u = _unit(tmp_path, post_trials=4)
    assert u.to_dict() == {"config": u.config, "dir": str(tmp_path / "u"), "name": "u",
                           "post_trials": 4}  # unset settings are not sent
    assert u.config["run"]["seed"] == 3
    full = _unit(tmp_path, snapshots=(2, 5), frozen_trials=7, post_changes={"a.b": 1})
    d = full.to_dict()
    assert (d["snapshots"], d["frozen"], d["post_changes"]) == ([2, 5], {"trials": 7},
                                                                 {"a.b": 1})
    assert Unit.from_dict(d) == full
    assert Unit.from_dict(pickle.loads(pickle.dumps(d))) == full
    assert on_wire(lambda unit: {"got": unit}, d) == {"got": full}


@pytest.mark.parametrize(("change", "msg"), [
    ({"post_trails": 3}, r"unknown key\(s\) \['post_trails'\]"),
    ({"frozen": {"trails": 3}}, "'frozen' is"),
])
def test_a_misspelt_key_is_an_error(tmp_path, change, msg):
    with pytest.raises(ConfigError, match=msg):
        Unit.from_dict({**_unit(tmp_path).to_dict(), **change})


def test_a_missing_key_is_an_error_and_a_unit_is_frozen(tmp_path):
    d = _unit(tmp_path).to_dict()
    del d["dir"]
    with pytest.raises(ConfigError, match=r"missing \['dir'\]"):
        Unit.from_dict(d)
    with pytest.raises(dataclasses.FrozenInstanceError):
        _unit(tmp_path).post_trials = 1  # type: ignore[misc]

"""Experiment and study sizes are typed declarations, checked before anything runs: a bool is
not a count, colliding heights and scales are named, study sizes under `reproduce --extended`
are checked before the reproduction starts, and an empty path is refused."""

from __future__ import annotations

import json

import pytest

from elegant_mj.cli import main
from elegant_mj.errors import ConfigError
from elegant_mj.experiments.reproduce_sizes import FULL, QUICK, SIZES_ENV, resolve_sizes
from elegant_mj.experiments.studies.run import STUDIES, all_sizes, sizes

STUDY_ENV = "ELEGANT_MJ_STUDY_SIZES"


@pytest.fixture
def nothing_runs(monkeypatch):
    """Any simulation, calibration or compilation fails the test.

    The commands' modules are imported first and every name bound to the real functions is
    patched: a module first imported inside the test (`from ... import calibrate`) kept the
    patch after monkeypatch's undo, and later tests in the same process failed on it."""
    import importlib
    import sys

    from elegant_mj.sim import calibration, world
    from elegant_mj.sim.trial import TrialRunner

    for name in ("elegant_mj.cli.commands", "elegant_mj.learners.compare",
                 "elegant_mj.env.loading", "elegant_mj.env.baselines", "elegant_mj.sim.runner"):
        importlib.import_module(name)

    def ran(*a, **k):
        raise AssertionError("something ran before the sizes were checked")

    monkeypatch.setattr(TrialRunner, "run", ran)
    real = {world.prepare_loop, calibration.calibrate}
    for mod in list(sys.modules.values()):
        if not getattr(mod, "__name__", "").startswith("elegant_mj"):
            continue
        for attr, value in list(vars(mod).items()):
            if callable(value) and value in real:
                monkeypatch.setattr(mod, attr, ran)


def _one_line(capsys, needle: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("elegant-mj: error:"), err
    assert needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("bad", [
    {"quick_learning": {"seeds": True}},
    {"footstep_variance": {"baseline_seeds": False}},
    {"weights_size": {"snapshots": [True]}},
    {"footstep_variance": {"heights": [True]}},
    {"quick_learning": {"trials": "120"}},
    {"quick_learning": {"trials": 120.0}},
])
def test_reproduce_sizes_refuse_bools_text_and_floats_as_counts(bad):
    with pytest.raises(ConfigError, match="size "):
        resolve_sizes(False, bad)


@pytest.mark.parametrize("name", list(STUDIES))
def test_study_sizes_refuse_bools(name, monkeypatch):
    monkeypatch.setenv(STUDY_ENV, json.dumps({name: {"seeds": True}}))
    with pytest.raises(ConfigError, match=f"size {name}.seeds must be a positive integer"):
        sizes(name, False)


def test_colliding_heights_and_scales_are_named():
    with pytest.raises(ConfigError, match=r"0\.2 and 0\.24"):
        resolve_sizes(False, {"footstep_variance": {"heights": [0.2, 0.24]}})
    with pytest.raises(ConfigError, match=r"1\.1 and 1\.14"):
        resolve_sizes(False, {"weights_size": {"scales": [1.1, 1.14]}})
    with pytest.raises(ConfigError, match=r"gating.scales lists 1\.2 and 1\.21"):
        sizes("gating", False, {"scales": [1.2, 1.21]})
    resolve_sizes(False, {"footstep_variance": {"heights": [0.2, 0.3]}})  # distinct: fine


def test_presets_are_the_declared_ones():
    assert resolve_sizes(False) == QUICK and resolve_sizes(True) == FULL
    for name, mod in STUDIES.items():
        assert sizes(name, True) == mod.SIZES["full"]


def test_colliding_heights_are_refused_before_anything_runs(tmp_path, monkeypatch, capsys,
                                                            nothing_runs):
    monkeypatch.setenv(SIZES_ENV, json.dumps({"footstep_variance": {"heights": [0.2, 0.24]}}))
    out = tmp_path / "r"
    assert main(["reproduce", "--out", str(out)]) == 2
    _one_line(capsys, "0.2 and 0.24")
    assert not out.exists()


def test_extended_checks_the_study_sizes_before_the_reproduction(tmp_path, monkeypatch,
                                                                 capsys, nothing_runs):
    monkeypatch.setenv(STUDY_ENV, json.dumps({"noise": {"post_trials": True}}))
    out = tmp_path / "r"
    assert main(["reproduce", "--extended", "--out", str(out)]) == 2
    _one_line(capsys, "noise.post_trials")
    assert not out.exists()
    monkeypatch.setenv(STUDY_ENV, json.dumps({"gating": {"scales": [0.8, 0.84]}}))
    with pytest.raises(ConfigError, match=r"0\.8 and 0\.84"):
        all_sizes(False)


@pytest.mark.parametrize("argv", [["reproduce", "--out", ""], ["study", "gating", "--out", " "],
                                  ["experiment", "quick-learning", "--out", ""],
                                  ["compare", "--learners", "bln", "--out", ""]])
def test_an_empty_path_is_refused(argv, tmp_path, monkeypatch, capsys, nothing_runs):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    _one_line(capsys, "--out is empty")
    assert list(tmp_path.iterdir()) == []

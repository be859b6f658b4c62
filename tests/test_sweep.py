"""`elegant-mj sweep`: a grid point is graded as `reproduce` grades it, a resume gives the same
results.json, and a resume with another grid or a damaged file is refused with one line.

Kinematic world, a two-value grid and tiny sizes: the numbers mean nothing, only the
machinery is tested.
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import pytest

from elegant_mj.config import Config, validate
from elegant_mj.errors import ConfigError, ResumeError
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.reproduce import reproduce
from elegant_mj.experiments.sweep import SEED_OFFSET, sweep, sweep_sizes
from elegant_mj.experiments.sweep_grid import GRID, Axis, check_grid

TINY = {"quick_learning": {"seeds": 2, "trials": 12},
        "footstep_variance": {"seeds": 1, "trials": 8, "post_trials": 6, "heights": [0.6, 1.4],
                              "baseline_trials": 6, "baseline_seeds": 1},
        "weights_size": {"seeds": 1, "trials": 10, "scales": [0.6, 1.1, 1.4],
                         "snapshots": [5], "frozen_trials": 5}}
AXIS = (Axis("controller.epsilon", "ε", "1", (2.5, 1.0)),)


def _cfg() -> Config:
    cfg = Config()
    cfg.world.kind = "kinematic"
    return validate(cfg)


def _run(out: Path, resume: bool = False, grid: tuple[Axis, ...] = AXIS) -> dict:
    return sweep(_cfg(), out, world="kinematic",
                 backend=Backend(workers=2, resume=resume, progress=False), sizes=TINY,
                 grid=grid)


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "s"
    _run(out)
    return out


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(src, dst)
    return dst


def test_a_point_is_graded_as_reproduce_grades_it(swept, tmp_path):
    """The sweep's epsilon = 1.0 point against `reproduce` of that setting, same sizes and
    seeds: the same claims, verdicts, per-seed shares and learning numbers."""
    results = json.loads((swept / "results.json").read_text())
    row = next(r for r in results["points"] if r["point"] == "epsilon=1")
    cfg = _cfg()
    cfg.controller.epsilon = 1.0
    cfg.run.seed = SEED_OFFSET
    rep = reproduce(cfg, tmp_path / "rep", sizes=sweep_sizes(False, TINY),
                    backend=Backend(workers=2, progress=False))
    from elegant_mj.experiments import report as R

    claims = [c for c in R.all_claims(rep) if not getattr(c, "setup", False)]
    assert [(c["claim"], c["verdict"]) for c in row["claims"]] == \
        [(c.claim, c.verdict) for c in claims]
    assert [c["seeds"] for c in row["claims"]] == [c.seeds for c in claims]
    s1 = rep["quick_learning"]
    assert row["last_error_trial"] == s1["last_error_trial"]
    assert row["errors_per_seed"] == s1["errors_per_seed"]


def test_a_resumed_sweep_writes_the_same_results(swept, tmp_path):
    out = _copy(swept, tmp_path)
    before = (out / "results.json").read_bytes()
    # As if killed: one point ungraded, one of its runs lost, the results not yet written.
    point = out / "kinematic" / "epsilon=1"
    (point / "point.json").unlink()
    shutil.rmtree(point / "exp1_quick_learning" / "seed-001")
    (out / "results.json").unlink()
    _run(out, resume=True)
    assert (out / "results.json").read_bytes() == before


def test_a_changed_grid_is_refused_on_resume(swept, tmp_path):
    out = _copy(swept, tmp_path)
    before = (out / "results.json").read_bytes()
    other = (Axis("controller.epsilon", "ε", "1", (2.5, 0.5)),)
    with pytest.raises(ResumeError) as e:
        _run(out, resume=True, grid=other)
    msg = str(e.value)
    assert "grid" in msg and "\n" not in msg
    assert (out / "results.json").read_bytes() == before


def test_the_command_line_refuses_other_sizes_in_one_line(swept, tmp_path, capsys):
    from elegant_mj.cli import main

    out = _copy(swept, tmp_path)
    code = main(["sweep", "--full", "--world", "kinematic", "--resume", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "cannot resume" in err and "sizes" in err


@pytest.mark.parametrize("name", ["sweep.json", "kinematic/default/point.json"])
def test_a_damaged_file_is_named_on_resume(swept, tmp_path, name):
    out = _copy(swept, tmp_path)
    (out / name).write_text('{"row": [1, 2')
    with pytest.raises(ResumeError) as e:
        _run(out, resume=True)
    msg = str(e.value)
    assert str(out / name) in msg and "\n" not in msg


def test_grid_values_are_checked_against_the_declared_ranges():
    check_grid(_cfg(), GRID)
    bad = (Axis("controller.learning_rate", "a_act", "1", (0.3, -1.0)),)
    with pytest.raises(ConfigError, match="learning_rate"):
        check_grid(_cfg(), bad)
    with pytest.raises(ConfigError, match="two or more"):
        check_grid(_cfg(), (Axis("controller.epsilon", "ε", "1", (1.0,)),))
    assert copy.deepcopy(GRID) == GRID


def test_conflicts_name_claims_that_never_hold_together():
    from elegant_mj.experiments.sweep_search import conflicts

    def row(point, *verdicts):
        return {"point": point, "claims": [{"section": "§", "claim": c, "verdict": v}
                                           for c, v in zip("ABC", verdicts, strict=True)]}

    rows = [row("p1", "yes", "no", "no"), row("p2", "no", "yes", "no"),
            row("p3", "yes", "partly", "no")]
    cf = conflicts(rows)
    assert cf["never_hold"] == ["§: C"]
    assert cf["exclusive_pairs"] == [{"claims": ["§: A", "§: B"],
                                      "holds_at": [["p1", "p3"], ["p2"]]}]


def test_the_search_grades_its_best_on_other_seeds(swept, tmp_path):
    from elegant_mj.experiments.sweep_search import run_search

    out = _copy(swept, tmp_path)
    results = json.loads((out / "results.json").read_text())
    found = run_search(_cfg(), out, results, sweep_sizes(False, TINY), full=False,
                       backend=Backend(workers=2, progress=False))
    (s,) = found
    assert s["axes"] == ["controller.epsilon"]
    assert {c["point"] for c in s["candidates"]} == {"default", "epsilon=1"}
    final = json.loads((out / s["final"]["dir"] / "config.toml").parent.joinpath(
        "results.json").read_text())
    assert [c["verdict"] for c in final["claims"] if not c.get("setup")] == \
        [c["verdict"] for c in s["final"]["claims"]]
    counted = sum(int(x.split()[0]) for x in s["final"]["tally"].split(";")[0].split(", "))
    assert counted == len(s["final"]["claims"])  # the set-up checks are not in the tally
    unit = json.loads(next((out / s["final"]["dir"]).glob("exp1*/seed-000/unit.json"))
                      .read_text())
    assert unit["config"]["run"]["seed"] == 0  # reproduce's seeds; the search's are 1000..


@pytest.mark.parametrize("name", [
    "kinematic/default/exp1_quick_learning/seed-000/trials.jsonl",
    "kinematic/default/exp1_quick_learning/seed-000/weights.npy",
    "kinematic/default/exp2_footstep_variance/h0.6-seed-000/post.jsonl",
    "kinematic/default/exp3_weights_vs_size/s1.4-seed-000/frozen-at-0005.jsonl",
    "kinematic/default/exp3_weights_vs_size/s0.6-seed-000/weights-at-0005.npy"])
def test_a_damaged_file_of_a_finished_run_is_named_on_resume(swept, tmp_path, name):
    # A point whose runs finished but whose grading did not (point.json gone): its runs'
    # files are read again, and a damaged one was an internal error (JSONDecodeError,
    # numpy's ValueError) after the other points had run. Now named before anything runs.
    out = _copy(swept, tmp_path)
    for p in out.rglob("point.json"):
        p.unlink()
    p = out / name
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(ResumeError) as e:
        _run(out, resume=True)
    msg = str(e.value)
    assert str(p) in msg and "damaged" in msg and "\n" not in msg
    assert not list(out.rglob("point.json"))  # nothing graded before the refusal

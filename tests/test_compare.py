"""`elegant-mj compare`: the learning criterion, each learner's run through the pool (a short
smoke test), the results on disk, a resumed compare's results, and one-line errors."""

from __future__ import annotations

import json

import pytest

from elegant_mj.cli import main
from elegant_mj.learners.criterion import criterion, is_error, window_rates


def test_criterion_needs_the_window_to_stay_below_the_limit():
    e = [True] * 10 + [False] * 60
    assert list(window_rates([1, 0, 1, 1], 2)) == [0.5, 0.5, 1.0]
    c = criterion(e, window=50, max_rate=0.05)
    # The first window with at most 2 errors in 50 ends at trial 58; it stays low to the end.
    assert c.trials == 58 and c.errors_on_the_way == 10 and c.errors_total == 10
    relapse = e + [True] * 5
    assert criterion(relapse, 50, 0.05).trials is None  # did not stay there
    assert criterion(relapse, 50, 0.05).errors_on_the_way == 15
    assert criterion([False] * 49, 50, 0.05).trials is None  # fewer trials than a window
    assert is_error(0, "cleared") is False
    assert is_error(1, "cleared") and is_error(0, "fell") and is_error(0, "timeout")


TINY = ["--set", "compare.cmaes_popsize=2", "--set", "compare.cmaes_trials_per_eval=2",
        "--set", "compare.es_pairs=1", "--set", "compare.ppo_n_steps=16",
        "--set", "compare.ppo_bl_n_steps=4", "--set", "compare.ppo_envs=2",
        "--set", "trial.timeout_cycles=3", "--set", "compare.eval_trials=1"]


def _results(out) -> dict[str, dict]:
    return {p.name: {k: v for k, v in json.loads(p.read_text()).items()
                     if k not in ("wall_s", "cpu_s")}
            for p in sorted((out / "results").glob("*.json"))}


def test_compare_runs_each_learner_and_a_resumed_compare_gives_the_same_results(tmp_path,
                                                                                 capsys):
    """Every learner runs its budget through the pool (2 workers); a compare whose runs were
    partly lost (one result deleted, as a kill would leave it) and resumed recomputes the same
    record, and the untouched ones are read back, not rerun."""
    out = tmp_path / "cmp"
    args = ["compare", "--learners", "bln,cmaes,es,ppo,ppo_bl", "--seeds", "1",
            "--budget-trials", "4", "--out", str(out), *TINY]
    assert main(args) == 0, capsys.readouterr().err
    first = _results(out)
    assert len(first) == 5
    for rec in first.values():
        assert rec["trials_run"] == 4 and len(rec["errors"]) == len(rec["physics_steps"]) == 4
        assert rec["trials"] is None  # 4 trials cannot fill a 50-trial window: "not reached"
        assert rec["errors_on_the_way"] == rec["errors_total"] == sum(rec["errors"])
    assert first["ppo-seed0.json"]["errors_total"] == 4  # raw Lift, untrained: never clears
    report = (out / "REPORT.md").read_text()
    rows = [ln for ln in report.splitlines() if "not reached within 4 trials (0 of 1" in ln]
    assert len(rows) == 5 and "curves.png" in report
    assert (out / "curves.png").stat().st_size > 1000 and (out / "config.toml").exists()
    results_json = (out / "results.json").read_bytes()
    capsys.readouterr()
    # Without --resume the directory is refused, and nothing changes.
    _one_line_error(capsys, main(args), "--resume")
    (out / "results" / "ppo_bl-seed0.json").unlink()
    stamp = (out / "results" / "bln-seed0.json").stat().st_mtime_ns
    assert main([*args, "--resume"]) == 0
    assert (out / "results" / "bln-seed0.json").stat().st_mtime_ns == stamp  # read back
    assert _results(out) == first  # ppo_bl recomputed: the same record
    assert (out / "results.json").read_bytes() == results_json


def _one_line_error(capsys, code: int, needle: str) -> None:
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("elegant-mj: error:") and needle in lines[0], lines[0]


def test_other_settings_in_the_same_directory_are_refused(tmp_path, capsys):
    out = tmp_path / "c"
    base = ["compare", "--learners", "bln", "--seeds", "1", "--out", str(out), "--set",
            "trial.timeout_cycles=3"]
    assert main([*base, "--budget-trials", "3"]) == 0
    before = (out / "results" / "bln-seed0.json").read_text()
    capsys.readouterr()
    _one_line_error(capsys, main([*base, "--budget-trials", "4", "--resume"]),
                    "other settings")
    assert (out / "results" / "bln-seed0.json").read_text() == before  # nothing lost


@pytest.mark.parametrize(("args", "needle"), [
    (["--learners", "bln,sac"], "--learners"),
    (["--workers", "0"], "--workers"),
    (["--set", "compare.cmaes_popsize=1", "--learners", "cmaes", "--budget-trials", "1"],
     "cmaes_popsize"),
    (["--learners", "bln,bln"], "twice"),
    (["--seeds", "0"], "--seeds"),
    (["--budget-trials", "0"], "--budget-trials"),
    (["--set", "compare.window=0"], "compare.window"),
])
def test_bad_input_is_one_line(tmp_path, capsys, args, needle):
    _one_line_error(capsys, main(["compare", "--out", str(tmp_path / "x"), *args]), needle)


def test_a_corrupt_result_is_a_one_line_error(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["compare", "--learners", "bln", "--seeds", "1", "--budget-trials", "2", "--out",
            str(out), "--set", "trial.timeout_cycles=3"]
    assert main(args) == 0
    (out / "results" / "bln-seed0.json").write_text("{not json")
    capsys.readouterr()
    _one_line_error(capsys, main([*args, "--resume"]), "bln-seed0.json")
    assert (out / "results" / "bln-seed0.json").read_text() == "{not json"  # left as it was


_TINY = ["--learners", "bln", "--seeds", "1", "--budget-trials", "3", "--set",
         "trial.timeout_cycles=2"]


@pytest.fixture(scope="module")
def finished_compare(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    assert main(["compare", *_TINY, "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(("damage", "needle"), [
    ("{not json", "unreadable"),
    ("[1, 2]", "a JSON list"),
    ('{"learner": "bln"}', "'seed' is missing"),
    ("WRONG_TYPES", "'trials' is missing or not int or NoneType"),
    ("OTHER_SEED", "it is bln seed 3"),
    ("SHORT_ERRORS", "'errors' is not one 0/1 per trial run"),
])
def test_a_damaged_result_on_resume_is_one_line_naming_it(damage, needle, finished_compare,
                                                          tmp_path, capsys):
    import shutil

    out = tmp_path / "cmp"
    shutil.copytree(finished_compare, out)
    path = out / "results" / "bln-seed0.json"
    rec = json.loads(path.read_text())
    text = {"WRONG_TYPES": json.dumps({**rec, "trials": "many"}),
            "OTHER_SEED": json.dumps({**rec, "seed": 3}),
            "SHORT_ERRORS": json.dumps({**rec, "errors": rec["errors"][:-1]})}.get(damage, damage)
    path.write_text(text)
    capsys.readouterr()
    assert main(["compare", *_TINY, "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln]
    assert len(lines) == 1 and str(path) in lines[0] and needle in lines[0], err
    assert path.read_text() == text  # left as it was

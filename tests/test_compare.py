"""`elegant-mj compare`: the learning criterion, each learner's run (PPO as a short smoke
test), the results on disk, resume, and one-line errors."""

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


def test_compare_runs_each_learner_and_resumes(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", "--learners", "bln,cmaes,ppo", "--seeds", "1", "--budget-trials", "6",
            "--out", str(out), "--set", "compare.cmaes_popsize=2",
            "--set", "compare.cmaes_trials_per_eval=2", "--set", "compare.ppo_n_steps=64"]
    assert main(args) == 0, capsys.readouterr().err
    for name in ("bln", "cmaes", "ppo"):
        rec = json.loads((out / "results" / f"{name}-seed0.json").read_text())
        assert rec["trials_run"] == 6 and len(rec["errors"]) == 6
        assert rec["trials"] is None  # 6 trials cannot fill a 50-trial window: "not reached"
        assert rec["errors_on_the_way"] == rec["errors_total"] == sum(rec["errors"])
    # The untrained PPO policy never clears: every one of its trials is an error.
    assert json.loads((out / "results" / "ppo-seed0.json").read_text())["errors_total"] == 6
    report = (out / "REPORT.md").read_text()
    assert report.count("not reached") == 3 and "curves.png" in report
    assert (out / "curves.png").stat().st_size > 1000 and (out / "config.toml").exists()
    first = capsys.readouterr().out
    # Resume: the same command reuses the finished runs (same results, no new work).
    stamp = (out / "results" / "ppo-seed0.json").stat().st_mtime_ns
    assert main(args) == 0
    assert (out / "results" / "ppo-seed0.json").stat().st_mtime_ns == stamp
    assert capsys.readouterr().out == first


def _one_line_error(capsys, code: int, needle: str) -> None:
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("elegant-mj: error:") and needle in lines[0], lines[0]


def test_other_settings_in_the_same_directory_are_refused(tmp_path, capsys):
    out = tmp_path / "c"
    base = ["compare", "--learners", "bln", "--seeds", "1", "--out", str(out)]
    assert main([*base, "--budget-trials", "3"]) == 0
    before = (out / "results" / "bln-seed0.json").read_text()
    capsys.readouterr()
    _one_line_error(capsys, main([*base, "--budget-trials", "4"]), "other settings")
    assert (out / "results" / "bln-seed0.json").read_text() == before  # nothing lost


@pytest.mark.parametrize(("args", "needle"), [
    (["--learners", "bln,sac"], "--learners"),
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
            str(out)]
    assert main(args) == 0
    (out / "results" / "bln-seed0.json").write_text("{not json")
    capsys.readouterr()
    _one_line_error(capsys, main(args), "bln-seed0.json")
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
    assert main(["compare", *_TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln]
    assert len(lines) == 1 and str(path) in lines[0] and needle in lines[0], err
    assert path.read_text() == text  # left as it was

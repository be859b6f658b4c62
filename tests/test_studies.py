"""The three studies end to end at tiny sizes, their measures, verdict and command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from elegant_mj.config import Config, ConfigError
from elegant_mj.errors import ResumeError
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.studies import common as U
from elegant_mj.experiments.studies import gating
from elegant_mj.experiments.studies.run import insert_section, run_study, sizes

ONE = Backend(workers=1, progress=False)
ONE_RESUMED = ONE.with_(resume=True)


def test_trials_to_criterion_and_measures():
    row = np.zeros(120)
    row[[0, 3, 10, 60, 61, 62]] = 1
    # Errors in trials 1, 4, 11, 61-63: trials 1-50 hold 3, trials 2-51 hold 2.
    assert U.trials_to_criterion(row) == 51
    row[[20, 30, 40]] = 1  # + trials 21, 31, 41: the first window with 2 is trials 62-111
    assert U.trials_to_criterion(row) == 111
    assert U.trials_to_criterion(np.ones(100)) is None
    m = U.seed_measures(np.vstack([row, np.ones(120)]))
    assert m["errors"] == [9, 120]
    assert m["final_error_rate"] == [0.0, 1.0]
    c = U.censored_ci([50, None], 120)
    assert c["not_reached"] == 1 and c["mean"] == (50 + 121) / 2


def test_ci_is_paired_and_can_exclude_zero():
    a = [10, 12, 11, 13, 12, 10, 11, 12, 13, 11]
    b = [x - 3 for x in a]
    d = U.ci95(a, b)
    assert d["mean"] == 3 and d["lo"] == d["hi"] == 3  # identical differences: no spread
    noisy = U.ci95([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert noisy["lo"] < 3.5 < noisy["hi"]
    assert U.ci95([]) ["mean"] is None


def _per(cont: list[int], gated: list[int]) -> dict:
    return {"1.2": {"continuous": {"errors": cont}, "stance": {"errors": gated},
                    "phase": {"errors": gated}}}


def test_gating_verdict_can_say_yes_and_no():
    more = [20, 25, 22, 30, 27, 24]
    fewer = [10, 12, 11, 14, 13, 12]
    assert gating.verdict(_per(more, fewer))["verdict"] == "yes"
    v = gating.verdict(_per(fewer, more))
    assert v["verdict"] == "no" and v["contradicting"] == 2
    assert gating.verdict(_per(fewer, fewer))["verdict"] == "no"


def test_sizes_are_checked(monkeypatch):
    assert sizes("gating", full=True)["seeds"] >= 10
    assert sizes("gating", full=True)["trials"] >= 300
    with pytest.raises(ConfigError):
        sizes("gating", False, {"seeds": 1})
    with pytest.raises(ConfigError):
        sizes("noise", False, {"sigmas": 3})
    monkeypatch.setenv("ELEGANT_MJ_STUDY_SIZES", '{"course": {"seeds": 0}}')
    with pytest.raises(ConfigError):
        sizes("course", False)
    monkeypatch.setenv("ELEGANT_MJ_STUDY_SIZES", "{not json")
    with pytest.raises(ConfigError):
        sizes("course", False)


def test_insert_section_before_the_method_notes():
    text = "# R\n\n## Claims\n\nx\n\n## Method notes\n\n- a\n"
    out = insert_section(text, "## Beyond the paper\n\nS\n", "\n## Method notes")
    assert out.index("## Beyond the paper") < out.index("## Method notes")
    again = insert_section(out, "## Beyond the paper\n\nT\n", "\n## Method notes")
    assert again.count("## Beyond the paper") == 1 and "T\n" in again and "\nS\n" not in again


TINY = {"gating": {"seeds": 2, "trials": 4, "scales": [1.2]},
        "course": {"seeds": 2, "course_trials": 2, "single_trials": 3, "test_trials": 2},
        "noise": {"seeds": 2, "trials": 3, "post_trials": 2}}


@pytest.mark.parametrize("name", ["gating", "course", "noise"])
def test_study_writes_its_report_and_resumes_to_the_same_results(name, tmp_path):
    out = tmp_path / name
    res = run_study(name, Config(), out, backend=ONE, size_override=TINY[name])
    first = (out / "results.json").read_bytes()
    assert json.loads(first)["study"] == name == res["study"]
    report = (out / "REPORT.md").read_text()
    for line in report.splitlines():
        if line.startswith("!["):
            assert (out / line.split("(")[1].rstrip(")")).is_file(), line
    assert (out / "config.toml").is_file() and (out / "REPORT.html").is_file()
    if name == "gating":
        again = run_study(name, Config(), out, backend=ONE_RESUMED,
                          size_override=TINY[name])
        assert (out / "results.json").read_bytes() == first
        assert again == json.loads(first)
        assert "temporal-gating hypothesis" in report
        per = res["per_scale"]["1.2"]
        assert set(per) == set(gating.CONDITIONS)
        assert len(per["swing"]["errors"]) == 2
    if name == "course":
        recs = U.records(out / "runs" / "single-seed-000" / "post.jsonl")
        assert len(recs) == 2 and all("obstacles" in r for r in recs)  # tested on courses
        train = U.records(out / "runs" / "single-seed-000" / "trials.jsonl")
        assert all("obstacles" not in r for r in train)  # trained on the one obstacle
        assert not np.load(out / "runs" / "untrained-seed-001" / "weights.npy").any()
    if name == "noise":
        cfgs = (out / "runs" / "dropout0.3-seed-000" / "config.toml").read_text()
        assert "range_dropout = 0.3" in cfgs


def test_study_command_line_errors(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    env = dict(os.environ, ELEGANT_MJ_STUDY_SIZES='{"gating": {"trials": -1}}')
    for argv, env_ in ((["study", "nonsense", "--out", str(tmp_path / "a")], None),
                       (["study", "gating", "--out", str(f)], None),
                       (["study", "gating", "--out", str(tmp_path / "d")], env)):
        r = subprocess.run([sys.executable, "-m", "elegant_mj", *argv], capture_output=True,
                           text=True, env=env_, timeout=300)
        assert r.returncode == 2, (argv, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("elegant-mj: error:"), r.stderr
    assert f.read_text() == "x"


def test_refused_study_resume_writes_nothing(tmp_path):
    # A resume with other settings is refused before config.toml is rewritten, so that a later
    # plain --resume still continues the study that is on disk.
    out = tmp_path / "gating"
    sz = {"seeds": 2, "trials": 2, "scales": [1.2]}
    run_study("gating", Config(), out, backend=ONE, size_override=sz)
    before = (out / "config.toml").read_bytes()
    other = Config()
    other.controller.epsilon = 1.0
    with pytest.raises(ResumeError, match=r"controller\.epsilon"):
        run_study("gating", other, out, backend=ONE_RESUMED,
                  size_override=sz)
    assert (out / "config.toml").read_bytes() == before
    run_study("gating", Config(), out, backend=ONE_RESUMED, size_override=sz)


def _tree(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_study_without_resume_refuses_a_finished_directory(tmp_path):
    # Like experiment and reproduce: starting again over finished runs would wipe them.
    out = tmp_path / "gating"
    sz = {"seeds": 2, "trials": 2, "scales": [1.2]}
    run_study("gating", Config(), out, backend=ONE, size_override=sz)
    before = _tree(out)
    with pytest.raises(ResumeError, match=r"already holds 16 run\(s\) of a study.*--resume"):
        run_study("gating", Config(), out, backend=ONE, size_override=sz)
    assert _tree(out) == before


def test_course_units_are_costed_by_their_trials_model(tmp_path):
    """The pool starts the longest units first: a unit trained on courses costs its trials
    at COURSE_TRIAL_COST each, so the full course study's 10 course units (150 course trials
    and 50 tests) go before the one-obstacle ones (300 trials and 50 course tests), whose
    trial count alone would have put them first and left a course unit as the straggler."""
    from elegant_mj.experiments.studies import course
    from elegant_mj.experiments.units import COURSE_TRIAL_COST, by_cost, unit_cost

    specs = course.plan(Config(), tmp_path, course.SIZES["full"])
    order = [os.path.basename(s.dir).split("-")[0] for s in by_cost(specs)]
    assert order == ["course"] * 10 + ["single"] * 10 + ["untrained"] * 10
    single = next(s for s in specs if "single" in s.dir)
    assert unit_cost(single) == 300 + 50 * COURSE_TRIAL_COST

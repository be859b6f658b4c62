"""The claims table gives the known answer for fabricated results: yes, partly, no, fragile.

Each test builds the summaries an experiment would write, with numbers chosen so that the
verdict follows from the paper's words and the stated criterion, renders the claims table,
and reads the verdict and the thresholds column back from the Markdown row.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from elegant_mj.experiments import report as R
from elegant_mj.experiments.verdicts import THRESHOLDS, ci, mean, spearman

# ---- reading the table ---------------------------------------------------------------------

def _row(results: dict[str, Any], claim_start: str) -> tuple[str, str]:
    """(verdict, thresholds column) of the table row whose claim starts with `claim_start`."""
    claims = R.all_claims(results)
    md = R.to_markdown([R.claims_table(claims), R.setup_table(claims)])
    rows = [ln for ln in md.splitlines() if f"| {claim_start}" in ln]
    assert len(rows) == 1, (claim_start, md)
    cells = rows[0].rstrip().rstrip("|").rstrip().split(" | ")
    return cells[-2], cells[-1]


def _assert_row(results: dict[str, Any], claim: str, verdict: str, fragile: bool) -> str:
    v, robust = _row(results, claim)
    assert v == verdict, (claim, v, robust)
    assert robust.startswith("fragile") is fragile, (claim, robust)
    return robust


# ---- Experiment 1 --------------------------------------------------------------------------

def _replay(before: int = 1, after: int = 0, outcome: str = "cleared", sb: float = 1.0,
            sa: float = 0.85, peak: float = 0.2, left: float = 0.1) -> dict[str, Any]:
    start = {"rel_bl": [0.0, peak / 2, peak, peak / 3], "peak": peak, "left": left * peak}
    return {"before_reflexes": before, "after_reflexes": after, "before_outcome": "cleared",
            "after_outcome": outcome, "min_stride_before": sb, "min_stride_after": sa,
            "fig4": [start] * 4}


def _exp1(error_trials: list[list[int]], replays: list[dict[str, Any]] | None = None,
          trials: int = 150) -> dict[str, Any]:
    replays = replays or [_replay() for _ in error_trials]
    return {"quick_learning": {"trials": trials, "extra": {"per_seed": replays,
                                                          "error_trials": error_trials}}}


AFTER_100 = "After about 100 trials, no more mistakes"


def test_no_errors_after_100_is_an_instance_on_the_seeds_that_err():
    early = [[1, 5, 30, 60 + s] for s in range(20)]
    _assert_row(_exp1(early), AFTER_100, "yes", fragile=False)
    # Fig. 5 shows one run: one seed of 20 erring at trial 140 does not make it untypical.
    one = [*early[:19], [3, 140]]
    _assert_row(_exp1(one), AFTER_100, "yes", fragile=False)
    # 4 of 10 stop by trial 110: partly; "yes" if the instance needs only a third.
    last = [92, 35, 51, 79, 141, 150, 135, 121, 130, 140]
    robust = _assert_row(_exp1([[1, x] for x in last]), AFTER_100, "partly", fragile=True)
    assert "instance 0.33: yes" in robust
    # 2 of 10: no (partly if the instance needs only a third, half of which is 0.165).
    robust = _assert_row(_exp1([[1, x] for x in [92, 35, *[140] * 8]]), AFTER_100, "no",
                         fragile=True)
    assert robust == "fragile: instance 0.33: partly"
    # The denominator: seeds that never err cannot show mistakes stopping. 10 such seeds and
    # 2 that err late are "no", not 10 of 12.
    _assert_row(_exp1([[]] * 10 + [[1, 140]] * 2), AFTER_100, "no", fragile=False)


def test_few_errors_and_performs_well_are_instances():
    few = [list(range(1, 11)) for _ in range(8)]  # 10 errors each, none after trial 40
    _assert_row(_exp1(few), "Remarkably few errors", "yes", fragile=False)
    _assert_row(_exp1(few), "The algorithm performs well", "yes", fragile=False)
    perfect_many = [[*range(1, 41, 2), 60, 80, 95] for _ in range(8)]  # 23, none after 100
    _assert_row(_exp1(perfect_many), "Remarkably few errors", "no", fragile=False)
    # Only the seeds whose performance becomes perfect can show few errors "before" it: 4
    # perfect seeds with 10 errors and 6 that still err at trial 140 with 30 are yes (4 of 4).
    still = [[*range(1, 30), 140] for _ in range(6)]
    _assert_row(_exp1(few[:4] + still), "Remarkably few errors", "yes", fragile=False)
    # No seed becomes perfect: nothing can show it.
    _assert_row(_exp1(still), "Remarkably few errors", "n/a", fragile=False)
    many = [[*range(1, 41, 2), 60, 80, 100, 120, 140] for _ in range(8)]  # 25, 5 late
    # 5 errors after trial 40 of 110 trials: rate 0.045, "well" at 0.05, not at 0.03.
    robust = _assert_row(_exp1(many), "The algorithm performs well", "yes", fragile=True)
    assert "well_rate 0.03: no" in robust


def test_fig3_and_fig4_claims_use_every_seed():
    seeds = [[1]] * 8
    good = [_replay() for _ in range(8)]
    _assert_row(_exp1(seeds, good), "The gait adapts successfully", "yes", fragile=False)
    # Half the seeds still hit the obstacle after learning: partly, and no if "partly" needs
    # more than half; fewer than half: no.
    half = good[:4] + [_replay(after=2, outcome="failed")] * 4
    robust = _assert_row(_exp1(seeds, half), "The gait adapts successfully", "partly",
                         fragile=True)
    assert robust == "fragile: partly_share 0.6: no"
    most = good[:2] + [_replay(after=1)] * 6
    _assert_row(_exp1(seeds, most), "The gait adapts successfully", "no", fragile=False)
    # bl is altered but never relaxes: partly (one of the claim's two parts holds).
    stuck = [_replay(left=0.9)] * 8
    _assert_row(_exp1(seeds, stuck), "As the robot moves toward", "partly", fragile=False)
    flat = [_replay(peak=0.01)] * 8
    _assert_row(_exp1(seeds, flat), "As the robot moves toward", "no", fragile=False)
    # Strides that lengthen: the Fig. 3 instance does not occur.
    longer = [_replay(sa=1.1)] * 8
    _assert_row(_exp1(seeds, longer), "In this instance, the stride", "no", fragile=False)


def test_fig3_stride_instance_counts_only_the_seeds_that_can_show_it():
    """The committed full run's numbers (issue 18): of 20 seeds, 5 needed no correction and
    3 had a stride below 0.95 S at w = 0 already; of the 12 that can, 7 shorten."""
    none = [_replay(before=0, sa=1.0)] * 5  # no reflex at w = 0: nothing to correct
    short = [_replay(sb=0.9, sa=0.9)] * 3  # already short at w = 0
    shorten = [_replay(sb=1.0, sa=0.9)] * 7
    keep = [_replay(sb=1.0, sa=1.0)] * 5
    replays = none + short + shorten + keep
    results = _exp1([[1]] * 20, replays)
    robust = _assert_row(results, "In this instance, the stride", "yes", fragile=True)
    assert "instance 0.67: partly" in robust
    c = next(c for c in R.all_claims(results) if c.claim.startswith("In this instance"))
    assert c.kind == "instance" and c.measured.startswith("7 of 12 ")
    assert "3 already had a stride < 0.95 S at w = 0 (seeds [5, 6, 7])" in c.measured
    assert "those that needed a correction" in c.criterion
    # Counted over all 20 seeds it would be 7 of 20, a "no" at the instance share.
    assert "over all 20 seeds 7 shorten one" in c.measured


# ---- Experiment 2 --------------------------------------------------------------------------

def _exp2(sd: np.ndarray, base: np.ndarray, error_trials: list[list[list[int]]] | None = None,
          heights: list[float] | None = None) -> dict[str, Any]:
    h = heights or [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4][: sd.shape[0]]
    errs = error_trials or [[[] for _ in range(sd.shape[1])] for _ in h]
    return {"footstep_variance": {
        "heights": h, "trials": 300, "post_trials": 200, "post_error_rate": [0.0] * len(h),
        "sd_per_seed": sd.tolist(), "training_error_trials": errs,
        "baseline": {"sd_per_seed": base.tolist()}}}


def _falling(heights: int = 7, seeds: int = 5, near: float = 0.12) -> np.ndarray:
    rng = np.random.default_rng(3)
    sd = np.empty((heights, seeds, 4))
    for i in range(heights):
        sd[i, :, :] = [near - 0.01 * i, 0.2 - 0.01 * i, 0.25 - 0.01 * i, 0.29 - 0.005 * i]
    return sd + rng.normal(0, 0.003, sd.shape)


UNIFORM = np.full((7, 2, 4), 0.289)


def test_footstep_claims_yes_and_no():
    sd = _falling()
    ok = _exp2(sd, UNIFORM)
    for claim in ("The SD of the footsteps decreases", "Burst-length modulation reduces",
                  "The uncertainty reduces with", "An unadapted gait gives",
                  "Footsteps are recorded over 200"):
        _assert_row(ok, claim, "yes", fragile=False)
    rising = sd[::-1, :, ::-1].copy()  # SD grows toward the obstacle and with height
    bad = _exp2(rising, np.full((7, 2, 4), 0.18))
    for claim in ("The SD of the footsteps decreases", "Burst-length modulation reduces",
                  "The uncertainty reduces with", "An unadapted gait gives"):
        _assert_row(bad, claim, "no", fragile=False)


def test_convergence_premise_counts_runs_and_is_fragile_in_between():
    sd = _falling()
    late = [[[] for _ in range(5)] for _ in range(7)]
    late[1][0], late[4][3], late[6][3] = [290], [280], [299]  # 3 of 35 runs err late
    robust = _assert_row(_exp2(sd, UNIFORM, late), "Footsteps are recorded over 200",
                         "partly", fragile=True)
    assert "few 0.05: no" in robust
    for row in late:
        row[:] = [[285]] * 5  # every run errs in its last 30 trials
    _assert_row(_exp2(sd, UNIFORM, late), "Footsteps are recorded over 200", "no", fragile=False)
    for row in late:
        row[:] = [[260]] * 5  # in the last 50 and 80, not in the last 30
    robust = _assert_row(_exp2(sd, UNIFORM, late), "Footsteps are recorded over 200", "no",
                         fragile=True)
    assert "tail 30: yes" in robust and "tail 80" not in robust


def test_dramatic_decrease_partly_when_only_mild():
    sd = _falling(near=0.26)  # near / far about 0.9 - 1.0: lower, not dramatically
    _assert_row(_exp2(sd, UNIFORM), "The SD of the footsteps decreases", "partly",
                fragile=False)


# ---- Experiment 3 --------------------------------------------------------------------------

def _w(zero_runs: dict[int, int], rng: np.random.Generator) -> list[float]:
    """A unit-norm weight vector, near zero in runs of the given length at the centres."""
    w = rng.choice([-1.0, 1.0], 40) * rng.uniform(0.2, 0.3, 40)
    for c, k in zero_runs.items():
        lo = c - k // 2
        w[lo:lo + k] = 0.0
    return list(w / np.linalg.norm(w))


def _scale(scale: float, runs: list[dict[int, int]], error_trials: list[list[int]],
           trials: int = 600, seed: int = 0, frozen: list[int] | None = None,
           frozen_trials: int = 200) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    out = {"scale": scale, "trials": trials, "w_per_seed": [_w(r, rng) for r in runs],
           "error_trials": error_trials, "seeds_all_zero": 0}
    if frozen is not None:
        out["frozen"] = {"trials": frozen_trials, "errors_per_seed": frozen}
    return out


WIDE = {5: 5, 15: 5, 25: 5}


def _exp3(at06: list[dict[int, int]], at11: list[dict[int, int]], at14: list[dict[int, int]],
          e14: list[list[int]] | None = None, e_small: list[list[int]] | None = None,
          f14: list[int] | None = None, frozen_trials: int = 200) -> dict[str, Any]:
    n = len(at06)
    return {"weights_size": {"per_scale": [
        _scale(0.6, at06, e_small or [[3]] * n, seed=1), _scale(1.1, at11, [[3]] * n, seed=2),
        _scale(1.4, at14, e14 or [[590]] * n, seed=3,
               frozen=[2] * n if f14 is None else f14, frozen_trials=frozen_trials)]}}


SCALE_11 = "Scale 1.1: these areas have decreased slightly."


def test_scale_11_claim_distinguishes_slightly_gone_and_equal():
    # 1.1 keeps every area, each narrower than at 0.6: decreased slightly.
    slight = {5: 4, 15: 4, 25: 4}
    _assert_row(_exp3([WIDE] * 6, [slight] * 6, [{}] * 6), SCALE_11, "yes", fragile=False)
    # One area left: more than slightly, still some.
    one = {15: 5}
    _assert_row(_exp3([WIDE] * 6, [one] * 6, [{}] * 6), SCALE_11, "partly", fragile=False)
    # Gone, and equal to 0.6: both contradict "decreased slightly".
    _assert_row(_exp3([WIDE] * 6, [{}] * 6, [{}] * 6), SCALE_11, "no", fragile=False)
    _assert_row(_exp3([WIDE] * 6, [WIDE] * 6, [{}] * 6), SCALE_11, "no", fragile=False)
    # Runs of exactly 3 cells: broad at broad_run 3, not at 4.
    edge = {5: 3, 15: 3, 25: 1}
    robust = _assert_row(_exp3([WIDE] * 6, [edge] * 6, [{}] * 6), SCALE_11, "yes",
                         fragile=True)
    assert "broad_run 4: no" in robust


def test_scale_14_claims_follow_the_seeds():
    claim_gone, claim_never = "Scale 1.4: these areas have disappeared.", "At scale 1.4 no"
    slight = {5: 4, 15: 4, 25: 4}
    paper = _exp3([WIDE] * 6, [slight] * 6, [{}] * 6, e14=[[560, 590]] * 6)
    _assert_row(paper, claim_gone, "yes", fragile=False)
    _assert_row(paper, claim_never, "yes", fragile=False)
    _assert_row(paper, "Scale 0.6: fairly broad", "yes", fragile=False)
    _assert_row(paper, "Smaller obstacles (0.6, 1.1)", "yes", fragile=False)
    # 5 of 6 seeds at 1.4 pass the frozen test without an error (perfect solutions), and 1.4
    # keeps a broad area in every seed.
    real = _exp3([WIDE] * 6, [{}] * 6, [{15: 4}] * 6, e14=[[10]] * 6, f14=[0, 0, 0, 2, 0, 0])
    _assert_row(real, claim_never, "no", fragile=False)
    _assert_row(real, claim_gone, "no", fragile=False)
    # One of 12 small-obstacle seeds (a 0.6 one) errs late: partly; at few = 0.05, no.
    small = [[3]] * 5 + [[590]]
    robust = _assert_row(_exp3([WIDE] * 6, [slight] * 6, [{}] * 6, e_small=small),
                         "Smaller obstacles (0.6, 1.1)", "partly", fragile=True)
    assert "few 0.05: no" in robust


def test_no_perfect_solution_is_judged_on_the_frozen_test():
    never = "At scale 1.4 no"
    # Error-free in the last 50 training trials, but one error each in 200 frozen trials:
    # no seed has a perfect solution, the claim holds.
    ok = _exp3([WIDE] * 6, [{}] * 6, [{}] * 6, e14=[[10]] * 6, f14=[1] * 6)
    _assert_row(ok, never, "yes", fragile=False)
    # Errors late in training, none in the frozen test: perfect solutions, the claim fails.
    bad = _exp3([WIDE] * 6, [{}] * 6, [{}] * 6, e14=[[599]] * 6, f14=[0] * 6)
    _assert_row(bad, never, "no", fragile=False)
    # Fewer frozen trials than the test needs: it cannot decide.
    _assert_row(_exp3([WIDE] * 6, [{}] * 6, [{}] * 6, f14=[0] * 6, frozen_trials=40),
                never, "n/a", fragile=False)


# ---- machinery -----------------------------------------------------------------------------

def test_every_threshold_a_claim_reads_is_varied_over_its_range():
    sd = _falling()
    results = {**_exp1([[1, 60]] * 4), **_exp2(sd, UNIFORM),
               **_exp3([WIDE] * 4, [{5: 4, 15: 4, 25: 4}] * 4, [{}] * 4)}
    claims = R.all_claims(results)
    assert len(claims) == 16
    used = {k for c in claims for k in c.sensitivity}
    assert {"zero_w", "half_window", "broad_run", "typical", "few", "tail"} <= used
    for c in claims:
        for k, rows in c.sensitivity.items():
            assert [x for x, _ in rows] == list(THRESHOLDS[k][1]), (c.claim, k)
    zones = next(c for c in claims if c.claim.startswith("Scale 1.1"))
    assert [x for x, _ in zones.sensitivity["zero_w"]] == [0.03, 0.04, 0.05, 0.06, 0.07, 0.08]
    md = R.to_markdown([R.sensitivity_table(claims)])
    assert "| zero_w | 0.03: " in md


def test_bootstrap_ci_and_spearman_are_scipys():
    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 0.5, 40)
    lo, hi = ci([x], mean, "test-mean")
    se = x.std(ddof=1) / np.sqrt(x.size)
    assert lo == pytest.approx(x.mean() - 1.96 * se, abs=0.4 * se)
    assert hi == pytest.approx(x.mean() + 1.96 * se, abs=0.4 * se)
    assert all(math.isnan(v) for v in ci([[1.0]], mean, "one"))  # one seed: no interval
    assert spearman([1, 2, 3, 4], [10, 30, 20, 40]) == pytest.approx(0.8)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)


def test_zero_zones_count_runs_in_windows():
    from elegant_mj.experiments.zones import zero_zones

    w = np.full(40, 0.2)
    w[4:7] = 0.01  # a run of 3 in the window of 5
    w[15] = 0.0  # a single cell in the window of 15
    z = zero_zones(w)
    assert [p["longest_run"] for p in z["windows"]] == [3, 1, 0]
    assert z["broad_areas"] == 1 and z["near_zero_in_windows"] == 4
    assert zero_zones(w, broad_run=4)["broad_areas"] == 0
    assert zero_zones(w, thr=0.005)["near_zero_in_windows"] == 1
    assert zero_zones(np.zeros(40))["all_zero"] and not z["all_zero"]


def _tables(text: str) -> list[list[str]]:
    """The markdown tables of `text`, each as its lines."""
    tables: list[list[str]] = []
    last = False
    for ln in text.splitlines():
        row = ln.startswith("|")
        if row and not last:
            tables.append([])
        if row:
            tables[-1].append(ln)
        last = row
    return tables


def test_readme_quotes_the_committed_report():
    """The claims summary in docs/RESULTS.md (the README's details) is the committed full
    run's, line for line: every paper claim in every column with its attribution, and the
    set-up checks; the README's own tallies are checked by tests/test_doc_figures.py."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    report = (root / "docs" / "reproduction" / "REPORT.md").read_text(encoding="utf-8")
    results = json.loads((root / "docs" / "reproduction" / "results.json").read_text())
    readme = (root / "docs" / "RESULTS.md").read_text(encoding="utf-8")
    assert "Preset: **full**" in report
    summary = report.split("## Summary\n")[1].split("\n## ")[0]
    claims, setup = _tables(summary)
    n_paper = sum(1 for c in results["claims"] if not c["setup"])
    assert len(claims) == 2 + n_paper + 1  # header, rule, claims, tally
    assert len(setup) == 2 + len(results["claims"]) - n_paper
    assert "\n".join(claims) in readme
    assert "\n".join(setup) in readme
    tally = summary.split("The claims table in short (")[1].split(")")[0]
    assert f"(full run: {tally})." in readme


def test_readme_names_each_physical_no_and_where_it_is_lost():
    """The README's table of the physical disagreements is the committed attribution: one
    row per physical "no", its verdict in every column and the column it is lost to."""
    from pathlib import Path

    from elegant_mj.experiments.attribution import KEYS

    root = Path(__file__).resolve().parents[1]
    results = json.loads((root / "docs" / "reproduction" / "results.json").read_text())
    readme = (root / "README.md").read_text(encoding="utf-8")
    block = readme.split("<!-- columns -->\n")[1].split("<!-- /columns -->")[0]
    rows = [[x.strip() for x in ln.strip().strip("|").split("|")]
            for ln in block.splitlines()[2:]]
    noes = [a for a in results["attribution"]
            if not a["setup"] and a["verdicts"]["physical"] == "no"]
    assert noes and len(rows) == len(noes)
    for row, a in zip(rows, noes, strict=True):
        assert row[0] == f"{a['section']}: {a['claim']}"
        assert row[1:-1] == [a["verdicts"][k] for k in KEYS]
        assert row[-1] == a["lost_to"]

"""Claim kinds, the Holm correction, the set-up table and the columns' attribution, on
hand-built results and verdicts."""

from __future__ import annotations

from typing import Any

import pytest

from elegant_mj.experiments import report as R
from elegant_mj.experiments import report_columns as RC
from elegant_mj.experiments.attribution import attribute, first_no, no_from
from elegant_mj.experiments.claim_kinds import bootstrap_p, holm, instance
from elegant_mj.experiments.verdicts import DEFAULTS, Claim, Th, evaluate


def test_holm_matches_a_worked_example():
    # Sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> 0.06 (the
    # running maximum). statsmodels' multipletests(p, method="holm") gives the same.
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == [1.0, 1.0]  # 0.5 x 2 capped at 1; 0.9 kept monotone with it
    assert holm([0.02]) == [0.02]  # a family of one: no correction
    assert holm([]) == []


def test_bootstrap_p_agrees_with_the_percentile_interval():
    import numpy as np

    d = np.linspace(-1.0, 0.03, 1000)  # 3 % of the resamples at or above 0
    assert bootstrap_p(d) == pytest.approx(0.06, abs=0.002)
    assert bootstrap_p(-d) == pytest.approx(0.06, abs=0.002)
    assert bootstrap_p(np.full(10, -1.0)) == 0.0


def _ci_claim(p: float, setup: bool = False):
    def fn(_results: dict[str, Any], th: Th) -> Claim:
        th["rho"]  # a threshold it reads, so that it has a sensitivity row
        return Claim("§x", f"claim with p {p}", "crit", "measured", "yes", kind="trend",
                     setup=setup, p_value=p, cap="partly")

    return fn


def test_holm_corrects_the_interval_based_verdicts_of_the_paper_claims_only():
    alone = evaluate([_ci_claim(0.03)], {})
    assert alone[0].verdict == "yes" and alone[0].p_holm == pytest.approx(0.03)
    # Two interval-based verdicts at p 0.03 and 0.04: Holm makes both 0.06, so neither
    # interval survives the correction and each "yes" falls to its cap, in every re-grade too.
    both = evaluate([_ci_claim(0.03), _ci_claim(0.04)], {})
    assert [c.verdict for c in both] == ["partly", "partly"]
    assert [c.p_holm for c in both] == pytest.approx([0.06, 0.06])
    assert all(v == "partly" for c in both for _, v in c.sensitivity["rho"])
    assert "Holm: p 0.03 -> 0.06 over 2 interval-based verdict(s)" in both[0].measured
    # A set-up check is not in the family: the paper claim alone stays significant.
    mixed = evaluate([_ci_claim(0.03), _ci_claim(0.04, setup=True)], {})
    assert mixed[0].verdict == "yes" and mixed[1].p_holm is None


def test_instance_grading_uses_the_stated_share():
    th = Th(DEFAULTS)
    assert instance(7, 12, th) == "yes"  # 0.58 >= 0.5
    assert instance(3, 12, th) == "partly"  # 0.25 >= 0.25
    assert instance(2, 12, th) == "no"
    assert instance(0, 0, th) == "n/a"  # no seed can show it


def _c(claim: str, verdict: str, setup: bool = False, fragile: bool = False
       ) -> dict[str, Any]:
    return Claim("§t", claim, "crit", "m", verdict, fragile=fragile, setup=setup,
                 kind="universal" if setup else "typical").to_dict()


def test_attribution_names_the_first_column_that_says_no():
    assert first_no({"kinematic_paper": "no", "kinematic_default": "no", "physical": "no"}) \
        == "kinematic_paper"
    assert first_no({"kinematic_paper": "yes", "kinematic_default": "no",
                     "physical": "no"}) == "kinematic_default"
    assert first_no({"kinematic_paper": "yes", "kinematic_default": "partly",
                     "physical": "no"}) == "physical"
    assert first_no({"kinematic_paper": "no", "kinematic_default": "no",
                     "physical": "partly"}) is None  # only a physical "no" is attributed
    cols = {
        "kinematic_paper": [_c("A", "no"), _c("B", "yes"), _c("C", "yes"), _c("D", "n/a"),
                            _c("E", "no")],
        "kinematic_default": [_c("A", "no"), _c("B", "no"), _c("C", "yes"), _c("D", "no"),
                              _c("E", "no")],
        "physical": [_c("A", "no"), _c("B", "no"), _c("C", "no"), _c("D", "no"),
                     _c("E", "yes")],
    }
    rows = {r["claim"]: r for r in attribute(cols)}
    assert rows["A"]["attributed_to"] == "the paper's world"
    assert rows["B"]["attributed_to"] == "our other defaults"
    assert rows["C"]["attributed_to"] == "the physics"
    assert rows["D"]["attributed_to"] == "our other defaults"  # the paper's world cannot decide
    assert rows["E"]["attributed_to"] is None
    assert rows["B"]["verdicts"] == {"kinematic_paper": "yes", "kinematic_default": "no",
                                     "physical": "no"}


def test_a_no_is_lost_where_the_run_of_noes_to_the_physical_leg_starts():
    v = {"kinematic_paper": "no", "kinematic_paper_rate": "yes", "kinematic_default": "no",
         "physical": "no"}
    assert first_no(v) == "kinematic_paper"
    assert no_from(v) == "kinematic_default"  # held at our learning speed, lost after it
    assert no_from({**v, "kinematic_default": "yes"}) == "physical"
    assert no_from({**v, "kinematic_paper_rate": "no"}) == "kinematic_paper"
    assert no_from({**v, "kinematic_paper_rate": "n/a"}) == "kinematic_paper"  # passed over
    assert no_from({**v, "kinematic_paper_rate": "partly"}) == "kinematic_default"
    assert no_from({**v, "physical": "partly"}) is None
    cols = {k: [_c("A", x)] for k, x in v.items()}
    (row,) = attribute(cols)
    assert row["attributed_to"] == "the paper's world"
    assert row["lost_to"] == "our other defaults"


def test_setup_checks_are_shown_apart_and_not_counted():
    claims = [_c("paper claim 1", "yes"), _c("paper claim 2", "no", fragile=True),
              _c("premise", "no", setup=True), _c("1/sqrt(12)", "no", setup=True)]
    assert RC.tally(claims) == "1 yes, 0 partly, 1 no; 1 fragile"
    results = {"columns": [{"key": k, "claims": claims, "sizes": {}}
                           for k in ("kinematic_paper", "kinematic_default", "physical")]}
    results["attribution"] = attribute({c["key"]: c["claims"] for c in results["columns"]})
    md = R.to_markdown([RC.three_columns(results), RC.setup_columns(results)])
    main, setup = md.split("| check of the set-up |")
    assert "premise" not in main and "1/sqrt(12)" not in main
    assert "premise" in setup and "1/sqrt(12)" in setup
    assert main.count("1 yes, 0 partly, 1 no; 1 fragile") == 3
    objs = [Claim(**c) for c in claims]
    table = R.to_markdown([R.claims_table(objs)])
    assert "premise" not in table and "paper claim 2" in table
    assert "premise" in R.to_markdown([R.setup_table(objs)])


def test_a_verdict_without_an_interval_has_no_p_value():
    import math
    import warnings

    import numpy as np

    from elegant_mj.experiments.verdicts import ci_p, mean

    # A seed whose value is undefined makes the resamples that draw it undefined: scipy gives
    # no interval, so the test that the interval stands for is not made either.
    x = np.array([1.0, 2.0, np.nan, 1.5, 2.5, 1.2, 0.9, 1.1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lo, hi, p = ci_p([x], mean, "undefined seed")
    assert math.isnan(lo) and math.isnan(hi) and math.isnan(p)
    lo, hi, p = ci_p([np.array([-1.0, -2.0, -1.5, -0.5, -1.2])], mean, "all below 0")
    assert hi < 0 and p < 0.05

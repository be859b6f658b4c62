"""The kinds of claim the paper makes, how each is graded, and the Holm correction.

- *instance*: a sentence about the single run a figure shows ("In this instance, the stride
  length is reduced", Figs 3, 5 and 7). It holds when the phenomenon occurs in a share
  `instance` of the seeds that *can* show it; each claim states how it chose that
  denominator (e.g. seeds that needed no correction cannot show a corrected stride).
- *typical* ("a typical encounter", "performs well") and *universal* ("we cannot find a
  solution", judged seed by seed): the rules of experiments/verdicts.py.
- *trend*: a correlation over sizes, graded on its value and its bootstrap interval.

Rows that are not the paper's claims (a premise of its protocol, a check of this project's
own set-up, an implication) are graded the same way but marked `setup`: the report shows
them in a separate table and leaves them out of the tally.

Where a verdict rests on a confidence interval, the interval's test is one of a family (the
paper's claims of one reproduction), so `holm` corrects those p-values for the family's size
before the verdict is final (experiments/verdicts.py, `evaluate`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

KINDS = ("instance", "typical", "universal", "trend", "check")
ALPHA = 0.05
"""Family-wise error rate of the verdicts that rest on confidence intervals."""


def record_seeds(th: Any, ok: int, n: int) -> None:
    """Keep [seeds that show it, seeds graded] on the thresholds object of the claim being
    graded, once: its first per-seed grading is its main criterion (verdicts.Th.seeds)."""
    if getattr(th, "seeds", False) is None and n:
        th.seeds = [int(ok), int(n)]


def instance(ok: int, can: int, th: Any) -> str:
    """yes: the phenomenon in at least a share `instance` of the seeds that can show it (the
    figure's run is representative of them); partly: in at least half that share; no:
    fewer; n/a when no seed can show it."""
    return share_verdict(th, ok, can, th["instance"], th["instance"] / 2)


def share_verdict(th: Any, ok: int, n: int, yes_at: float, partly_at: float) -> str:
    """yes when ok/n reaches `yes_at`, partly when it reaches `partly_at`, else no; n/a
    without seeds. Records the share for the sweep's per-seed cells."""
    record_seeds(th, ok, n)
    if n == 0:
        return "n/a"
    share = ok / n
    if share >= yes_at - 1e-12:
        return "yes"
    return "partly" if share >= partly_at - 1e-12 else "no"


def instance_words(th: Any, denominator: str) -> str:
    return (f"An instance claim, graded on the seeds that can show it ({denominator}): yes: "
            f">= {th['instance']:g} of them; partly: >= {th['instance'] / 2:g}; no: fewer")


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the input's order (Holm 1979).

    Sorted ascending, the k-th smallest of m is multiplied by (m - k + 1), a running maximum
    keeps them monotone, and each is capped at 1; a hypothesis is rejected at family-wise
    level a when its adjusted p-value is below a. Written here rather than imported from
    statsmodels (`multipletests(method="holm")`): it is these six lines, and statsmodels
    would add it, pandas and patsy to the install for them. tests/test_claim_kinds.py checks
    it against a worked example that statsmodels gives the same answer for."""
    p = np.asarray(p_values, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(adjusted, 1.0)
    return [float(x) for x in out]


def bootstrap_p(distribution: np.ndarray, null: float = 0.0) -> float:
    """Two-sided percentile-bootstrap p-value of `null`: twice the smaller tail share of the
    bootstrap distribution at or beyond it. A 95% percentile interval excludes `null`
    exactly when this is below 0.05, so the Holm-corrected test and the interval agree."""
    d = np.asarray(distribution, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float("nan")
    return float(min(1.0, 2.0 * min(np.mean(d >= null), np.mean(d <= null))))


RANK = {"yes": 2, "partly": 1, "no": 0}


def capped(verdict: str, cap: str | None) -> str:
    """The verdict, lowered to `cap` (a verdict that needs a significant test which failed)."""
    if cap is None or verdict not in RANK:
        return verdict
    return verdict if RANK[verdict] <= RANK[cap] else cap

"""Verdict machinery: claims, free thresholds, grading on seeds, bootstrap CIs, sensitivity.

A claim is a function `(results, th) -> Claim`. It reads every free constant through `th`, so
the machinery knows which constants a verdict depends on; `evaluate` grades each claim at the
default thresholds, then again under each value of each constant's stated range, one at a
time, and marks a verdict that changes "fragile".

Three kinds of claim recur (experiments/claim_kinds.py), each graded on seeds, never on a
median:
- *universal* ("no perfect solution is found"): yes when no seed contradicts it, partly when
  at most a share `few` of the seeds do, no otherwise;
- *typical* ("a typical encounter"): yes when a share `typical` of the seeds show it, partly
  when a share `partly_share` (half) do, no otherwise;
- *instance* ("In this instance...", the single run of Figs 3, 5 and 7): yes when a share
  `instance` of the seeds that can show it do (claim_kinds.instance).
A verdict that rests on a confidence interval is corrected for the number of such verdicts
among the paper's claims (Holm) in `evaluate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from scipy import stats

from elegant_mj.experiments.claim_kinds import ALPHA, capped, holm, record_seeds, share_verdict

# name: (default, range tried, what it is). Every number a verdict compares with is here.
THRESHOLDS: dict[str, tuple[float, tuple[float, ...], str]] = {
    "instance": (0.5, (0.33, 0.5, 0.67),
                 "share of the seeds that can show a figure's instance that makes it "
                 "representative"),
    "typical": (0.75, (0.67, 0.75, 0.8, 0.9),
                "share of seeds that makes a behaviour typical"),
    "partly_share": (0.5, (0.4, 0.5, 0.6),
                     "share of seeds below which a claim about typical behaviour is no"),
    "few": (0.1, (0.05, 0.1, 0.15, 0.2),
            "largest share of seeds contradicting a claim about every run that is still partly"),
    "about_100": (110, (100, 105, 110, 115, 120, 125), "'about 100 trials', as a last trial"),
    "about_40": (40, (30, 40, 50), "'about 40 training cycles', as a first trial judged"),
    "well_rate": (0.05, (0.03, 0.05, 0.08, 0.1), "error rate that is 'performing well'"),
    "few_errors": (15, (10, 12, 15, 18, 20), "errors per seed that are 'remarkably few'"),
    "short_stride": (0.95, (0.9, 0.93, 0.95, 0.97), "a stride below this (S) is 'reduced'"),
    "peak": (0.05, (0.03, 0.05, 0.08), "peak |bl - T_bl| / T_bl that is 'altered'"),
    "modulated": (0.02, (0.01, 0.02, 0.03), "|bl - T_bl| / T_bl that makes a cycle modulated"),
    "spread_cycles": (2, (2, 3), "modulated cycles that make the change 'gradual'"),
    "relaxed": (0.5, (0.3, 0.5, 0.7), "share of the peak left 3 cycles past the obstacle"),
    "tail": (50, (30, 50, 80), "trials at a run's end in which convergence is judged"),
    "dramatic": (0.7, (0.6, 0.7, 0.8), "SD(0,1] / SD(3,4] that is a 'dramatic' decrease"),
    "reduce": (0.8, (0.7, 0.8, 0.9), "learned / unadapted SD(0,1] that is 'reduced'"),
    "rho": (-0.5, (-0.3, -0.5, -0.7), "Spearman(height, SD) that is 'reduces with size'"),
    "uniform_tol": (0.03, (0.02, 0.03, 0.05), "S from 1/sqrt(12) that is 'about' (partly 2x)"),
    "zero_w": (0.05, (0.03, 0.04, 0.05, 0.06, 0.07, 0.08), "|w| below this is near zero"),
    "half_window": (3, (2, 3, 4), "a window is its centre +- this many cells"),
    "broad_run": (3, (2, 3, 4), "consecutive near-zero cells that make a broad area"),
    "slight_keep": (2, (2, 3), "broad areas (of 3) that 1.1 keeps for 'decreased slightly'"),
}
DEFAULTS = {k: v[0] for k, v in THRESHOLDS.items()}


class Th(dict):  # type: ignore[type-arg]
    """Threshold values that record which ones a claim read."""

    def __init__(self, values: dict[str, Any]) -> None:
        super().__init__(values)
        self.used: list[str] = []
        self.seeds: list[int] | None = None
        """[seeds that show the claim, seeds graded] of the first per-seed grading the claim
        called (`universal`, `typical`): its main criterion (later calls are fallbacks)."""

    def __getitem__(self, key: str) -> Any:
        if key not in self.used:
            self.used.append(key)
        return super().__getitem__(key)


@dataclass
class Claim:
    section: str
    claim: str
    criterion: str
    measured: str
    verdict: str
    sensitivity: dict[str, list[list[Any]]] = field(default_factory=dict)
    fragile: bool = False
    kind: str = "typical"
    """instance, typical, universal or trend (experiments/claim_kinds.py)."""
    setup: bool = False
    """Not a claim of the paper (a premise of its protocol, a check of our set-up, an
    implication): shown in the set-up table, not counted in the tally."""
    p_value: float | None = None
    """The p-value of the interval the verdict rests on, if it rests on one."""
    p_holm: float | None = None
    """That p-value Holm-corrected for the paper's claims that rest on intervals."""
    cap: str | None = None
    """What the verdict falls to when the corrected test is not significant."""
    seeds: list[int] | None = field(default=None, metadata={"results": False})
    """[seeds that show it, seeds graded] at the default thresholds (None for a claim not
    graded seed by seed): the per-seed share `elegant-mj sweep` writes in its heat map. Not
    part of `to_dict` (results.json of a reproduction is unchanged by it)."""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for f in fields(self):
            if f.metadata.get("results", True) is False:
                d.pop(f.name)
        return d

    def robustness(self) -> str:
        """'stable' or 'fragile: ...' naming each value at which the verdict differs."""
        if not self.sensitivity:
            return "no free threshold" if self.verdict != "n/a" else "n/a"
        flips = [f"{k} {_num(v)}: {verdict}" for k, rows in self.sensitivity.items()
                 for v, verdict in rows if verdict != self.verdict and verdict != "n/a"]
        return "fragile: " + "; ".join(flips) if flips else "stable"


ClaimFn = Callable[[dict[str, Any], Th], Claim]


def _num(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def evaluate(fns: Sequence[ClaimFn], results: dict[str, Any],
             th: dict[str, Any] | None = None, sensitivity: bool = True) -> list[Claim]:
    """Each claim at the default thresholds (or `th`), with its sensitivity to each constant
    it read, one at a time over the constant's range."""
    base = {**DEFAULTS, **(th or {})}
    out = []
    for fn in fns:
        t = Th(base)
        c = fn(results, t)
        c.seeds = t.seeds
        if sensitivity and c.verdict != "n/a":
            for key in t.used:
                rows = [[v, fn(results, Th({**base, key: v})).verdict]
                        for v in THRESHOLDS[key][1]]
                c.sensitivity[key] = rows
        out.append(c)
    _correct(out)
    for c in out:
        c.fragile = any(v != c.verdict and v != "n/a"
                        for rows in c.sensitivity.values() for _, v in rows)
    return out


def _correct(claims: list[Claim]) -> None:
    """Holm over the paper's claims whose verdict rests on an interval: each such verdict
    (and its re-grades under other thresholds) falls to its `cap` unless its corrected
    p-value is below ALPHA."""
    family = [c for c in claims if not c.setup and c.p_value is not None
              and math.isfinite(c.p_value)]
    for c, adj in zip(family, holm([c.p_value for c in family]), strict=True):
        c.p_holm = adj
        c.measured += (f"; Holm: p {c.p_value:.3g} -> {adj:.3g} over {len(family)} "
                       f"interval-based verdict(s), significant at {ALPHA:g}: "
                       f"{'yes' if adj < ALPHA else 'no'}")
        if adj >= ALPHA:
            c.verdict = capped(c.verdict, c.cap)
            for rows in c.sensitivity.values():
                for row in rows:
                    row[1] = capped(row[1], c.cap)


# ---- grading on seeds ---------------------------------------------------------------------

def universal(contradict: int, n: int, th: Th) -> str:
    record_seeds(th, n - contradict, n)
    if n == 0:
        return "n/a"
    if contradict == 0:
        return "yes"
    return "partly" if contradict / n <= th["few"] + 1e-12 else "no"


def typical(ok: int, n: int, th: Th) -> str:
    return share_verdict(th, ok, n, th["typical"], th["partly_share"])


def universal_words(th: Th) -> str:
    return (f"yes: every seed; partly: at most {th['few']:g} of the seeds contradict; no: "
            f"more")


def typical_words(th: Th) -> str:
    return (f"yes: >= {th['typical']:g} of the seeds; partly: >= {th['partly_share']:g}; no: "
            f"fewer")


# ---- 95% bootstrap confidence intervals over seeds ---------------------------------------

N_RESAMPLES = 2000
_CI_CACHE: dict[tuple[Any, ...], tuple[float, float, np.ndarray | None]] = {}


def ci(samples: Sequence[Any], statistic: Callable[..., Any],
       name: Hashable) -> tuple[float, float]:
    """95% percentile-bootstrap interval of `statistic` over the seeds (the last axis of each
    sample), seeded so that a report is reproducible byte for byte. (nan, nan) when a sample
    has fewer than 2 seeds. `name` and the samples key a cache (sensitivity re-grades reuse
    intervals), so `name` must hold whatever else `statistic` reads."""
    lo, hi, _ = _bootstrap(samples, statistic, name)
    return lo, hi


def ci_p(samples: Sequence[Any], statistic: Callable[..., Any], name: Hashable,
         null: float = 0.0) -> tuple[float, float, float]:
    """`ci` and the two-sided bootstrap p-value of `null` from the same resamples
    (claim_kinds.bootstrap_p): nan without an interval, 0 or 1 when every seed agrees."""
    from elegant_mj.experiments.claim_kinds import bootstrap_p

    lo, hi, dist = _bootstrap(samples, statistic, name)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        p = math.nan  # no interval (a resample's statistic undefined): no test either
    elif dist is None:
        p = math.nan if not math.isfinite(lo) else (1.0 if lo <= null <= hi else 0.0)
    else:
        p = bootstrap_p(dist, null)
    return lo, hi, p


def _bootstrap(samples: Sequence[Any], statistic: Callable[..., Any],
               name: Hashable) -> tuple[float, float, np.ndarray | None]:
    arrs = [np.asarray(s, dtype=float) for s in samples]
    key = (name, *(a.shape for a in arrs), *(a.tobytes() for a in arrs))
    if key in _CI_CACHE:
        return _CI_CACHE[key]
    res: tuple[float, float, np.ndarray | None]
    if any(a.shape[-1] < 2 for a in arrs):
        res = (math.nan, math.nan, None)
    elif all(np.all(a == a.reshape(-1)[0]) for a in arrs) and len(arrs) == 1:
        v = float(statistic(*arrs, axis=-1))
        res = (v, v, None)  # every seed the same: no spread to resample
    else:
        r = stats.bootstrap(tuple(arrs), statistic, n_resamples=N_RESAMPLES,
                            confidence_level=0.95, method="percentile", vectorized=True,
                            paired=False, rng=np.random.default_rng(20260101))
        res = (float(r.confidence_interval.low), float(r.confidence_interval.high),
               np.asarray(r.bootstrap_distribution))
    _CI_CACHE[key] = res
    return res


def median(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.median(x, axis=axis)


def mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


def with_ci(values: Sequence[float], stat: str = "median", nd: int = 2) -> str:
    """'1.23 [0.90, 1.50]': the statistic over seeds and its 95% bootstrap CI."""
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return "n/a"
    f = median if stat == "median" else mean
    v = float(f(a))
    lo, hi = ci([a], f, stat)
    if not math.isfinite(lo):
        return f"{v:.{nd}f} [CI n/a, 1 seed]"
    return f"{v:.{nd}f} [{lo:.{nd}f}, {hi:.{nd}f}]"


def share_ci(flags: Sequence[bool]) -> str:
    """'6 of 10 (0.60 [0.30, 0.90])': a count of seeds and the bootstrap CI of the share."""
    a = np.asarray(flags, dtype=float)
    if a.size == 0:
        return "0 of 0"
    lo, hi = ci([a], mean, "share")
    txt = f"{int(a.sum())} of {a.size}"
    if not math.isfinite(lo):
        return txt
    return f"{txt} (share {a.mean():.2f} [{lo:.2f}, {hi:.2f}])"


def spearman(x: Any, y: Any) -> float:
    """Spearman rank correlation of the finite pairs (scipy); NaN if fewer than 3 or no
    variation."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return float("nan")
    return float(stats.spearmanr(x[ok], y[ok]).statistic)


def fmt(x: float | None, nd: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"

"""§4.1 (Experiment 1, quick learning): the paper's claims as tests on every seed.

Reads `results["quick_learning"]`: the experiment's summary and, in `extra`, every seed's error
trials and its Fig. 3 / Fig. 4 replays (experiments/seed_replays.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from elegant_mj.experiments.verdicts import (
    Claim,
    Th,
    fmt,
    share_ci,
    typical,
    typical_words,
    universal,
    universal_words,
    with_ci,
)


def _s1(results: dict[str, Any]) -> dict[str, Any]:
    return results.get("quick_learning", {})


def _per_seed(results: dict[str, Any]) -> list[dict[str, Any]]:
    return _s1(results).get("extra", {}).get("per_seed", [])


def fig3_clears(results: dict[str, Any], th: Th) -> Claim:
    rows = [r for r in _per_seed(results) if r["before_reflexes"] > 0]
    ok = [r["after_reflexes"] == 0 and r["after_outcome"] == "cleared" for r in rows]
    v = typical(sum(ok), len(ok), th)
    seed0 = (_per_seed(results) or [None])[0]
    s0 = ("" if seed0 is None else f"; seed 0: {seed0['before_reflexes']} reflex(es) -> "
          f"{seed0['after_reflexes']}, {seed0['after_outcome']}")
    return Claim(
        "§4.1, Fig. 3", "The gait adapts successfully to clear the obstacle (a typical "
        "encounter before and after training).",
        "Per seed, its first start replayed with learning off: of the seeds that meet the "
        "obstacle with a reflex at w = 0, those that clear it with no reflex using their "
        f"learned w. {typical_words(th)}.",
        f"{share_ci(ok)} seeds that needed adaptation clear with no reflex "
        f"({len(_per_seed(results)) - len(rows)} needed none){s0}", v)


def fig3_stride(results: dict[str, Any], th: Th) -> Claim:
    cut = th["short_stride"]
    rows = [r for r in _per_seed(results)
            if r["min_stride_before"] is not None and r["min_stride_after"] is not None]
    ok = [r["min_stride_after"] < cut <= r["min_stride_before"] for r in rows]
    v = typical(sum(ok), len(ok), th)
    return Claim(
        "§4.1, Fig. 3", "In this instance, the stride length is reduced before stepping over "
        "the obstacle.",
        f"The instance is typical: per seed (its first start, as above), the shortest approach "
        f"stride is < {cut:g} S with the learned w and >= {cut:g} S with w = 0. "
        f"{typical_words(th)}.",
        f"{share_ci(ok)} seeds shorten a stride; shortest stride after learning "
        f"{with_ci([r['min_stride_after'] for r in rows])} S (median [95% CI]), before "
        f"{with_ci([r['min_stride_before'] for r in rows])} S", v)


def _fig4_seed(r: dict[str, Any], th: Th) -> tuple[float, float, float]:
    """Median over the seed's starts of (peak modulation, modulated cycles, share left)."""
    peaks, cycles, left = [], [], []
    for st in r["fig4"]:
        rel = np.asarray(st["rel_bl"], dtype=float)
        peaks.append(float(rel.max()) if rel.size else 0.0)
        cycles.append(int(np.sum(rel > th["modulated"])))
        left.append(st["left"] / st["peak"] if st["peak"] > 0 else 0.0)
    return float(np.median(peaks)), float(np.median(cycles)), float(np.median(left))


def fig4_relaxes(results: dict[str, Any], th: Th) -> Claim:
    per = [_fig4_seed(r, th) for r in _per_seed(results) if r.get("fig4")]
    gradual = [p >= th["peak"] and c >= th["spread_cycles"] for p, c, _ in per]
    relaxed = [g and left <= th["relaxed"] for g, (_, _, left) in zip(gradual, per, strict=True)]
    n = len(per)
    v = typical(sum(relaxed), n, th)
    if v == "no" and (typical(sum(gradual), n, th) == "yes"):
        v = "partly"  # altered gradually in a typical seed, but it does not relax back
    return Claim(
        "§4.1, Fig. 4", "As the robot moves toward the obstacle, the burst length is gradually "
        "altered, and after passing it relaxes back to its former value.",
        f"Per seed, four starts across 6-7 S replayed with its learned w (medians over starts):"
        f" peak |bl - T_bl| / T_bl >= {th['peak']:g}, over >= {th['spread_cycles']} cycles "
        f"above {th['modulated']:g}, and 3 cycles past the obstacle (the leg walks on) at most "
        f"{th['relaxed']:g} of the peak left. {typical_words(th)} (partly also: altered "
        "gradually in a typical seed but not relaxing).",
        f"{share_ci(relaxed)} seeds alter bl gradually and relax; {sum(gradual)} of {n} alter "
        f"it gradually; peak {with_ci([p for p, _, _ in per])}, modulated cycles "
        f"{with_ci([c for _, c, _ in per], nd=1)}, share left "
        f"{with_ci([x for _, _, x in per])} (medians over seeds [95% CI])", v)


def _error_trials(results: dict[str, Any]) -> list[list[int]]:
    return _s1(results).get("extra", {}).get("error_trials", [])


def no_errors_after_100(results: dict[str, Any], th: Th) -> Claim:
    trials = int(_s1(results).get("trials", 0))
    cut = th["about_100"]
    errs = _error_trials(results)
    last = [max(e, default=0) for e in errs]
    late = [x > cut for x in last]
    v = universal(sum(late), len(late), th) if trials >= cut + 10 else "n/a"
    return Claim(
        "§4.1", "After about 100 trials, no more mistakes are made in the gait.",
        f"A claim about every run: a seed contradicts it when it makes a mistake (a trial with "
        f"a reflex) after trial {cut:g}; needs >= {cut + 10:g} trials. {universal_words(th)}.",
        f"{share_ci(late)} seeds err after trial {cut:g} of {trials}; last-error trial per "
        f"seed {last}; median {with_ci(last, nd=1)}", v)


def performs_well_after_40(results: dict[str, Any], th: Th) -> Claim:
    trials = int(_s1(results).get("trials", 0))
    first = int(th["about_40"])
    rates = [sum(1 for t in e if t > first) / (trials - first) for e in _error_trials(results)] \
        if trials > first + 10 else []
    ok = [r <= th["well_rate"] + 1e-12 for r in rates]
    v = typical(sum(ok), len(ok), th) if rates else "n/a"
    return Claim(
        "§4.1, Fig. 5 caption", "The algorithm performs well after about 40 training cycles.",
        f"Per seed, the share of its trials after trial {first} with a reflex <= "
        f"{th['well_rate']:g}. {typical_words(th)}.",
        f"{share_ci(ok)} seeds perform well; error rate after trial {first} per seed "
        f"{with_ci(rates, 'mean', 3)} (mean [95% CI]), worst {fmt(max(rates, default=None), 3)}",
        v)


def few_errors(results: dict[str, Any], th: Th) -> Claim:
    errs = [len(e) for e in _error_trials(results)]
    ok = [e <= th["few_errors"] for e in errs]
    v = typical(sum(ok), len(ok), th)
    return Claim(
        "§4.1", "Remarkably few errors occur before the performance becomes perfect.",
        f"Per seed, at most {th['few_errors']:g} errors (trials with a reflex) in the run. "
        f"{typical_words(th)}.",
        f"{share_ci(ok)} seeds make few errors; errors per seed {errs}, median "
        f"{with_ci(errs, nd=1)}", v)


CLAIMS = (fig3_clears, fig3_stride, fig4_relaxes, no_errors_after_100, performs_well_after_40,
          few_errors)

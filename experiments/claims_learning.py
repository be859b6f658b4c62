"""§4.1 (Experiment 1, quick learning): the paper's claims as tests on every seed.

Reads `results["quick_learning"]`: the experiment's summary and, in `extra`, every seed's error
trials and its Fig. 3 / Fig. 4 replays (experiments/seed_replays.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from elegant_mj.experiments.claim_kinds import instance, instance_words
from elegant_mj.experiments.verdicts import (
    Claim,
    Th,
    fmt,
    share_ci,
    typical,
    typical_words,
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
        f"({len(_per_seed(results)) - len(rows)} needed none){s0}", v, kind="typical")


def fig3_stride(results: dict[str, Any], th: Th) -> Claim:
    cut = th["short_stride"]
    per = [{"seed": i, **r} for i, r in enumerate(_per_seed(results))]
    measurable = [r for r in per
                  if r["min_stride_before"] is not None and r["min_stride_after"] is not None]
    needed = [r for r in measurable if r["before_reflexes"] > 0]
    can = [r for r in needed if r["min_stride_before"] >= cut]
    ok = [r["min_stride_after"] < cut for r in can]
    already = [int(r["seed"]) for r in needed if r["min_stride_before"] < cut]
    anywhere = sum(1 for r in measurable if r["min_stride_after"] < cut <= r["min_stride_before"])
    return Claim(
        "§4.1, Fig. 3", "In this instance, the stride length is reduced before stepping over "
        "the obstacle.",
        f"Per seed, its first start replayed with learning off: the shortest approach stride "
        f"is < {cut:g} S with the learned w. "
        + instance_words(th, f"those that needed a correction (a reflex at w = 0) and whose "
                         f"shortest stride at w = 0 was >= {cut:g} S, so that a reduction "
                         f"can show") + ".",
        f"{share_ci(ok)} seeds that can show it shorten a stride; "
        f"{len(measurable) - len(needed)} needed no correction, {len(already)} already had a "
        f"stride < {cut:g} S at w = 0 (seeds {already}), {len(per) - len(measurable)} had "
        f"under two approach footfalls; over all {len(per)} seeds {anywhere} shorten one; "
        f"shortest stride after learning {with_ci([r['min_stride_after'] for r in can])} S "
        f"(median [95% CI]), before {with_ci([r['min_stride_before'] for r in can])} S",
        instance(sum(ok), len(ok), th), kind="instance")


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
    can = [x for x in last if x > 0] if trials >= cut + 10 else []
    ok = [x <= cut for x in can]
    at_end = sum(1 for x in last if x == trials)
    return Claim(
        "§4.1, Fig. 5", "After about 100 trials, no more mistakes are made in the gait.",
        f"Per seed, its last mistake (a trial with a reflex) is at trial {cut:g} or before; "
        f"needs >= {cut + 10:g} trials. "
        + instance_words(th, "those that make a mistake at all: a run without one shows no "
                         "mistakes stopping") + ".",
        f"{share_ci(ok)} seeds that err make no mistake after trial {cut:g} of {trials}; "
        f"{len(last) - len(can) if can else 0} never erred; {at_end} of {len(last)} still err "
        f"in their last trial; last-error trial per seed {last}; median "
        f"{with_ci(last, nd=1)}",
        instance(sum(ok), len(ok), th) if trials >= cut + 10 else "n/a", kind="instance")


def performs_well_after_40(results: dict[str, Any], th: Th) -> Claim:
    trials = int(_s1(results).get("trials", 0))
    first = int(th["about_40"])
    rates = [sum(1 for t in e if t > first) / (trials - first) for e in _error_trials(results)] \
        if trials > first + 10 else []
    ok = [r <= th["well_rate"] + 1e-12 for r in rates]
    v = instance(sum(ok), len(ok), th) if rates else "n/a"
    return Claim(
        "§4.1, Fig. 5 caption", "The algorithm performs well after about 40 training cycles.",
        f"Per seed, the share of its trials after trial {first} with a reflex <= "
        f"{th['well_rate']:g}. "
        + instance_words(th, f"every seed with more than {first + 10} trials can") + ".",
        f"{share_ci(ok)} seeds perform well; error rate after trial {first} per seed "
        f"{with_ci(rates, 'mean', 3)} (mean [95% CI]), worst {fmt(max(rates, default=None), 3)}",
        v, kind="instance")


def few_errors(results: dict[str, Any], th: Th) -> Claim:
    trials = int(_s1(results).get("trials", 0))
    tail = int(th["tail"])
    errs = _error_trials(results)
    perfect = [e for e in errs if not any(t > trials - tail for t in e)] \
        if trials > tail else []
    ok = [len(e) <= th["few_errors"] for e in perfect]
    v = instance(sum(ok), len(ok), th) if trials > tail else "n/a"
    return Claim(
        "§4.1, Fig. 5", "Remarkably few errors occur before the performance becomes perfect.",
        f"Per seed, at most {th['few_errors']:g} errors (trials with a reflex) before its "
        f"performance becomes perfect. "
        + instance_words(th, f"those whose performance does become perfect, with no error in "
                         f"their last {tail} trials") + ".",
        f"{share_ci(ok)} seeds that become perfect make few errors; {len(errs) - len(perfect)} "
        f"of {len(errs)} err in their last {tail} trials; errors per seed "
        f"{[len(e) for e in errs]}, median {with_ci([len(e) for e in errs], nd=1)}", v,
        kind="instance")


CLAIMS = (fig3_clears, fig3_stride, fig4_relaxes, no_errors_after_100, performs_well_after_40,
          few_errors)

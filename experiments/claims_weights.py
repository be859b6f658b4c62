"""§4.3 (Experiment 3, weights against obstacle size): the paper's claims as tests on seeds.

Reads `results["weights_size"]["per_scale"]`: per scale, every seed's weights (`w_per_seed`)
and error trials, so that the zero areas (experiments/zones.py) are recomputed under each
threshold the sensitivity analysis tries. `training_length` grades the same claims on the
snapshots taken after fewer trials (`by_trials`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from elegant_mj.experiments.claim_kinds import instance, instance_words
from elegant_mj.experiments.verdicts import (
    DEFAULTS,
    Claim,
    Th,
    ci,
    evaluate,
    fmt,
    median,
    share_ci,
    universal,
    universal_words,
    with_ci,
)
from elegant_mj.experiments.zones import CENTRES, zero_zones


def _scale(results: dict[str, Any], scale: float) -> dict[str, Any] | None:
    for ps in results.get("weights_size", {}).get("per_scale", []):
        if abs(ps["scale"] - scale) < 1e-9:
            return ps
    return None


def _zones(ps: dict[str, Any], th: Th) -> list[dict[str, Any]]:
    return [zero_zones(w, CENTRES, int(th["half_window"]), th["zero_w"], int(th["broad_run"]))
            for w in ps["w_per_seed"]]


def _defs(th: Th) -> str:
    return (f"Near zero: |w| < {th['zero_w']:g}; window: centre ± {th['half_window']} cells; "
            f"broad area: >= {th['broad_run']} consecutive near-zero cells in a window")


def _nz(zs: list[dict[str, Any]]) -> list[int]:
    return [z["near_zero_in_windows"] for z in zs]


def _tail_errors(ps: dict[str, Any], tail: int) -> list[int]:
    t = int(ps["trials"])
    return [sum(1 for x in e if x > t - tail) for e in ps["error_trials"]]


def areas_at_06(results: dict[str, Any], th: Th) -> Claim:
    a = _scale(results, 0.6)
    claim = ("Scale 0.6: fairly broad areas with no correction, centred about weight indices "
             "5, 15 and 25.")
    crit = (f"Per 0.6 seed: a broad area in each of the 3 windows (5, 15, 25) and near-zero "
            f"cells more frequent inside the windows than outside. "
            f"{instance_words(th, 'those whose weights learned at all (not all zero)')} "
            f"(partly also: >= 2 of 3 windows in that share). {_defs(th)}.")
    if a is None or a["seeds_all_zero"] == len(a["w_per_seed"]):
        return Claim("§4.3, Fig. 7A", claim, crit, "n/a (no 0.6 run learned)", "n/a",
                     kind="instance")
    zs = [z for z in _zones(a, th) if not z["all_zero"]]
    full = [z["broad_areas"] == 3 and z["concentration"] > 0 for z in zs]
    two = [z["broad_areas"] >= 2 and z["concentration"] > 0 for z in zs]
    v = instance(sum(full), len(zs), th)
    if v == "no" and instance(sum(two), len(zs), th) == "yes":
        v = "partly"
    return Claim(
        "§4.3, Fig. 7A", claim, crit,
        f"{share_ci(full)} seeds that learned have all 3 areas, {sum(two)} at least 2; broad "
        f"areas per seed {[z['broad_areas'] for z in zs]}; near-zero share inside - outside "
        f"{with_ci([z['concentration'] for z in zs])} (median [95% CI])", v, kind="instance")


def _diff_ci(a: list[int], b: list[int]) -> str:
    """Median of b minus median of a, with its 95% bootstrap CI (independent seeds)."""
    def stat(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
        return median(y, axis) - median(x, axis)

    d = float(np.median(b) - np.median(a))
    lo, hi = ci([a, b], stat, "median difference")
    return f"{d:+.1f} [{fmt(lo, 1)}, {fmt(hi, 1)}]"


_PAIRS = ("seeds k whose 0.6 run has a zero area to lose (>= 1 broad area) and whose {} run "
          "learned; each is compared with its own 0.6 run (the same seed's starts)")


def _pairs(a: dict[str, Any], b: dict[str, Any], th: Th
           ) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    return [(za, zb) for za, zb in zip(_zones(a, th), _zones(b, th), strict=False)
            if za["broad_areas"] >= 1 and not za["all_zero"] and not zb["all_zero"]]


def decreased_at_11(results: dict[str, Any], th: Th) -> Claim:
    a, b = _scale(results, 0.6), _scale(results, 1.1)
    keep = int(th["slight_keep"])
    claim = "Scale 1.1: these areas have decreased slightly."
    crit = (f"Per seed: fewer near-zero cells in the windows at 1.1 than in its 0.6 run, while "
            f"it keeps >= {keep} of the 3 broad areas. {instance_words(th, _PAIRS.format('1.1'))}"
            f" (partly also: fewer and >= 1 area kept, more than slightly, in that share). "
            f"{_defs(th)}.")
    if a is None or b is None:
        return Claim("§4.3, Fig. 7B", claim, crit, "n/a", "n/a", kind="instance")
    pairs = _pairs(a, b, th)
    fewer = [zb["near_zero_in_windows"] < za["near_zero_in_windows"] for za, zb in pairs]
    slight = [f and zb["broad_areas"] >= keep for f, (_, zb) in zip(fewer, pairs, strict=True)]
    some = [f and zb["broad_areas"] >= 1 for f, (_, zb) in zip(fewer, pairs, strict=True)]
    v = instance(sum(slight), len(pairs), th)
    if v == "no" and instance(sum(some), len(pairs), th) == "yes":
        v = "partly"
    za, zb = _zones(a, th), _zones(b, th)
    none = sum(1 for _, z in pairs if z["broad_areas"] == 0)
    return Claim(
        "§4.3, Fig. 7B", claim, crit,
        f"{share_ci(slight)} seeds that can show it decrease slightly, keeping >= {keep} broad "
        f"areas; {sum(some)} decrease keeping >= 1, {none} keep none; near-zero cells in "
        f"windows: 0.6 {with_ci(_nz(za), nd=1)} -> 1.1 {with_ci(_nz(zb), nd=1)} (medians "
        f"[95% CI]), change {_diff_ci(_nz(za), _nz(zb))}", v, kind="instance")


def gone_at_14(results: dict[str, Any], th: Th) -> Claim:
    a, b, c = (_scale(results, x) for x in (0.6, 1.1, 1.4))
    claim = "Scale 1.4: these areas have disappeared."
    crit = (f"Per seed: no broad area left at 1.4. {instance_words(th, _PAIRS.format('1.4'))}. "
            f"The trend over sizes (near-zero cells at 0.6, 1.1, 1.4) is reported, not graded: "
            f"the paper's sentence is about the 1.4 panel. {_defs(th)}.")
    if a is None or c is None:
        return Claim("§4.3, Fig. 7C", claim, crit, "n/a", "n/a", kind="instance")
    pairs = _pairs(a, c, th)
    gone = [zc["broad_areas"] == 0 for _, zc in pairs]
    za, zc = _zones(a, th), _zones(c, th)
    zb = _zones(b, th) if b is not None else None
    return Claim(
        "§4.3, Fig. 7C", claim, crit,
        f"{share_ci(gone)} seeds that can show it have no broad area at 1.4; broad areas per "
        f"seed {[z['broad_areas'] for z in zc]}; near-zero cells in windows (medians [95% CI]): "
        f"0.6 {with_ci(_nz(za), nd=1)}, 1.1 {'n/a' if zb is None else with_ci(_nz(zb), nd=1)}, "
        f"1.4 {with_ci(_nz(zc), nd=1)}", instance(sum(gone), len(gone), th), kind="instance")


_TAIL = int(DEFAULTS["tail"])
FROZEN_MIN = 200
"""Frozen test trials a seed must pass without error to count as a perfect solution."""


def never_perfect_at_14(results: dict[str, Any], th: Th) -> Claim:
    c = _scale(results, 1.4)
    claim = "At scale 1.4 no solution with perfect performance is found."
    frozen = (c or {}).get("frozen")
    n = int(frozen["trials"]) if frozen else 0
    crit = (f"A claim about every run, judged on a frozen test: after training, the learned w "
            f"runs >= {FROZEN_MIN} trials with learning off (starts from seeds disjoint from "
            f"training); a 1.4 seed contradicts it when it makes no error in them (a perfect "
            f"solution). {universal_words(th)}.")
    if c is None or not frozen:
        return Claim("§4.3", claim, crit, "n/a (no frozen test)", "n/a", kind="universal")
    errs = [int(x) for x in frozen["errors_per_seed"]]
    perfect = [e == 0 for e in errs]
    v = universal(sum(perfect), len(perfect), th) if n >= FROZEN_MIN else "n/a"
    short = "" if n >= FROZEN_MIN else f" (fewer than the {FROZEN_MIN} the test needs)"
    return Claim(
        "§4.3", claim, crit,
        f"{share_ci(perfect)} 1.4 seeds contradict it, error-free in {n} frozen trials after "
        f"{c['trials']} training trials{short}; frozen errors per seed {errs}; errors in the "
        f"last {_TAIL} training trials per seed {_tail_errors(c, _TAIL)}", v,
        kind="universal")


def perfect_when_small(results: dict[str, Any], th: Th) -> Claim:
    tail = int(th["tail"])
    small = [x for x in (_scale(results, 0.6), _scale(results, 1.1))
             if x is not None and int(x["trials"]) >= tail]
    claim = "Smaller obstacles (0.6, 1.1) are learned with perfect performance."
    crit = (f"A claim about every run: a 0.6 or 1.1 seed contradicts it when it errs in its last "
            f"{tail} trials. {universal_words(th)}.")
    if not small:
        return Claim("§4.3 (implied)", claim, crit, "n/a", "n/a", kind="universal", setup=True)
    per = {x["scale"]: _tail_errors(x, tail) for x in small}
    bad = [e > 0 for errs in per.values() for e in errs]
    txt = "; ".join(f"{sc}: errors per seed {errs}" for sc, errs in per.items())
    return Claim("§4.3 (implied)", claim, crit,
                 f"{share_ci(bad)} seeds contradict it, erring in their last {tail} trials; "
                 f"{txt}",
                 universal(sum(bad), len(bad), th), kind="universal", setup=True)


CLAIMS = (areas_at_06, decreased_at_11, gone_at_14, never_perfect_at_14, perfect_when_small)


def training_length(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The Exp. 3 claims graded on each snapshot (e.g. after 150, 300 and 600 trials), with
    their sensitivity: [{"trials": t, "claims": [Claim.to_dict(), ...]}]."""
    s3 = results.get("weights_size", {})
    out = []
    for snap in s3.get("by_trials", []):
        sub = {"weights_size": {"per_scale": snap["per_scale"]}}
        out.append({"trials": snap["trials"],
                    "claims": [c.to_dict() for c in evaluate(CLAIMS, sub)]})
    return out

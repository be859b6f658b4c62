"""§4.3 (Experiment 3, weights against obstacle size): the paper's claims as tests on seeds.

Reads `results["weights_size"]["per_scale"]`: per scale, every seed's weights (`w_per_seed`)
and error trials, so that the zero areas (experiments/zones.py) are recomputed under each
threshold the sensitivity analysis tries. `training_length` grades the same claims on the
snapshots taken after fewer trials (`by_trials`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from elegant_mj.experiments.verdicts import (
    Claim,
    Th,
    ci,
    evaluate,
    fmt,
    median,
    share_ci,
    typical,
    typical_words,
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
            f"cells more frequent inside the windows than outside. {typical_words(th)} (partly "
            f"also: >= 2 of 3 windows in a typical seed). {_defs(th)}.")
    if a is None or a["seeds_all_zero"] == len(a["w_per_seed"]):
        return Claim("§4.3, Fig. 7A", claim, crit, "n/a (no 0.6 run learned)", "n/a")
    zs = _zones(a, th)
    full = [z["broad_areas"] == 3 and z["concentration"] > 0 for z in zs]
    two = [z["broad_areas"] >= 2 and z["concentration"] > 0 for z in zs]
    v = typical(sum(full), len(zs), th)
    if v == "no" and typical(sum(two), len(zs), th) == "yes":
        v = "partly"
    return Claim(
        "§4.3, Fig. 7A", claim, crit,
        f"{share_ci(full)} seeds have all 3 areas, {sum(two)} at least 2; broad areas per "
        f"seed {[z['broad_areas'] for z in zs]}; near-zero share inside - outside "
        f"{with_ci([z['concentration'] for z in zs])} (median [95% CI])", v)


def _diff_ci(a: list[int], b: list[int]) -> str:
    """Median of b minus median of a, with its 95% bootstrap CI (independent seeds)."""
    def stat(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
        return median(y, axis) - median(x, axis)

    d = float(np.median(b) - np.median(a))
    lo, hi = ci([a, b], stat, "median difference")
    return f"{d:+.1f} [{fmt(lo, 1)}, {fmt(hi, 1)}]"


def decreased_at_11(results: dict[str, Any], th: Th) -> Claim:
    a, b = _scale(results, 0.6), _scale(results, 1.1)
    keep = int(th["slight_keep"])
    claim = "Scale 1.1: these areas have decreased slightly."
    crit = (f"Fewer near-zero cells in the windows at 1.1 than at 0.6 (medians over seeds), "
            f"while a typical 1.1 seed keeps >= {keep} of the 3 broad areas (partly: it keeps "
            f"1, more than slightly; no: none left, or not fewer). {_defs(th)}.")
    if a is None or b is None:
        return Claim("§4.3, Fig. 7B", claim, crit, "n/a", "n/a")
    za, zb = _zones(a, th), _zones(b, th)
    na, nb = float(np.median(_nz(za))), float(np.median(_nz(zb)))
    broad_b = float(np.median([z["broad_areas"] for z in zb]))
    if nb >= na:
        v = "no"
    else:
        v = "yes" if broad_b >= keep else ("partly" if broad_b >= 1 else "no")
    kept = [z["broad_areas"] >= keep for z in zb]
    none = sum(1 for z in zb if z["broad_areas"] == 0)
    return Claim(
        "§4.3, Fig. 7B", claim, crit,
        f"{share_ci(kept)} 1.1 seeds keep >= {keep} broad areas, {none} keep none; near-zero "
        f"cells in windows: 0.6 {with_ci(_nz(za), nd=1)} -> 1.1 {with_ci(_nz(zb), nd=1)} "
        f"(medians [95% CI]), change {_diff_ci(_nz(za), _nz(zb))}", v)


def gone_at_14(results: dict[str, Any], th: Th) -> Claim:
    a, b, c = (_scale(results, x) for x in (0.6, 1.1, 1.4))
    claim = "Scale 1.4: these areas have disappeared."
    crit = (f"Per 1.4 seed: no broad area. {typical_words(th)}; yes and partly also need fewer "
            f"near-zero cells in the windows at 1.4 than at 0.6, and yes no more than at 1.1 "
            f"(a trend with size; medians over seeds). {_defs(th)}.")
    if a is None or c is None:
        return Claim("§4.3, Fig. 7C", claim, crit, "n/a", "n/a")
    za, zc = _zones(a, th), _zones(c, th)
    zb = _zones(b, th) if b is not None else None
    na, nc = float(np.median(_nz(za))), float(np.median(_nz(zc)))
    nb = float(np.median(_nz(zb))) if zb is not None else None
    gone = [z["broad_areas"] == 0 for z in zc]
    v = typical(sum(gone), len(gone), th)
    if nc >= na:
        v = "no"
    elif v == "yes" and nb is not None and nc > nb:
        v = "partly"  # gone, but 1.4 keeps more near-zero cells than 1.1: no trend with size
    return Claim(
        "§4.3, Fig. 7C", claim, crit,
        f"{share_ci(gone)} 1.4 seeds have no broad area; broad areas per seed "
        f"{[z['broad_areas'] for z in zc]}; near-zero cells in windows (medians [95% CI]): 0.6 "
        f"{with_ci(_nz(za), nd=1)}, 1.1 {'n/a' if zb is None else with_ci(_nz(zb), nd=1)}, "
        f"1.4 {with_ci(_nz(zc), nd=1)}", v)


def never_perfect_at_14(results: dict[str, Any], th: Th) -> Claim:
    c = _scale(results, 1.4)
    tail = int(th["tail"])
    claim = "At scale 1.4 no solution with perfect performance is found."
    crit = (f"A claim about every run: a 1.4 seed contradicts it when it makes no error in its "
            f"last {tail} trials. {universal_words(th)}.")
    if c is None or int(c["trials"]) < tail:
        return Claim("§4.3", claim, crit, "n/a", "n/a")
    errs = _tail_errors(c, tail)
    perfect = [e == 0 for e in errs]
    return Claim(
        "§4.3", claim, crit,
        f"{share_ci(perfect)} 1.4 seeds contradict it, error-free in their last {tail} of "
        f"{c['trials']} trials; errors there per seed {errs}",
        universal(sum(perfect), len(perfect), th))


def perfect_when_small(results: dict[str, Any], th: Th) -> Claim:
    tail = int(th["tail"])
    small = [x for x in (_scale(results, 0.6), _scale(results, 1.1))
             if x is not None and int(x["trials"]) >= tail]
    claim = "Smaller obstacles (0.6, 1.1) are learned with perfect performance."
    crit = (f"A claim about every run: a 0.6 or 1.1 seed contradicts it when it errs in its last "
            f"{tail} trials. {universal_words(th)}.")
    if not small:
        return Claim("§4.3 (implied)", claim, crit, "n/a", "n/a")
    per = {x["scale"]: _tail_errors(x, tail) for x in small}
    bad = [e > 0 for errs in per.values() for e in errs]
    txt = "; ".join(f"{sc}: errors per seed {errs}" for sc, errs in per.items())
    return Claim("§4.3 (implied)", claim, crit,
                 f"{share_ci(bad)} seeds contradict it, erring in their last {tail} trials; "
                 f"{txt}",
                 universal(sum(bad), len(bad), th))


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

"""§4.2 (Experiment 2, footstep variance): the paper's claims as tests on every run.

A run is one (height, seed): trained, then recorded with learning off. Reads
`results["footstep_variance"]`, whose `sd_per_seed` is [height][seed][bin] (None where a bin
holds fewer than 2 footfalls).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from elegant_mj.experiments.verdicts import (
    Claim,
    Th,
    ci_p,
    fmt,
    share_ci,
    spearman,
    typical,
    typical_words,
    universal,
    universal_words,
    with_ci,
)

UNIFORM_SD = 1.0 / math.sqrt(12.0)


def _s2(results: dict[str, Any]) -> dict[str, Any]:
    return results.get("footstep_variance", {})


def _arr(x: Any) -> np.ndarray:
    return np.array(x, dtype=float)  # None -> nan


def converged(results: dict[str, Any], th: Th) -> Claim:
    s = _s2(results)
    trials, tail = int(s.get("trials", 0)), th["tail"]
    runs = [e for row in s.get("training_error_trials", []) for e in row]
    late = [any(t > trials - tail for t in e) for e in runs]
    post = int(s.get("post_trials") or 0)
    rec = [e / post for row in s.get("post_errors", []) for e in row] if post else []
    v = universal(sum(late), len(late), th) if trials >= tail else "n/a"
    return Claim(
        "§4.2 (premise)", "Footsteps are recorded over 200 trials after learning has converged.",
        f"A claim about every run: a training run (height x seed) has converged when it makes "
        f"no error in its last {tail} training trials. {universal_words(th)}. The recording "
        "trials run with learning off.",
        f"{share_ci(late)} runs still err in their last {tail} of {trials} training trials; "
        f"{s.get('post_trials')} recorded trials per run, error rate while recording "
        f"{with_ci(rec, 'mean', 3)} (mean over runs [95% CI])", v, kind="universal",
        setup=True)


def _run_ratios(sd: np.ndarray) -> np.ndarray:
    """SD(0,1] / SD(3,4] of every run (flattened [height x seed]), finite ones only."""
    near, far = sd[..., 0].ravel(), sd[..., -1].ravel()
    ok = np.isfinite(near) & np.isfinite(far) & (far > 0)
    return near[ok] / far[ok]


def sd_falls_near_obstacle(results: dict[str, Any], th: Th) -> Claim:
    s = _s2(results)
    ratio = _run_ratios(_arr(s.get("sd_per_seed", [])))
    dramatic = [r <= th["dramatic"] for r in ratio]
    lower = [r < 1.0 for r in ratio]
    n = len(ratio)
    v = typical(sum(dramatic), n, th)
    if v == "no" and typical(sum(lower), n, th) == "yes":
        v = "partly"  # lower near the obstacle in a typical run, but not dramatically
    return Claim(
        "§4.2, Fig. 6", "The SD of the footsteps decreases dramatically during the run-up to "
        "the obstacle.",
        f"Per run, SD in (0,1] S / SD in (3,4] S <= {th['dramatic']:g}. {typical_words(th)} "
        "(partly also: < 1 in a typical run).",
        f"{share_ci(dramatic)} runs fall dramatically, {sum(lower)} of {n} fall at all; ratio "
        f"per run {with_ci(ratio)} (median [95% CI])", v, kind="typical")


def learned_below_unadapted(results: dict[str, Any], th: Th) -> Claim:
    s = _s2(results)
    sd = _arr(s.get("sd_per_seed", []))
    base = _arr(s.get("baseline", {}).get("sd_per_seed", []))
    ratios: list[float] = []
    if sd.ndim == 3 and base.ndim == 3:
        for i in range(sd.shape[0]):
            b = base[i, :, 0]
            b = float(np.mean(b[np.isfinite(b)])) if np.isfinite(b).any() else math.nan
            ratios += [x / b for x in sd[i, :, 0] if math.isfinite(x) and b > 0]
    ok = [r <= th["reduce"] for r in ratios]
    below = [r < 1.0 for r in ratios]
    v = typical(sum(ok), len(ok), th)
    if v == "no" and typical(sum(below), len(below), th) == "yes":
        v = "partly"
    return Claim(
        "§4.2", "Burst-length modulation reduces the uncertainty of the foot position as the "
        "robot nears the obstacle.",
        f"Per run, its SD in (0,1] S / the unadapted gait's at that height (mean over baseline "
        f"seeds) <= {th['reduce']:g}. {typical_words(th)} (partly also: < 1 in a typical run).",
        f"{share_ci(ok)} runs reduce it, {sum(below)} of {len(below)} at all; ratio per run "
        f"{with_ci(ratios)} (median [95% CI])", v, kind="typical")


def _rho_stat(per_run: np.ndarray, heights: np.ndarray) -> Callable[..., np.ndarray]:
    """Spearman(height, SD averaged over seeds) for resampled seed indices (the bootstrap's
    sample is the seed index, so seed k's runs at every height move together), vectorized:
    Pearson (scipy) of the ranks (scipy)."""
    from scipy import stats

    def stat(idx: np.ndarray, axis: int = -1) -> np.ndarray:
        m = np.nanmean(per_run[:, idx.astype(int)], axis=-1)  # [height, ...resamples]
        r = stats.rankdata(m, axis=0)
        h = stats.rankdata(heights).reshape((-1,) + (1,) * (m.ndim - 1))
        return stats.pearsonr(np.broadcast_to(h, r.shape), r, axis=0).statistic

    return stat


def sd_falls_with_size(results: dict[str, Any], th: Th) -> Claim:
    s = _s2(results)
    heights = _arr(s.get("heights", []))
    sd = _arr(s.get("sd_per_seed", []))
    if sd.ndim != 3 or len(heights) < 3:
        return Claim("§4.2, Fig. 6", "The uncertainty reduces with increasing object size.",
                     "Needs >= 3 heights.", "n/a", "n/a")
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            per_run = np.nanmean(sd, axis=-1)  # [height, seed]: mean SD over bins
            mean_sd = np.nanmean(per_run, axis=1)
    rho = spearman(heights, mean_sd)
    key = ("rho", per_run.tobytes(), heights.tobytes())
    lo, hi, p = (ci_p([np.arange(per_run.shape[1])], _rho_stat(per_run, heights), key)
                 if math.isfinite(rho) else (math.nan, math.nan, math.nan))
    reps = [spearman(heights, per_run[:, j]) for j in range(per_run.shape[1])]
    neg = [r <= th["rho"] for r in reps if math.isfinite(r)]
    if not math.isfinite(rho):
        v = "n/a"
    else:
        v = "yes" if rho <= th["rho"] else ("partly" if rho < 0 else "no")
    # "yes" also needs the interval below 0: its p-value, Holm-corrected over the paper's
    # interval-based verdicts (verdicts.evaluate), must be below 0.05, else partly.
    return Claim(
        "§4.2, Fig. 6", "The uncertainty reduces with increasing object size.",
        f"Spearman correlation of height with the SD averaged over bins and seeds <= "
        f"{th['rho']:g}, and below 0 by its bootstrap test (seeds resampled; two-sided p "
        f"Holm-corrected over the claims that rest on an interval, < 0.05) (partly: < 0; "
        f"no: >= 0).",
        f"Spearman {fmt(rho)} [{fmt(lo)}, {fmt(hi)}] (95% CI); per seed replicate (seed k at every "
        f"height) {share_ci(neg)} <= {th['rho']:g}", v, kind="trend",
        p_value=None if not math.isfinite(p) else p, cap="partly")


def unadapted_uniform(results: dict[str, Any], th: Th) -> Claim:
    base = _arr(_s2(results).get("baseline", {}).get("sd_per_seed", []))
    tol = th["uniform_tol"]
    if base.ndim != 3:
        per_run = np.array([])
    else:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            per_run = np.nanmean(base, axis=-1).ravel()
        per_run = per_run[np.isfinite(per_run)]
    if per_run.size == 0:
        v, m = "n/a", math.nan
    else:
        m = float(np.mean(per_run))
        d = abs(m - UNIFORM_SD)
        v = "yes" if d <= tol else ("partly" if d <= 2 * tol else "no")
    within = [abs(x - UNIFORM_SD) <= tol for x in per_run]
    return Claim(
        "MODEL.md §6 (Fig. 6 scale)", "An unadapted gait gives an SD of about 1/sqrt(12) = "
        "0.29 S.",
        f"Unadapted (w = 0) SD, averaged over bins, runs and heights, within {tol:g} S of "
        f"0.289 (partly: {2 * tol:g}).",
        f"unadapted SD {with_ci(per_run, 'mean', 3)} S (mean over runs [95% CI]); "
        f"{share_ci(within)} baseline runs within {tol:g} S", v, kind="check", setup=True)


CLAIMS = (converged, sd_falls_near_obstacle, learned_below_unadapted, sd_falls_with_size,
          unadapted_uniform)

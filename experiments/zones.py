"""Zero-correction areas of a learned weight vector (§4.3, Fig. 7), as numbers.

The paper names "broad areas in which no correction takes place" centred about cell indices 5,
15 and 25 but gives no test; these are ours, and their thresholds are free constants that the
claims table varies (experiments/verdicts.py):
- a cell is *near zero* when |w_i| < zero_w (weights have unit norm once learning starts; 40
  equal weights would each be 0.16);
- the *window* of a centre c is cells c - half_window .. c + half_window;
- a window holds a *broad zero-correction area* when it holds at least broad_run consecutive
  near-zero cells;
- *concentration*: the near-zero fraction inside the windows minus that of the other cells up
  to the last window (a zone must stand out, not be the whole vector).
"""

from __future__ import annotations

from typing import Any

import numpy as np

CENTRES = (5, 15, 25)
HALF_WINDOW = 3
ZERO_W = 0.05
BROAD_RUN = 3


def longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for v in mask:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best


def zero_zones(w: Any, centres: tuple[int, ...] = CENTRES, half: int = HALF_WINDOW,
               thr: float = ZERO_W, broad_run: int = BROAD_RUN) -> dict[str, Any]:
    """Near-zero structure of one weight vector around the given centres."""
    w = np.asarray(w, dtype=float)
    near = np.abs(w) < thr
    n = near.size
    inside = np.zeros(n, dtype=bool)
    per: list[dict[str, int]] = []
    for c in centres:
        lo, hi = max(0, c - half), min(n, c + half + 1)
        inside[lo:hi] = True
        win = near[lo:hi]
        run = longest_run(win)
        per.append({"centre": c, "near_zero": int(win.sum()), "longest_run": run,
                    "broad": int(run >= broad_run)})
    last = min(n, max(centres) + half + 1)
    outside = ~inside[:last]
    in_frac = float(near[inside].mean()) if inside.any() else float("nan")
    out_frac = float(near[:last][outside].mean()) if outside.any() else float("nan")
    return {"windows": per, "near_zero_in_windows": int(sum(p["near_zero"] for p in per)),
            "broad_areas": int(sum(p["broad"] for p in per)),
            "inside_fraction": round(in_frac, 6), "outside_fraction": round(out_frac, 6),
            "concentration": round(in_frac - out_frac, 6),
            "all_zero": bool(np.all(w == 0.0))}

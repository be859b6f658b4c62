"""The sweep's search for a setting where every paper claim holds at once (issue 19, item 3).

In each world: the two parameters that flip the most claims in the one-at-a-time map
(`sweep_report.decisive`), every combination of their grid values (the others at the base),
graded at the search's sizes (SWEEP_SEARCH_FULL with `--full`, SWEEP_QUICK with `--quick`)
on the sweep's seeds (run.seed + SEED_OFFSET, ...), in DIR/search/WORLD/. A grid, not an
optimiser: at most 6 x 5 = 30 settings, each graded whole, is small enough to try every one,
and an exhaustive grid can say "none exists in this space" where a sampler could not.

The best setting (most claims "yes", then most "partly", then the earliest median last error)
is then graded by `reproduce` itself at its own sizes (`--full` with `sweep --full`) on
reproduce's own seeds (run.seed, run.seed + 1, ...), disjoint from the search's, so the search
cannot have tuned to them. If no setting makes every claim hold, the claims that never hold
together are named, with the settings where each holds.
"""

from __future__ import annotations

import copy
import itertools
from pathlib import Path
from typing import Any

from elegant_mj.config import Config
from elegant_mj.experiments import report as R
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.report_columns import paper
from elegant_mj.experiments.sweep_report import decisive

N_AXES = 2


def score(row: dict[str, Any]) -> tuple[int, int, float]:
    v = [c["verdict"] for c in row["claims"]]
    return (v.count("yes"), v.count("partly"), -float(row["median_last_error_trial"]))


def conflicts(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Claims that hold nowhere in `rows`, and pairs that each hold somewhere but never at
    the same setting, with the settings where each holds."""
    n = len(rows[0]["claims"])
    holds = [{r["point"] for r in rows if r["claims"][i]["verdict"] == "yes"} for i in range(n)]
    label = [f"{c['section']}: {c['claim']}" for c in rows[0]["claims"]]
    never = [label[i] for i in range(n) if not holds[i]]
    pairs = [{"claims": [label[i], label[j]], "holds_at": [sorted(holds[i]), sorted(holds[j])]}
             for i, j in itertools.combinations(range(n), 2)
             if holds[i] and holds[j] and not holds[i] & holds[j]]
    return {"never_hold": never, "exclusive_pairs": pairs}


def search_sizes(full: bool) -> dict[str, Any]:
    from elegant_mj.experiments.reproduce_sizes import resolve_sizes

    return resolve_sizes(full, None, presets_of=("sweep-quick", "search-full"))


def run_search(cfg: Config, out: Path, results: dict[str, Any], sz: dict[str, Any], *,
               full: bool, backend: Backend,
               timings: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The search in every world of `results` (the map's); `sz` are the map's sizes, which
    the search uses only if the caller overrode them (tests), else the search's own.
    `timings`, if given, receives the timing of each candidate's learning run run now (the
    final reproduction keeps its own timing.json)."""
    from elegant_mj.experiments.reproduce import reproduce
    from elegant_mj.experiments.sweep import points, run_points, sweep_sizes

    grid = {a["key"]: a for a in results["grid"]}
    own = sz == sweep_sizes(full)  # else the caller's overrides (tests) hold throughout
    ssz = search_sizes(full) if own else sz
    found = []
    for world in results["worlds"]:
        ranked = decisive(results, world)
        axes = [k for k, _ in ranked[:N_AXES]]
        combos = [dict(zip(axes, vs, strict=True))
                  for vs in itertools.product(*(grid[k]["values"] for k in axes))]
        pts = points(cfg, (world,), (), extra=combos)
        # Within the search (its own directory and sizes), a setting is one point however it
        # is reached; a resumed search keeps its finished runs and graded points.
        rows, ran, steps = run_points(pts, out / "search", ssz,
                                      backend=backend.with_(resume=True),
                                      desc=f"search ({world})")
        if timings is not None:
            timings.extend(ran)
        best = max(rows, key=score)
        every = [r["point"] for r in rows if all(c["verdict"] == "yes" for c in r["claims"])]
        final_cfg = copy.deepcopy(next(p["cfg"] for p in pts if p["point"] == best["point"]))
        final_cfg.run.seed = cfg.run.seed  # reproduce's own seeds, not the search's
        fdir = out / "search" / world / "final"
        final = reproduce(final_cfg, fdir, full=full,
                          backend=backend.with_(resume=backend.resume and fdir.exists()),
                          sizes=None if own else sz)
        found.append({
            "world": world, "axes": axes, "flips_per_axis": ranked, "sizes": ssz,
            "training_physics_steps": steps,
            "candidates": [{"point": r["point"], "changes": r["changes"],
                            "tally": R.tally([c["verdict"] for c in r["claims"]]),
                            "yes": score(r)[0], "partly": score(r)[1],
                            "median_last_error_trial": r["median_last_error_trial"]}
                           for r in rows],
            "every_claim_holds_at": every,
            "best": {"point": best["point"], "changes": best["changes"],
                     "search_tally": R.tally([c["verdict"] for c in best["claims"]])},
            "final": {"dir": str(fdir.relative_to(out)), "preset": final["preset"],
                      "seeds_from": final_cfg.run.seed,
                      "tally": R.tally([c["verdict"] for c in paper(final["claims"])]),
                      "claims": [{"section": c["section"], "claim": c["claim"],
                                  "verdict": c["verdict"], "measured": c["measured"]}
                                 for c in paper(final["claims"])]},
            "conflicts": conflicts(rows)})
    return found


def _sizes(sz: dict[str, Any]) -> str:
    return "; ".join(f"{k}: " + ", ".join(f"{kk} {vv}" for kk, vv in v.items())
                     for k, v in sz.items())


def search_blocks(search: list[dict[str, Any]]) -> list[Any]:
    b: list[Any] = [R.heading("Search: a setting where every paper claim holds")]
    for s in search:
        b.append(R.heading(f"{s['world']} world", 3))
        b.append(R.para(
            f"Searched every combination of {' x '.join(f'`{k}`' for k in s['axes'])} (the "
            f"parameters that flip the most claims: " + ", ".join(
                f"{k.rsplit('.', 1)[-1]} {n}" for k, n in s["flips_per_axis"]) + "). "
            + (f"Every claim holds at: {', '.join(s['every_claim_holds_at'])}."
               if s["every_claim_holds_at"] else
               "No searched setting makes every claim hold at once.")))
        b.append(R.table(["setting", "tally (search seeds)", "median last-error trial"],
                         [[c["point"], c["tally"], f"{c['median_last_error_trial']:g}"]
                          for c in sorted(s["candidates"], key=lambda c: (-c["yes"],
                                                                          -c["partly"]))]))
        cf = s["conflicts"]
        if not s["every_claim_holds_at"]:
            items = [f"never holds in the searched space: {c}" for c in cf["never_hold"]]
            items += [f"{p['claims'][0]} (holds at {', '.join(p['holds_at'][0])}) never "
                      f"together with {p['claims'][1]} (holds at "
                      f"{', '.join(p['holds_at'][1])})" for p in cf["exclusive_pairs"]]
            b.append(R.bullets(items or ["no single claim or pair excludes the rest; the "
                                         "best setting falls short on several at once"]))
        f = s["final"]
        b.append(R.para(
            f"Best setting: {s['best']['point']} ({s['best']['search_tally']} on the search's "
            f"seeds at sizes {_sizes(s['sizes'])}). Graded by `reproduce --{f['preset']}` on "
            f"its own seeds (from {f['seeds_from']}, disjoint from the search's), in "
            f"{f['dir']}: {f['tally']}."))
        b.append(R.table(["claim", "verdict", "measured"],
                         [[f"{c['section']}: {c['claim']}", c["verdict"], c["measured"]]
                          for c in f["claims"]]))
    return b

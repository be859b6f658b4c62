"""`elegant-mj sweep`: which model parameters decide the paper's claims (issue 19).

One parameter at a time over its grid (experiments/sweep_grid.py), in one or both worlds; at
every grid point the three experiments run at the sweep's sizes (SWEEP_QUICK / SWEEP_FULL,
beside reproduce's in reproduce_sizes.py) and every claim is graded by reproduce's own code
(`reproduce.plan_world` / `grade_world`). Every learning run of every point goes to one batch
(process pool or Dask), so both cores stay busy; each point is then graded in turn.

Seeds: the sweep's (and its search's) seeds start at run.seed + SEED_OFFSET, disjoint from
reproduce's own (run.seed, run.seed + 1, ...), on which the search's best setting is graded.

Outputs in `--out`: `sweep.json` (what was asked: grid, worlds, sizes, configuration; a resume
must ask the same), `results.json` (every point's claims and learning numbers, the flips;
byte-identical after a resume), one directory per world and point (a whole reproduction's
layout, with its `point.json`), the figures and REPORT.md, and `timing.json`.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any

from elegant_mj.config import Config, save_toml, to_dict
from elegant_mj.errors import ConfigError, ResumeError
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.reproduce import WorldPlan, by_cost, grade_world, plan_world
from elegant_mj.experiments.reproduce_sizes import resolve_sizes
from elegant_mj.experiments.sweep_grid import (
    GRID,
    Axis,
    check_grid,
    grid_dict,
    point_name,
    with_values,
)
from elegant_mj.files import write_text_atomic

SEED_OFFSET = 1000
"""The sweep's seeds are run.seed + 1000, ...: disjoint from reproduce's own seeds (at most 20
per experiment at --full), on which the search's best setting is graded."""
WORLD_CHOICES = {"physical": ("physical",), "kinematic": ("kinematic",),
                 "both": ("kinematic", "physical")}
MANIFEST = "sweep.json"
POINT_FILE = "point.json"


def sweep_sizes(full: bool, sizes: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    return resolve_sizes(full, sizes, presets_of=("sweep-quick", "sweep-full"))


def world_base(cfg: Config, world: str) -> Config:
    """The sweep's base in `world`: `cfg` there, its seeds moved by SEED_OFFSET."""
    c = copy.deepcopy(cfg)
    c.world.kind = world
    c.run.seed = cfg.run.seed + SEED_OFFSET
    return with_values(c, {})


def points(cfg: Config, worlds: tuple[str, ...], grid: tuple[Axis, ...],
           extra: list[dict[str, float]] | None = None) -> list[dict[str, Any]]:
    """Every distinct setting: the base and each axis value (and `extra` settings, the
    search's), per world, as {"world", "point", "changes", "cfg"}."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for world in worlds:
        base = world_base(cfg, world)
        settings = [{}, *({a.key: v} for a in grid for v in a.values), *(extra or [])]
        for changes in settings:
            name = point_name(base, changes)
            if (world, name) not in out:
                out[(world, name)] = {"world": world, "point": name, "changes": changes,
                                      "cfg": with_values(base, changes)}
    return list(out.values())


def manifest(cfg: Config, worlds: tuple[str, ...], grid: tuple[Axis, ...],
             sz: dict[str, Any]) -> dict[str, Any]:
    return {"grid": grid_dict(grid), "worlds": list(worlds), "sizes": sz,
            "seed_offset": SEED_OFFSET, "config": to_dict(cfg)}


def check_manifest(out: Path, want: dict[str, Any]) -> None:
    """Refuse to resume `out` unless it was started with the same grid, worlds, sizes and
    configuration: one line naming what differs."""
    p = out / MANIFEST
    if not p.is_file():
        raise ResumeError(f"cannot resume {out}: no {MANIFEST} (not a sweep, or it never "
                          f"started); run it without --resume")
    try:
        saved = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(saved, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        raise ResumeError(f"cannot resume {out}: {p} is damaged ({exc}); nothing was "
                          f"written") from None
    diff = [k for k in want if saved.get(k) != want[k]]
    if diff:
        what = {"grid": "grid", "worlds": "worlds (--world)", "sizes": "sizes (--quick/--full)",
                "seed_offset": "seed offset", "config": "configuration"}
        raise ResumeError(f"cannot resume {out}: its {', '.join(what[k] for k in diff)} "
                          f"differ(s) from the one given (saved in {p.name}); nothing was "
                          f"written")


def plan_points(pts: list[dict[str, Any]], out: Path, sz: dict[str, Any]) -> list[WorldPlan]:
    from elegant_mj.sim.world import prepare_loops

    prepare_loops([p["cfg"] for p in pts])  # --world both: the two worlds' compiles at once
    return [plan_world(p["cfg"], out / p["world"] / p["point"], sz) for p in pts]


def read_row(path: Path, plan_key: dict[str, Any]) -> dict[str, Any] | None:
    """A graded point's row from its point.json, or None if it is not this point's; a file
    that cannot be read is refused with one line naming it."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        row = data["row"]
        key = data["plan"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResumeError(f"cannot resume: {path} is damaged ({type(exc).__name__}: {exc}); "
                          f"delete it to grade that point again") from None
    return row if key == plan_key else None


def grade_point(p: dict[str, Any], plan: WorldPlan, *, backend: Backend) -> dict[str, Any]:
    """The point's row: every paper claim's verdict and per-seed share, and Experiment 1's
    learning numbers; kept in its point.json so that a resume need not grade it again."""
    key = {"config": to_dict(plan.cfg), "sizes": plan.sizes}
    path = plan.out / POINT_FILE
    if backend.resume:
        row = read_row(path, key)
        if row is not None:
            return row
    results, claims = grade_world(plan, full=False, backend=backend.with_(progress=False),
                                  figures=False)
    s1 = results["quick_learning"]
    row = {"world": p["world"], "point": p["point"], "changes": p["changes"],
           "claims": [{"section": c.section, "claim": c.claim, "verdict": c.verdict,
                       "seeds": c.seeds, "fragile": c.fragile}
                      for c in claims if not getattr(c, "setup", False)],
           "median_last_error_trial": s1["median_last_error_trial"],
           "last_error_trial": s1["last_error_trial"],
           "errors_per_seed": s1["errors_per_seed"]}
    write_text_atomic(path, json.dumps({"plan": key, "row": row}, indent=2) + "\n")
    return row


def run_points(pts: list[dict[str, Any]], out: Path, sz: dict[str, Any], *, backend: Backend,
               desc: str) -> tuple[list[dict[str, Any]], list[dict[str, Any]], int]:
    """Every point's learning runs in one batch, then each point graded: the rows, the
    timings of the units run now, and the physics steps of all the points' training."""
    from tqdm import tqdm

    from elegant_mj.experiments.batch import run_units

    plans = plan_points(pts, out, sz)
    specs = [s for pl in plans for s in pl.specs]
    timings: list[dict[str, Any]] = []
    done = run_units(by_cost(specs), backend, desc=f"{desc}: learning runs", timings=timings)
    steps = sum(int(u["summary"]["physics_steps"]) for u in done)
    rows = []
    for p, pl in tqdm(list(zip(pts, plans, strict=True)), desc=f"{desc}: grading points",
                      unit="point", disable=not backend.progress, dynamic_ncols=True):
        rows.append(grade_point(p, pl, backend=backend))
    return rows, timings, steps


def previous_runs(out: Path) -> list[dict[str, Any]]:
    """The runs an earlier timing.json recorded (a resumed sweep's wall time is the sum), or
    none if it cannot be read: timing is informative, never a reason to stop."""
    try:
        t = json.loads((out / "timing.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if isinstance(t, dict) and isinstance(t.get("runs"), list):
        return [r for r in t["runs"] if isinstance(r, dict) and "wall_s" in r]
    return [t] if isinstance(t, dict) and "wall_s" in t else []


def sweep(cfg: Config, out: Path, *, full: bool = False, world: str = "physical",
          backend: Backend = Backend(), sizes: dict[str, dict[str, Any]] | None = None,
          grid: tuple[Axis, ...] = GRID, search: bool = False) -> dict[str, Any]:
    """The one-at-a-time map (and with `search`, the search for a setting where every claim
    holds); returns results.json's content."""
    from elegant_mj.experiments import sweep_report
    from elegant_mj.sim.run_files import check_tree, refuse_overwrite

    if world not in WORLD_CHOICES:
        raise ConfigError(f"--world must be one of {', '.join(WORLD_CHOICES)}, got {world!r}")
    worlds = WORLD_CHOICES[world]
    t0 = time.perf_counter()
    sz = sweep_sizes(full, sizes)
    for w in worlds:
        check_grid(world_base(cfg, w), grid)
    want = manifest(cfg, worlds, grid, sz)
    check_tree(out)
    resume = backend.resume
    if resume:
        check_manifest(out, want)
    else:
        refuse_overwrite(out, "sweep")
    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    write_text_atomic(out / MANIFEST, json.dumps(want, indent=2) + "\n")
    pts = points(cfg, worlds, grid)
    rows, timings, steps = run_points(pts, out, sz, backend=backend, desc="sweep")
    results: dict[str, Any] = {
        "preset": "full" if full else "quick", "sizes": sz, "grid": grid_dict(grid),
        "worlds": list(worlds), "seed_offset": SEED_OFFSET, "training_physics_steps": steps,
        "points": rows}
    results["flips"] = sweep_report.flips(results)
    write_text_atomic(out / "results.json", json.dumps(results, indent=2) + "\n")
    if search:
        from elegant_mj.experiments.sweep_search import run_search

        results["search"] = run_search(cfg, out, results, sz, full=full, backend=backend,
                                       timings=timings)
        write_text_atomic(out / "search.json", json.dumps(results["search"], indent=2) + "\n")
    wall = time.perf_counter() - t0
    this = {"wall_s": round(wall, 2), "workers": backend.workers, "backend": backend.kind,
            "resumed": resume, "search": search, "points": len(pts),
            "units_run_now": len(timings),
            "physics_steps_run_now": sum(int(t.get("physics_steps", 0)) for t in timings)}
    runs = [*(previous_runs(out) if resume else []), this]
    write_text_atomic(out / "timing.json", json.dumps(
        {"wall_s_total": round(sum(r["wall_s"] for r in runs), 2), "runs": runs},
        indent=2) + "\n")
    sweep_report.write(results, out)
    if backend.progress:
        print(f"sweep: {len(pts)} points in {len(worlds)} world(s), {wall:.0f} s; report in "
              f"{out / 'REPORT.md'}")
    return results

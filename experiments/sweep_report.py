"""The sweep's REPORT.md: which parameters flip which claims, the figures, the search."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from elegant_mj.experiments import report as R
from elegant_mj.experiments.sweep_figures import claim_label, columns, heatmap, lines
from elegant_mj.files import write_text_atomic


def flips(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Per world and axis, every claim whose verdict changes along the axis (n/a aside), with
    its verdict at each value."""
    out = []
    for world in results["worlds"]:
        cols = columns(results, world)
        for axis in results["grid"]:
            sub = [(v, row) for a, v, row in cols if a["key"] == axis["key"]]
            for i, c in enumerate(sub[0][1]["claims"]):
                seq = [[v, row["claims"][i]["verdict"]] for v, row in sub]
                if len({x for _, x in seq if x != "n/a"}) > 1:
                    out.append({"world": world, "key": axis["key"], "name": axis["name"],
                                "section": c["section"], "claim": c["claim"],
                                "verdicts": seq})
    return out


def decisive(results: dict[str, Any], world: str) -> list[tuple[str, int]]:
    """Axes by the number of claims they flip in `world`, most first (grid order on ties)."""
    n = {a["key"]: 0 for a in results["grid"]}
    for f in results["flips"]:
        if f["world"] == world:
            n[f["key"]] += 1
    return sorted(n.items(), key=lambda kv: -kv[1])


def _tally(row: dict[str, Any]) -> str:
    return R.tally([c["verdict"] for c in row["claims"]])


def _sizes_text(sz: dict[str, Any]) -> str:
    return "; ".join(f"{k}: " + ", ".join(f"{kk} {vv}" for kk, vv in v.items())
                     for k, v in sz.items())


def blocks(results: dict[str, Any], timing: dict[str, Any] | None) -> list[Any]:
    b: list[Any] = [R.heading("Sensitivity of the paper's claims to the model's parameters", 1)]
    b.append(R.para(
        f"One parameter at a time, the others at the base configuration (config.toml); at "
        f"every point the three experiments run and every claim is graded by `reproduce`'s "
        f"own code. Preset `{results['preset']}`; sizes per point: "
        f"{_sizes_text(results['sizes'])}. Seeds from run.seed + {results['seed_offset']} "
        f"(disjoint from reproduce's own). Training physics steps, all points: "
        f"{results['training_physics_steps']:,}."))
    world = results["worlds"][0] if len(results["worlds"]) == 1 else "both"
    b.append(R.para(f"Re-run from this directory: `elegant-mj sweep --{results['preset']} "
                    f"--world {world}{' --search' if 'search' in results else ''} --config "
                    f"config.toml --out DIR`."))
    if timing:
        b.append(R.para(f"Wall time {timing['wall_s_total']:.0f} s over {len(timing['runs'])} "
                        f"run(s) of the command: " + "; ".join(
                            f"{r['wall_s']:.0f} s, {r.get('units_run_now', '?')} learning runs "
                            f"of the map and search "
                            f"({r.get('physics_steps_run_now', 0):,} physics steps) run then"
                            f"{', resumed' if r.get('resumed') else ''}"
                            for r in timing["runs"]) + ". Timings on a shared machine: the "
                        "physics steps are the measure of cost."))
    b.append(R.table(["parameter", "field", "values"],
                     [[a["name"], f"`{a['key']}`", ", ".join(f"{v:g}" for v in a["values"])
                       + f" {a['unit']}"] for a in results["grid"]]))
    if "kinematic" in results["worlds"]:
        b.append(R.para(
            "In the kinematic world τ_FLEX is the Euler muscle's constant (Flex <- Flex + "
            "dt/τ_FLEX (Lift - Flex), dt = 0.01 s): the grid's 0.02, 0.03 and 0.05 s are 2, 3 "
            "and 5 Euler steps, 0.05 s being the paper's literal 5.0 read as 5 steps "
            "(elegant_mj.sim.literals)."))
    for world in results["worlds"]:
        b.append(R.heading(f"{world} world"))
        base = next(r for r in results["points"] if r["world"] == world
                    and r["point"] == "default")
        b.append(R.para(f"Base point: {_tally(base)}; median last-error trial "
                        f"{base['median_last_error_trial']:g}."))
        b.append(R.image(f"heatmap_{world}.png", f"claims x parameter values, {world}"))
        b.append(R.image(f"learning_{world}.png", f"learning against parameters, {world}"))
        b.append(R.para("Which parameters flip which claims (verdict at each grid value):"))
        rows = [[f["name"], claim_label(f, 90),
                 ", ".join(f"{v:g}: {x}" for v, x in f["verdicts"])]
                for f in results["flips"] if f["world"] == world]
        b.append(R.table(["parameter", "claim", "verdicts along its grid"], rows)
                 if rows else R.para("No parameter flips any claim."))
        b.append(R.para("Claims flipped per parameter: " + ", ".join(
            f"{k.rsplit('.', 1)[-1]} {n}" for k, n in decisive(results, world)) + "."))
        b.append(R.table(["point", "tally", "median last-error trial", "errors per seed"],
                         [[r["point"], _tally(r), f"{r['median_last_error_trial']:g}",
                           ", ".join(str(e) for e in r["errors_per_seed"])]
                          for r in results["points"] if r["world"] == world]))
    if "search" in results:
        from elegant_mj.experiments.sweep_search import search_blocks

        b += search_blocks(results["search"])
    return b


def write(results: dict[str, Any], out: Path) -> None:
    for world in results["worlds"]:
        heatmap(results, world, out / f"heatmap_{world}.png")
        lines(results, world, out / f"learning_{world}.png")
    t = out / "timing.json"
    timing = json.loads(t.read_text()) if t.is_file() else None
    write_text_atomic(out / "REPORT.md", R.to_markdown(blocks(results, timing)))

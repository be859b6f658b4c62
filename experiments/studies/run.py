"""`elegant-mj study gating|course|noise` and the "Beyond the paper" part of
`elegant-mj reproduce --extended`.

A study plans its learning runs, submits them all at once (`run_units`: process pool or Dask,
resume, progress), analyses the saved runs, and writes `results.json`, its figures,
`REPORT.md` (and `.html`) and `config.toml` into its directory.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.experiments import report as R
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.sizes import env_layer, resolve
from elegant_mj.experiments.studies import common as U
from elegant_mj.experiments.studies import course, gating, noise
from elegant_mj.files import write_text_atomic

STUDIES = {"gating": gating, "course": course, "noise": noise}
TITLES = {"gating": "Study: gating ablation (Exp 4)", "course": "Study: cluttered terrain "
          "(Exp 5)", "noise": "Study: noisy vision (Exp 6)"}


SIZES_ENV = "ELEGANT_MJ_STUDY_SIZES"
"""JSON overrides of the sizes, e.g. '{"gating": {"seeds": 2, "trials": 50}}' (for trying other
sizes from the command line; they are recorded in results.json and the report)."""


def sizes(name: str, full: bool, override: dict[str, Any] | None = None) -> dict[str, Any]:
    """The preset's sizes, then $ELEGANT_MJ_STUDY_SIZES[name], then `override`; every value
    checked against the study's declarations (`Sizes`)."""
    preset = STUDIES[name].PRESETS["full" if full else "quick"]
    env = env_layer(SIZES_ENV, list(STUDIES))
    unknown = sorted(set(env) - set(STUDIES))
    if unknown:
        raise ConfigError(f"${SIZES_ENV} names unknown studies {unknown}")
    return resolve({name: preset}, [{name: env.get(name, {})}, {name: override or {}}])[name]


def all_sizes(full: bool) -> dict[str, dict[str, Any]]:
    """Every study's sizes, checked: `reproduce --extended` calls it before anything runs."""
    return {name: sizes(name, full) for name in STUDIES}


def run_study(name: str, cfg: Config, out: Path, full: bool = False,
              backend: Backend = Backend(), size_override: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    if name not in STUDIES:
        raise ConfigError(f"unknown study {name!r} (choose from {', '.join(STUDIES)})")
    mod = STUDIES[name]
    t0 = time.perf_counter()
    sz = sizes(name, full, size_override)
    from elegant_mj.sim.run_files import check_tree, refuse_overwrite

    check_tree(out)
    if not backend.resume:
        refuse_overwrite(out, "study")
    else:
        # Before anything is written: a refused resume must leave the saved config.toml as it
        # was, or the next plain --resume would compare its units against the refused settings.
        from elegant_mj.sim.run_files import check_same_run

        check_same_run(cfg, out, done=None, what="study")
    U.save_config(cfg, out)
    from elegant_mj.sim.calibration import calibrate
    from elegant_mj.sim.world import prepare_loop

    prepare_loop(cfg)  # forked workers inherit the compiled loop
    calibrate(cfg)  # once, before the workers, so that they share the cached calibration
    specs = mod.plan(cfg, out, sz)
    U.run(specs, backend, f"study {name}: learning runs")
    res = mod.analyse(cfg, out, sz)
    res["preset"] = "full" if full else "quick"
    U.write_results(out, res)
    text = (out / "config.toml").read_text()
    blocks = [R.heading(TITLES[name], 1),
              R.para(f"Preset **{res['preset']}**, sizes "
                     f"{', '.join(f'{k} = {v}' for k, v in sz.items())}"
                     f"{' (set by $' + SIZES_ENV + ')' if os.environ.get(SIZES_ENV) else ''}; "
                     f"every number below is computed from the runs in this directory "
                     f"(`results.json`, `runs/`)."),
              *mod.blocks(res, level=2),
              R.heading("Configuration", 2),
              R.para("The base configuration; each run's own `config.toml` (under `runs/`) adds "
                     "its condition, seed and trial count."),
              R.code(text, "toml")]
    write_text_atomic(out / "REPORT.md", R.to_markdown(blocks))
    write_text_atomic(out / "REPORT.html", R.to_html(blocks, TITLES[name]))
    wall = time.perf_counter() - t0
    timing: dict[str, Any] = {"wall_s": round(wall, 2), "runs": len(specs),
                              "backend": backend.kind, "workers": backend.workers,
                              "resumed": backend.resume}
    if name == "course":
        # Kept out of results.json and the report, which a resumed run reproduces byte for byte.
        timing["placement_cost"] = course.placement_cost(cfg)
    write_text_atomic(out / "timing.json", json.dumps(timing, indent=2) + "\n")
    if backend.progress:
        print(f"study {name}: {len(specs)} learning runs, {wall:.0f} s; report in "
              f"{out / 'REPORT.md'}")
    return res


def beyond_the_paper(cfg: Config, out: Path, full: bool, backend: Backend) -> list[R.Block]:
    """Run the three studies under `out/studies/NAME`; the report section "Beyond the paper"."""
    blocks: list[R.Block] = [R.heading("Beyond the paper", 2), R.para(
        "Three studies the paper motivates but never ran (MODEL.md §7): whether the gate of "
        "eq. 2 is what makes learning quick, cluttered terrain, and noisy vision. Each has its "
        "own report, results.json and runs under `studies/`.")]
    for name, mod in STUDIES.items():
        res = run_study(name, cfg, out / "studies" / name, full=full, backend=backend)
        blocks += mod.blocks(res, prefix=f"studies/{name}/", level=3)
    return blocks


def extend_report(cfg: Config, out: Path, full: bool, backend: Backend) -> None:
    """`reproduce --extended`: the studies, and their section inserted into the reproduction's
    REPORT.md and REPORT.html (before its method notes, or at the end)."""
    blocks = beyond_the_paper(cfg, out, full, backend)
    md = out / "REPORT.md"
    write_text_atomic(md, insert_section(md.read_text() if md.exists() else "",
                                 R.to_markdown(blocks), "\n## Method notes"))
    page = out / "REPORT.html"
    body = R.to_html(blocks, "").split("<body>", 1)[1].rsplit("</body>", 1)[0]
    text = page.read_text() if page.exists() else ""
    write_text_atomic(page, insert_section(text, body, "<h2>Method notes", "</body>"))


def insert_section(text: str, section: str, before: str, fallback: str | None = None) -> str:
    """`text` with `section` inserted before the first `before` (else before `fallback`, else
    at the end). A section already there (a rerun) is replaced, not repeated."""
    start = text.find(BEYOND_MD if fallback is None else BEYOND_HTML)
    if start >= 0:
        end = text.find(before, start + 1)
        if end < 0 and fallback is not None:
            end = text.find(fallback, start + 1)
        text = text[:start] + (text[end:] if end >= 0 else "")
    at = text.find(before)
    if at < 0 and fallback is not None:
        at = text.find(fallback)
    if at < 0:
        at = len(text)
    sep = "\n" if fallback is None else ""
    return text[:at] + sep + section + text[at:]


BEYOND_MD = "## Beyond the paper"
BEYOND_HTML = "<h2>Beyond the paper</h2>"

"""Units of work: one whole learning run each (learning is sequential within a run).

A unit is described by a plain dict (picklable, JSON-able) so that it can be shipped to a
process pool or a Dask worker; the MuJoCo model is built inside the worker. Each unit writes
its own run directory; a unit whose directory holds a complete `summary.json` is finished and
is skipped on resume.
"""

from __future__ import annotations

import copy
import json
import tomllib
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from elegant_mj.config import PRESETS, Config, merge_dict, set_value, to_dict, validate
from elegant_mj.sim.runner import RUN_FILES


def unit_spec(cfg: Config, out: Path, name: str, post_trials: int = 0,
              changes: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A learning run of `cfg`, with `changes` (dotted keys, e.g. {"run.seed": 3}) applied to a
    copy, into `out/name`; `post_trials` more trials with learning off follow it (for footstep
    statistics after convergence), written to `post.jsonl`."""
    if changes:
        cfg = copy.deepcopy(cfg)
        for key, value in changes.items():
            set_value(cfg, key, value)
    return {"config": to_dict(cfg), "dir": str(out / name), "name": name,
            "post_trials": post_trials}


def is_finished(spec: dict[str, Any]) -> bool:
    p = Path(spec["dir"]) / "unit.json"
    if not p.exists():
        return False
    try:
        done = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(done, dict):
        return False
    snaps = spec.get("snapshots", [])
    return (done.get("config") == spec["config"]
            and done.get("post_trials") == spec["post_trials"]
            and done.get("snapshots", []) == snaps
            and all((p.parent / _snapshot(t)).exists() for t in snaps))


def _snapshot(trials: int) -> str:
    """The weights after `trials` trials of a run that keeps snapshots (spec "snapshots")."""
    return f"weights-at-{trials:04d}.npy"


def config_of(spec: dict[str, Any]) -> Config:
    cfg = PRESETS[spec["config"].get("preset", "default")]()
    merge_dict(cfg, spec["config"])
    return validate(cfg)


def run_unit(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one unit in this process; returns its summary (also written to `unit.json`)."""
    import numpy as np

    from elegant_mj.logs.run_logger import optional_logger
    from elegant_mj.sim.runner import learn
    from elegant_mj.sim.trial import TrialRunner, d0_for_trial

    cfg = config_of(spec)
    out = Path(spec["dir"])
    snaps = [int(t) for t in spec.get("snapshots", [])]

    def keep_snapshot(trial: int, _res: Any, w: np.ndarray) -> None:
        if trial in snaps:
            tmp = out / (_snapshot(trial) + ".tmp.npy")
            np.save(tmp, w)
            tmp.replace(out / _snapshot(trial))

    with optional_logger(cfg, out / "log.mcap") as logger:  # `experiment --mcap`: one per run
        summary = learn(cfg, out, resume=True, logger=logger, on_trial=keep_snapshot)
    if not all((out / _snapshot(t)).exists() for t in snaps):
        # Killed between a snapshot trial's checkpoint and its snapshot (or resumed from a run
        # without snapshots): the weights after that trial are gone, so run it again whole.
        for name in _RUN_FILES:
            (out / name).unlink(missing_ok=True)
        summary = learn(cfg, out, resume=False, on_trial=keep_snapshot)
    result: dict[str, Any] = {"name": spec["name"], "summary": summary.to_dict()}
    n_post = int(spec.get("post_trials", 0))
    if n_post:
        from elegant_mj.sim.calibration import calibrate, params_for

        w = np.load(out / "weights.npy")
        params = params_for(cfg, calibrate(cfg))
        params.learn = False
        runner = TrialRunner(cfg, params, weights=w, seed=cfg.run.seed + 1_000_003)
        runner.stepper.trials_started = cfg.run.trials
        lines = []
        for i in range(n_post):
            res = runner.run(d0_for_trial(cfg, cfg.run.seed + 1_000_003, i))
            lines.append(json.dumps(res.record(i + 1)))
        (out / "post.jsonl").write_text("\n".join(lines) + "\n")
    result["config"] = spec["config"]
    result["post_trials"] = n_post
    if snaps:
        result["snapshots"] = snaps
    tmp = out / "unit.json.tmp"
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(out / "unit.json")
    return result


def load_unit(spec: dict[str, Any]) -> dict[str, Any]:
    return json.loads((Path(spec["dir"]) / "unit.json").read_text())


# Files a unit writes that decide its result; MCAP logs and the like are left alone.
_RUN_FILES = ("unit.json", "post.jsonl", *RUN_FILES)


def _clear_stale(spec: dict[str, Any], resume: bool) -> None:
    """Make a unit start from scratch unless its directory holds a prefix of this very run.

    `learn(..., resume=True)` inside `run_unit` continues whatever `trials.jsonl` it finds, so
    a run without `--resume`, or a directory left by another configuration, must not leave
    old trials behind: they would silently become part of this run.
    """
    d = Path(spec["dir"])
    if resume:
        try:
            saved = tomllib.loads((d / "config.toml").read_text())
        except (OSError, ValueError):
            saved = None
        if _same_but_trials(saved, spec["config"]):
            return  # the same run, maybe extended: `learn` checks and continues it
    for name in _RUN_FILES:
        (d / name).unlink(missing_ok=True)
    for snap in d.glob("weights-at-*.npy"):
        snap.unlink()


def _same_but_trials(saved: Any, config: dict[str, Any]) -> bool:
    if not isinstance(saved, dict) or not isinstance(saved.get("run"), dict):
        return False
    a, b = copy.deepcopy(saved), copy.deepcopy(config)
    a["run"].pop("trials", None)
    b["run"].pop("trials", None)
    return a == b


UnitFn = Callable[[dict[str, Any]], dict[str, Any]]


def run_units(specs: list[dict[str, Any]], workers: int | None = None, resume: bool = True,
              backend: str = "process", address: str | None = None, desc: str = "runs",
              progress: bool = True, fn: UnitFn = run_unit) -> list[dict[str, Any]]:
    """Run every unfinished unit; return all units' results in the order of `specs`.

    `fn` runs one unit (default `run_unit`); tests pass a stand-in to simulate crashes.
    """
    todo = [s for s in specs if not (resume and is_finished(s))]
    from elegant_mj.sim.run_files import ALL_FILES, check_run_files

    for s in todo:  # all checked before any unit is cleared or run
        check_run_files(Path(s["dir"]), (*_RUN_FILES, *ALL_FILES, "log.mcap.prev"))
    for s in todo:
        _clear_stale(s, resume)
    if todo:
        if backend == "dask":
            from elegant_mj.experiments.dask_backend import run_on_dask

            run_on_dask(todo, workers=workers, address=address, desc=desc, progress=progress,
                        fn=fn)
        elif backend == "process":
            _run_on_processes(todo, workers, desc, progress, fn)
        else:
            from elegant_mj.errors import ConfigError

            raise ConfigError(f"unknown backend {backend!r} (choose process or dask)")
    return [load_unit(s) for s in specs]


def _run_on_processes(todo: list[dict[str, Any]], workers: int | None, desc: str,
                      progress: bool, fn: UnitFn = run_unit) -> None:
    from concurrent.futures.process import BrokenProcessPool

    from tqdm import tqdm

    from elegant_mj.errors import SimulationError

    bar = tqdm(total=len(todo), desc=desc, unit="run", disable=not progress, dynamic_ncols=True)
    done = 0
    ex = ProcessPoolExecutor(max_workers=workers)
    try:
        futures = {ex.submit(fn, s): s for s in todo}
        for fut in as_completed(futures):
            try:
                fut.result()
            except BrokenProcessPool:
                # The pool cannot tell which unit's process died; every unfinished unit
                # fails with it, so name the count, not a culprit.
                raise SimulationError(
                    f"a worker process died (killed, out of memory or a crash in native "
                    f"code) with {len(todo) - done} of {len(todo)} runs unfinished; "
                    f"finished runs are saved, continue with --resume") from None
            done += 1
            bar.update(1)
    except BaseException:
        # On an error or an interrupt, drop the queued units at once (the default shutdown
        # would run them all first); running ones finish and are saved for --resume.
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        ex.shutdown(wait=True)
        bar.close()

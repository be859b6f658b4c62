"""`elegant-mj compare`: learners on the same task, one (learner, seed) per process-pool unit.

Optionally (`tune`) a small hyperparameter search first (`learners.tuning`): each baseline's
configurations run on tuning seeds disjoint from the reported ones, and the reported runs use
each learner's best. Each unit writes its result file when it ends (atomically, so a kill
leaves none or a whole one): DIR/tuning/LEARNER-cK-seedS.json and DIR/results/LEARNER-seedS.json.
DIR/config.toml and DIR/compare.json hold the configuration and the settings. With a resuming
backend (`Backend.resume`)
the finished units are read back and only the others run; other settings in the same DIR are
refused, so that nothing on disk is mixed or lost.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from elegant_mj.config import Config, apply_overrides, save_toml, to_dict, validate
from elegant_mj.errors import ConfigError
from elegant_mj.experiments.backend import Backend
from elegant_mj.files import write_text_atomic
from elegant_mj.learners.bln import run_bln
from elegant_mj.learners.cmaes import run_cmaes
from elegant_mj.learners.criterion import criterion
from elegant_mj.learners.es import run_es
from elegant_mj.learners.evaluate import Evaluator, eval_starts
from elegant_mj.learners.ppo import run_ppo, run_ppo_bl
from elegant_mj.learners.trials import OnTrial, TrialReport
from elegant_mj.learners.tuning import TUNE_SEED0, TUNING, best_config
from elegant_mj.sim.calibration import Calibration, calibrate

Learner = Callable[..., Evaluator]
LEARNERS: dict[str, Learner] = {"bln": run_bln, "cmaes": run_cmaes, "es": run_es,
                                "ppo": run_ppo, "ppo_bl": run_ppo_bl}
TWO_PROCESSES = Backend(workers=2)
"""The default: a pool of two processes."""
QUICK = {"seeds": 1, "budget_trials": 100, "timeout_cycles": 10, "eval_trials": 20}
"""--quick: one seed, 100 trials per learner, no search, trials time out after 10 cycles
instead of 25 (a clear takes about 6.4), the final policies run 20 held-out starts."""


def parse_learners(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in LEARNERS]
    if not names or bad:
        raise ConfigError(f"--learners takes a comma-separated list of {', '.join(LEARNERS)}; "
                          f"got {text!r}")
    if len(set(names)) != len(names):
        raise ConfigError(f"--learners names a learner twice: {text!r}")
    return names


def _check_dir(out: Path, now: dict[str, Any], resume: bool) -> None:
    """Refuse a DIR that holds a comparison unless resuming the very same one."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a directory")
    old = out / "compare.json"
    if not old.exists():
        return
    if not resume:
        raise ConfigError(f"{out} already holds a comparison; add --resume to continue it, or "
                          "use another --out")
    try:
        prev = json.loads(old.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{old} is not readable JSON ({exc}); use another --out") from None
    if prev != now:
        raise ConfigError(f"{out} holds a comparison with other settings or configuration; "
                          "use another --out to keep both")


def run_compare(cfg: Config, learners: Sequence[str], seeds: int, budget: int, out: Path, *,
                backend: Backend = TWO_PROCESSES, tune: bool = False, tune_budget: int = 0,
                tune_seeds: int = 1) -> dict[str, Any]:
    """Run (or, with `backend.resume`, reuse) the search and every learner x seed, on the
    process pool of `backend.workers` (a comparison's units are not run directories, so it
    has no Dask backend). Returns {"results": [...], "tuning": [...], "chosen": {learner:
    overrides}}."""
    if backend.kind != "process":
        raise ConfigError(f"compare runs on the process pool only, not {backend.kind!r}")
    if seeds < 1 or budget < 1:
        raise ConfigError(f"--seeds and --budget-trials must be at least 1, got {seeds} and "
                          f"{budget}")
    if "cmaes" in learners and cfg.compare.cmaes_popsize == 1:
        raise ConfigError("compare.cmaes_popsize must be 0 (cma's default rule) or at least 2, "
                          "got 1")
    if tune and (tune_budget < 1 or tune_seeds < 1):
        raise ConfigError("--tune needs --tune-budget and --tune-seeds of at least 1")
    settings = {"learners": list(learners), "seeds": list(range(seeds)), "budget_trials": budget,
                "tune": bool(tune), "tune_budget": tune_budget if tune else 0,
                "tune_seeds": list(range(TUNE_SEED0, TUNE_SEED0 + tune_seeds)) if tune else []}
    now = {"settings": settings, "config": to_dict(cfg)}
    _check_dir(out, now, backend.resume)
    for sub in ("results", "tuning"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    write_text_atomic(out / "compare.json", json.dumps(now, indent=1))
    # Every finished run's file (search and reported) is checked before anything runs: a
    # damaged one is named in one line, not after the other runs.
    seeds_t = settings["tune_seeds"]
    for name in learners:
        for s in settings["seeds"]:
            _checked_path(out / "results" / f"{name}-seed{s}.json", name, s, budget)
        for k in range(len(TUNING.get(name, ())) if tune else 0):
            for s in seeds_t:
                _checked_path(out / "tuning" / f"{name}-c{k}-seed{s}.json", name, s, tune_budget)
    calibrate(cfg)  # once, into the on-disk cache the workers read

    tuning: list[dict[str, Any]] = []
    chosen: dict[str, list[str]] = {name: [] for name in learners}
    if tune:
        specs = [_spec(cfg, name, s, tune_budget, out / "tuning" / f"{name}-c{k}-seed{s}.json",
                       list(ov), config_index=k)
                 for name in learners for k, ov in enumerate(TUNING.get(name, ()))
                 for s in settings["tune_seeds"]]
        tuning = _run_all(specs, backend, "search")
        for name in learners:
            if name in TUNING:
                chosen[name] = list(TUNING[name][best_config(tuning, name)])
    # Seed-major: a comparison stopped early has every learner at the same number of seeds.
    specs = [_spec(cfg, name, s, budget, out / "results" / f"{name}-seed{s}.json", chosen[name])
             for s in settings["seeds"] for name in learners]
    results = _run_all(specs, backend, "runs")
    return {"results": results, "tuning": tuning, "chosen": chosen, "settings": settings}


def _spec(cfg: Config, name: str, seed: int, budget: int, path: Path, overrides: list[str],
          config_index: int | None = None) -> dict[str, Any]:
    return {"learner": name, "seed": seed, "budget": budget, "cfg": cfg, "path": str(path),
            "overrides": overrides, "config_index": config_index}


def _run_all(specs: list[dict[str, Any]], backend: Backend, desc: str
             ) -> list[dict[str, Any]]:
    """Read the finished units' files, run the rest on the process pool; in spec order."""
    done = {s["path"]: _checked(s) for s in specs if Path(s["path"]).exists()}
    todo = [s for s in specs if s["path"] not in done]
    if todo:
        if backend.workers == 1 or len(todo) == 1:
            for s in todo:
                done[s["path"]] = run_learner_unit(s)
        else:
            from elegant_mj.experiments.pool import run_on_processes

            for rec in run_on_processes(todo, backend.workers, desc=desc,
                                        progress=backend.progress, fn=run_learner_unit):
                done[rec["path"]] = rec
    return [done[s["path"]] for s in specs]


def _checked_path(path: Path, name: str, seed: int, budget: int) -> None:
    if path.exists():
        read_result(path, name, seed, budget)


def _checked(spec: dict[str, Any]) -> dict[str, Any]:
    return read_result(Path(spec["path"]), spec["learner"], spec["seed"], spec["budget"])


def run_learner_unit(spec: dict[str, Any]) -> dict[str, Any]:
    """One (learner, seed) run: the learner with the spec's overrides, then its result file."""
    cfg = copy.deepcopy(spec["cfg"])
    apply_overrides(cfg, spec["overrides"])
    validate(cfg)
    rec = run_learner(cfg, spec["learner"], spec["seed"], spec["budget"],
                      eval_trials=cfg.compare.eval_trials)
    rec.update(path=spec["path"], overrides=spec["overrides"],
               config_index=spec["config_index"])
    write_text_atomic(Path(spec["path"]), json.dumps(rec))
    return rec


def run_learner(cfg: Config, name: str, seed: int, budget: int, learn: bool = True,
                cal: Calibration | None = None, eval_trials: int = 0) -> dict[str, Any]:
    """One learner's run of `budget` trials: its per-trial record and the criterion, and
    with `eval_trials` its final policy on that many fixed starts (`learners.evaluate`)."""
    reports: list[TrialReport] = []
    on_trial: OnTrial = reports.append
    cal = cal or calibrate(cfg)
    t0, c0 = time.perf_counter(), time.process_time()
    final = LEARNERS[name](cfg, cal, seed, budget, on_trial, learn=learn)
    # CPU seconds of this process: what the run costs on a machine shared by other work.
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ev = final(eval_starts(cfg, eval_trials)) if eval_trials > 0 else []
    errors = [r.error for r in reports]
    c = criterion(errors, cfg.compare.window, cfg.compare.max_error_rate)
    steps = [r.physics_steps for r in reports]
    decisions = [r.decisions for r in reports]
    return {"learner": name, "seed": seed, "budget_trials": budget,
            "trials_run": len(reports), "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            **c.to_dict(),
            "physics_steps_to_criterion": None if c.trials is None else sum(steps[:c.trials]),
            "decisions_to_criterion": None if c.trials is None else sum(decisions[:c.trials]),
            "errors": [int(e) for e in errors], "physics_steps": steps, "decisions": decisions,
            "returns": None if any(r.ret is None for r in reports) else [
                round(r.ret, 6) for r in reports],
            "eval": {"errors": [int(r.error) for r in ev],
                     "returns": [round(float(r.ret or 0.0), 6) for r in ev]}}


_RESULT_KEYS: dict[str, tuple[type, ...]] = {
    "learner": (str,), "seed": (int,), "budget_trials": (int,), "trials_run": (int,),
    "wall_s": (int, float), "trials": (int, type(None)), "errors_on_the_way": (int,),
    "errors_total": (int,), "errors": (list,), "physics_steps": (list,)}
"""What the report reads of each per-seed result, and the JSON types it must have."""


def read_result(path: Path, name: str, seed: int, budget: int) -> dict[str, Any]:
    """One finished run's result, checked, so that a damaged file is named in one line
    before the report would trip over it."""
    def bad(why: str) -> ConfigError:
        return ConfigError(f"{path} is not a result of this comparison ({why}); delete it to "
                           f"run {name} seed {seed} again")

    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise bad(f"unreadable: {str(exc)[:80]}") from None
    if not isinstance(rec, dict):
        raise bad(f"a JSON {type(rec).__name__}, expected an object")
    for key, types in _RESULT_KEYS.items():
        v = rec.get(key, ...)
        if v is ... or not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise bad(f"{key!r} is missing or not {' or '.join(t.__name__ for t in types)}")
    if rec["learner"] != name or rec["seed"] != seed or rec["budget_trials"] != budget:
        raise bad(f"it is {rec['learner']} seed {rec['seed']} with {rec['budget_trials']} "
                  f"trials")
    if len(rec["errors"]) != rec["trials_run"] or not all(
            isinstance(e, int) and not isinstance(e, bool) and e in (0, 1)
            for e in rec["errors"]):
        raise bad("'errors' is not one 0/1 per trial run")
    return rec

"""Units of work: one whole learning run each (learning is sequential within a run).

A unit is a frozen `Unit`. It travels to a process-pool or Dask worker as `Unit.to_dict()`
(plain, picklable, JSON-able) and is rebuilt there by `Unit.from_dict`, which refuses a key it
does not know, so a misspelt one is an error and not a silently missing setting; the MuJoCo
model is built inside the worker. Each unit writes its own run directory; a unit whose
directory holds a `unit.json` of these very settings is finished and is skipped on resume.
"""

from __future__ import annotations

import copy
import json
import os
import socket
import time
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from elegant_mj.config import PRESETS, Config, merge_dict, set_value, to_dict, validate
from elegant_mj.errors import ConfigError, ResumeError, SimulationError
from elegant_mj.files import remove, save_npy, write_text_atomic
from elegant_mj.sim.runner import RUN_FILES


@dataclass(frozen=True)
class Unit:
    """One learning run of a batch, into its own directory."""

    config: dict[str, Any]
    """The run's configuration (`config.to_dict`); `unit.json` must record the same."""
    dir: str
    name: str
    post_trials: int = 0
    """Trials with learning off after training, recorded in `post.jsonl` (Experiment 2; the
    studies' frozen test with `post_changes`)."""
    snapshots: tuple[int, ...] = ()
    """Training lengths after which the weights are kept (`weights-at-NNNN.npy`)."""
    frozen_trials: int = 0
    """The frozen test's trials after every snapshot and the end (`frozen-at-NNNN.jsonl`);
    0: none."""
    post_changes: dict[str, Any] | None = None
    """A study's test settings (dotted keys) for its `post_trials`; None: not a study's test."""
    calibration: dict[str, Any] | None = None
    """The configuration's calibration, computed once by the batch (`with_calibrations`)."""

    @property
    def frozen(self) -> dict[str, int] | None:
        """The frozen test as `unit.json` records it."""
        return {"trials": self.frozen_trials} if self.frozen_trials else None

    def to_dict(self) -> dict[str, Any]:
        """The wire form: the settings that are set (the keys of the old plain-dict units)."""
        d: dict[str, Any] = {"config": self.config, "dir": self.dir, "name": self.name,
                             "post_trials": self.post_trials}
        if self.snapshots:
            d["snapshots"] = list(self.snapshots)
        if self.frozen is not None:
            d["frozen"] = self.frozen
        if self.post_changes is not None:
            d["post_changes"] = dict(self.post_changes)
        if self.calibration is not None:
            d["calibration"] = self.calibration
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Unit:
        """A unit from its wire form; an unknown or missing key is a ConfigError."""
        unknown = sorted(set(d) - _WIRE_KEYS)
        missing = sorted({"config", "dir", "name"} - set(d))
        if unknown or missing:
            raise ConfigError(f"not a unit: unknown key(s) {unknown}, missing {missing}")
        frozen = d.get("frozen")
        if frozen is not None and set(frozen) != {"trials"}:
            raise ConfigError(f"a unit's 'frozen' is {{'trials': N}}, got {frozen!r}")
        return cls(config=d["config"], dir=str(d["dir"]), name=str(d["name"]),
                   post_trials=int(d.get("post_trials", 0)),
                   snapshots=tuple(int(t) for t in d.get("snapshots", ())),
                   frozen_trials=int(frozen["trials"]) if frozen else 0,
                   post_changes=d.get("post_changes"), calibration=d.get("calibration"))


_WIRE_KEYS = {"config", "dir", "name", "post_trials", "snapshots", "frozen", "post_changes",
              "calibration"}


def unit_spec(cfg: Config, out: Path, name: str, post_trials: int = 0,
              changes: Mapping[str, Any] | None = None, *, snapshots: tuple[int, ...] = (),
              frozen_trials: int = 0, post_changes: Mapping[str, Any] | None = None) -> Unit:
    """A learning run of `cfg`, with `changes` (dotted keys, e.g. {"run.seed": 3}) applied to a
    copy, into `out/name`; `post_trials` more trials with learning off follow it (for footstep
    statistics after convergence), written to `post.jsonl`."""
    if changes:
        cfg = copy.deepcopy(cfg)
        for key, value in changes.items():
            set_value(cfg, key, value)
    return Unit(to_dict(cfg), str(out / name), name, post_trials, tuple(snapshots),
                frozen_trials, None if post_changes is None else dict(post_changes))


def on_wire(fn: UnitFn, spec: dict[str, Any]) -> dict[str, Any]:
    """On a worker: `fn` on the unit shipped as `spec` (`Unit.to_dict()`)."""
    return fn(Unit.from_dict(spec))


def is_finished(unit: Unit) -> bool:
    p = Path(unit.dir) / "unit.json"
    if not p.exists():
        return False
    try:
        done = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(done, dict):
        return False
    snaps = list(unit.snapshots)
    return (done.get("config") == unit.config
            and done.get("post_trials") == unit.post_trials
            and done.get("snapshots", []) == snaps
            and done.get("frozen") == unit.frozen
            and all((p.parent / _snapshot(t)).exists() for t in snaps)
            and all((p.parent / frozen_name(t)).exists()
                    for t in (frozen_lengths(unit) if unit.frozen_trials else ())))


FROZEN_SEED_OFFSET = 5_000_011
"""The frozen test's starts (and any noise or course draws) come from seed + this: a stream of
its own, disjoint from every training run's (seeds 0..N-1) and from Experiment 2's recording
(seed + 1_000_003), and the same after every training length, so that lengths compare on
one test."""


def frozen_name(trials: int) -> str:
    """The frozen test's trials after `trials` training trials (`Unit.frozen_trials`)."""
    return f"frozen-at-{trials:04d}.jsonl"


def frozen_lengths(unit: Unit) -> list[int]:
    """The training lengths after which a unit with a frozen test runs it: every snapshot and
    the end of training."""
    return [*unit.snapshots, int(unit.config["run"]["trials"])]


def frozen_replay(cfg: Config, cal: Any, weights: Any, n: int, seed: int,
                  first_trial: int = 0) -> list[dict[str, Any]]:
    """`n` trials with learning off from `weights`: trial i starts at
    d0_for_trial(cfg, seed, i), and the stepper's per-trial draws count from `first_trial`.
    Returns their trials.jsonl records. The weights are not changed (learning off): checked
    after the trials, since a test that learned would not be a test of `weights`."""
    import numpy as np

    from elegant_mj.sim.calibration import params_for
    from elegant_mj.sim.trial import d0_for_trial
    from elegant_mj.sim.world import make_runner

    params = params_for(cfg, cal)
    params.learn = False
    w0 = np.array(weights, dtype=float, copy=True)
    runner = make_runner(cfg, params, weights=weights, seed=seed)
    runner.stepper.trials_started = first_trial
    records = [runner.run(d0_for_trial(cfg, seed, i)).record(i + 1) for i in range(n)]
    if not np.array_equal(runner.weights, w0):
        raise SimulationError("the frozen trials changed the weights: learning was not off")
    return records


def _snapshot(trials: int) -> str:
    """The weights after `trials` trials of a run that keeps snapshots (`Unit.snapshots`)."""
    return f"weights-at-{trials:04d}.npy"


def config_of(unit: Unit) -> Config:
    cfg = PRESETS[unit.config.get("preset", "default")]()
    merge_dict(cfg, unit.config)
    return validate(cfg)


UnitFn = Callable[[Unit], dict[str, Any]]
WireFn = Callable[[dict[str, Any]], dict[str, Any]]
"""What a backend runs: a function of a unit's wire form (`on_wire`, `run_shipped_unit`)."""


def _calibration(cfg: Config, unit: Unit) -> Any:
    """The calibration the client computed and shipped with the unit, if it is this
    configuration's; else this machine's cached (or a fresh) one."""
    from elegant_mj.config import physics_key
    from elegant_mj.sim.calibration import Calibration, calibrate

    shipped = unit.calibration
    if shipped and shipped.get("key") == physics_key(cfg):
        return Calibration(**shipped)
    return calibrate(cfg)


def with_calibrations(units: list[Unit]) -> list[Unit]:
    """The units, each carrying its calibration, computed (or read from the cache) here once
    per physics key: no worker, local or remote, calibrates again."""
    from elegant_mj.config import physics_key
    from elegant_mj.sim.calibration import calibrate

    cals: dict[str, dict[str, Any]] = {}
    out = []
    for u in units:
        cfg = config_of(u)
        key = physics_key(cfg)
        if key not in cals:
            cals[key] = calibrate(cfg).to_dict()
        out.append(replace(u, calibration=cals[key]))
    return out


def run_unit(unit: Unit) -> dict[str, Any]:
    """Run one unit in this process; returns its summary (also written to `unit.json`) and,
    under "timing", where its seconds went (not written: it differs from run to run)."""
    import numpy as np

    from elegant_mj.logs.optional import optional_logger
    from elegant_mj.sim.runner import learn
    from elegant_mj.sim.world import prepare_loop

    t_start = time.time()
    t0 = time.perf_counter()
    cfg = config_of(unit)
    cal = _calibration(cfg, unit)
    t_cal = time.perf_counter() - t0
    t_ready = prepare_loop(cfg)  # load or compile, once per process
    out = Path(unit.dir)
    snaps = list(unit.snapshots)

    def keep_snapshot(trial: int, _res: Any, w: np.ndarray) -> None:
        if trial in snaps:
            save_npy(out / _snapshot(trial), w)

    with optional_logger(cfg, out / "log.mcap") as logger:  # `experiment --mcap`: one per run
        summary = learn(cfg, out, resume=True, logger=logger, on_trial=keep_snapshot,
                        calibration=cal)
    if not all((out / _snapshot(t)).exists() for t in snaps):
        # Killed between a snapshot trial's checkpoint and its snapshot (or resumed from a run
        # without snapshots): the weights after that trial are gone, so run it again whole.
        for name in _RUN_FILES:
            remove(out / name)
        summary = learn(cfg, out, resume=False, on_trial=keep_snapshot, calibration=cal)
    result: dict[str, Any] = {"name": unit.name, "summary": summary.to_dict()}
    n_post = unit.post_trials
    records: list[dict[str, Any]] = []
    if n_post:
        records = frozen_replay(cfg, cal, np.load(out / "weights.npy"), n_post,
                                cfg.run.seed + 1_000_003, first_trial=cfg.run.trials)
        write_text_atomic(out / "post.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    frozen = unit.frozen
    if frozen:
        for t in frozen_lengths(unit):
            w = np.load(out / ("weights.npy" if t == cfg.run.trials else _snapshot(t)))
            test = frozen_replay(cfg, cal, w, unit.frozen_trials,
                                 cfg.run.seed + FROZEN_SEED_OFFSET)
            write_text_atomic(out / frozen_name(t), "".join(json.dumps(r) + "\n" for r in test))
            records += test
        result["frozen"] = frozen
    result["config"] = unit.config
    result["post_trials"] = n_post
    if snaps:
        result["snapshots"] = snaps
    write_text_atomic(out / "unit.json", json.dumps(result, indent=2))
    post_steps = sum(int(r["physics_steps"]) for r in records)
    # start/end place the unit among others (any host); busy_s is its own duration on a
    # monotonic clock, which a wall-clock step of the machine does not change.
    result["timing"] = {"start": t_start, "end": time.time(), "pid": os.getpid(),
                        "busy_s": round(time.perf_counter() - t0, 4),
                        "host": socket.gethostname(), "calibration_s": round(t_cal, 4),
                        "compile_s": round(t_ready, 4), "world": cfg.world.kind, "dir": unit.dir,
                        "physics_steps": int(summary.physics_steps) + post_steps}
    return result


def run_shipped_unit(spec: dict[str, Any]) -> dict[str, Any]:
    """`run_unit` on a unit shipped as `Unit.to_dict()`: the backends' default."""
    return run_unit(Unit.from_dict(spec))


def load_unit(unit: Unit) -> dict[str, Any]:
    return json.loads((Path(unit.dir) / "unit.json").read_text())


# Files a unit writes that decide its result; MCAP logs and the like are left alone.
_RUN_FILES = ("unit.json", "post.jsonl", *RUN_FILES)


def clear_stale(unit: Unit, resume: bool) -> None:
    """Make a unit start from scratch unless its directory holds a prefix of this very run.

    `learn(..., resume=True)` inside `run_unit` continues whatever `trials.jsonl` it finds, so
    a run without `--resume`, or a directory left by another configuration, must not leave
    old trials behind: they would silently become part of this run.
    """
    d = Path(unit.dir)
    if resume:
        try:
            saved = tomllib.loads((d / "config.toml").read_text())
        except (OSError, ValueError):
            saved = None
        if _same_but_trials(saved, unit.config):
            return  # the same run, maybe extended: `learn` checks and continues it
    for name in _RUN_FILES:
        remove(d / name)
    for snap in (*d.glob("weights-at-*.npy"), *d.glob("frozen-at-*.jsonl")):
        remove(snap)


def _same_but_trials(saved: Any, config: dict[str, Any]) -> bool:
    if not isinstance(saved, dict) or not isinstance(saved.get("run"), dict):
        return False
    a, b = copy.deepcopy(saved), copy.deepcopy(config)
    a["run"].pop("trials", None)
    b["run"].pop("trials", None)
    return a == b


def check_unit_files(unit: Unit) -> None:
    """Refuse (with a clear error) a unit directory whose run files cannot be used."""
    from elegant_mj.sim.run_files import ALL_FILES, check_run_files

    check_run_files(Path(unit.dir), (*_RUN_FILES, *ALL_FILES, "log.mcap.prev"))


def check_finished_files(unit: Unit) -> None:
    """A finished unit's files that the analyses read must read back: a damaged one (a disk
    fault, a hand edit) is named in one line before anything runs, not as an internal error
    in the analysis after every other unit has run. (unit.json itself: a damaged one makes
    the unit unfinished, so it runs again.)"""
    import numpy as np

    d = Path(unit.dir)
    lines = ["trials.jsonl", *(["post.jsonl"] if unit.post_trials else []),
             *(frozen_name(t) for t in (frozen_lengths(unit) if unit.frozen_trials else ()))]
    arrays = ["weights.npy", *(_snapshot(t) for t in unit.snapshots)]
    for name in (*lines, *arrays):
        p = d / name
        if not p.exists():  # not written by this kind of unit; if it should be, reading it
            continue        # fails with the OS's error, which names it
        try:
            if name.endswith(".npy"):
                a = np.load(p, allow_pickle=False)
                if a.dtype.kind != "f" or not np.all(np.isfinite(a)):
                    raise ValueError("not an array of finite numbers")
            else:
                for ln in p.read_text().splitlines():
                    if not isinstance(json.loads(ln), dict):
                        raise ValueError("a line is not a JSON object")
        except (OSError, ValueError, EOFError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise ResumeError(f"cannot resume: {p} of a finished run is damaged "
                              f"({why[:120]}); delete {d} to run it again") from None


KINEMATIC_TRIAL_COST = 1 / 80
"""A kinematic trial's cost in physical trials (`bench --kinematic`: 86.9x as many trials per
second, at load 28-30), for ordering a batch that holds both worlds' runs."""
COURSE_TRIAL_COST = 7.2
"""A course trial's cost in one-obstacle trials: 19.3 k physics steps against 3.1 k, each 1.17x
the one-obstacle model's (`study course --quick`, default configuration, and `bench
--studies`' bare samples of both models)."""


def unit_cost(u: Unit) -> float:
    """A unit's trials (training, recording, frozen tests, a study's test on `post_changes`),
    in one-obstacle trials of the physical world."""
    on_courses = bool(u.config.get("course", {}).get("enabled", False))
    tested_on_courses = bool((u.post_changes or {}).get("course.enabled", on_courses))
    tests = u.frozen_trials * (len(u.snapshots) + 1)
    trials = ((int(u.config["run"]["trials"]) + tests) * (COURSE_TRIAL_COST if on_courses else 1)
              + u.post_trials * (COURSE_TRIAL_COST if tested_on_courses else 1))
    kinematic = u.config.get("world", {}).get("kind") == "kinematic"
    return trials * KINEMATIC_TRIAL_COST if kinematic else float(trials)


def by_cost(specs: list[Unit]) -> list[Unit]:
    """Longest runs first, so that the pool does not end waiting on one long straggler."""
    return sorted(specs, key=unit_cost, reverse=True)

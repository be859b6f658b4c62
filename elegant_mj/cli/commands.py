"""The handlers of the `elegant-mj` commands: each resolves its configuration from the parsed
flags, checks its paths and calls the library."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from elegant_mj.cli.ownership import claim
from elegant_mj.cli.paths import check_out_file, check_run_file
from elegant_mj.config import Config, apply_overrides, load_toml, resolve, set_value, validate
from elegant_mj.errors import ConfigError, ResumeError
from elegant_mj.files import write_text_atomic, write_text_in_place

if TYPE_CHECKING:
    from elegant_mj.experiments.backend import Backend


def _resolve(args: argparse.Namespace, base: Config | None = None, **fields: object) -> Config:
    """Preset (or `base`), TOML file, `--set`, then the command's own flags; validated."""
    fields = {"world.kind": getattr(args, "world", None), **fields}
    if base is not None:
        cfg = base
        apply_overrides(cfg, args.overrides)
    else:
        cfg = resolve(args.preset or "default", args.config, args.overrides)
    for key, value in fields.items():
        if value is not None:
            set_value(cfg, key, value)
    return validate(cfg)


def _resume_base(args: argparse.Namespace, out: Path) -> Config | None:
    """On --resume without --preset or --config, the run's own config.toml is the base, so
    `--resume` alone continues the run as it was started (any flag given must still agree)."""
    saved = out / "config.toml"
    if not args.resume or args.preset is not None or args.config is not None:
        return None
    if not saved.is_file():
        return None
    return load_toml(saved, what="the run's config file")


def _backend(args: argparse.Namespace, progress: bool = True) -> Backend:
    """The batch backend of `--backend`, `--workers`, `--address` and `--resume`, checked
    (a bad value is one line, before any directory is claimed)."""
    from elegant_mj.experiments.backend import Backend

    return Backend(kind=args.backend, workers=args.workers, address=args.address,
                   resume=bool(args.resume), progress=progress)


def _prepare(cfg: Config) -> None:
    """The compiled loop of `cfg`'s world, loaded or compiled once for this process (signals
    held; on two cores when the cache is cold) before the command runs trials."""
    from elegant_mj.sim.world import prepare_loop

    prepare_loop(cfg)


def _cmd_learn(args: argparse.Namespace) -> None:
    if args.resume and args.weights:
        raise ResumeError("--resume continues the run's own weights; it cannot start from "
                          "--weights (drop one of them)")
    with claim(args.out, "learn") as out:
        _learn(args, out)


def _learn(args: argparse.Namespace, out: Path) -> None:
    from elegant_mj.sim.run_files import check_run_dir, load_weights, read_trials
    from elegant_mj.sim.runner import learn

    cfg = _resolve(args, _resume_base(args, out), **{
        "trial.scale": args.scale, "run.trials": args.trials, "run.seed": args.seed})
    if args.mcap:
        cfg.log.mcap = True
    if cfg.log.mcap:
        check_run_file(out, "log.mcap", "--mcap")
    weights = load_weights(args.weights, cfg.controller.n_cells) if args.weights else None
    check_run_dir(cfg, out, args.resume, weights)  # reads and checks; writes nothing
    if not args.resume:
        done = len(read_trials(out / "trials.jsonl")[0])
        if done or (out / "checkpoint.npz").exists():
            raise ResumeError(f"{out} already holds a run ({done} trials); continue it with "
                              f"--resume, or choose another --out")
    _prepare(cfg)
    hook = None
    if cfg.log.mcap:
        from elegant_mj.logs.run_logger import run_logger

        hook = run_logger(cfg, out / "log.mcap")
    try:
        summary = learn(cfg, out, weights=weights, resume=args.resume,
                        progress=not args.quiet, logger=hook)
    finally:
        if hook is not None:
            hook.close()
    print(f"{summary.trials} trials, {summary.errors_total} errors, last error at trial "
          f"{summary.last_error_trial}; results in {out}")


def _cmd_experiment(args: argparse.Namespace) -> None:
    from elegant_mj.experiments import registry

    backend = _backend(args)
    with claim(args.out, f"experiment {args.name}") as out:
        cfg = _resolve(args, _resume_base(args, out), **{"run.trials": args.trials})
        if args.mcap:
            cfg.log.mcap = True
        _prepare(cfg)
        registry.run_experiment(args.name, cfg, out, seeds=args.seeds, backend=backend,
                                mcap=args.mcap)


def _cmd_reproduce(args: argparse.Namespace) -> None:
    from elegant_mj.experiments.reproduce import reproduce

    backend = _backend(args)
    if args.extended:  # every study's sizes checked before the reproduction runs
        from elegant_mj.experiments.studies.run import all_sizes

        all_sizes(args.full)
    with claim(args.out, "reproduce") as out:
        cfg = _resolve(args, _resume_base(args, out))
        reproduce(cfg, out, full=args.full, backend=backend)
        if args.extended:
            from elegant_mj.experiments.studies.run import extend_report

            extend_report(cfg, out, full=args.full, backend=backend)


def _cmd_study(args: argparse.Namespace) -> None:
    from elegant_mj.experiments.studies.run import run_study

    backend = _backend(args, progress=not args.quiet)
    with claim(args.out, f"study {args.name}") as out:
        cfg = _resolve(args, _resume_base(args, out))
        run_study(args.name, cfg, out, full=args.full, backend=backend)


def _cmd_sweep(args: argparse.Namespace) -> None:
    from elegant_mj.experiments.sweep import sweep

    backend = _backend(args, progress=not args.quiet)
    world = args.world
    args.world = None  # "both" is not a world.kind: the sweep sets it per world
    with claim(args.out, "sweep") as out:
        cfg = _resolve(args, _resume_base(args, out))
        sweep(cfg, out, full=args.full, world=world or cfg.world.kind, backend=backend,
              search=args.search)


def _cmd_model(args: argparse.Namespace) -> None:
    from elegant_mj.sim.model import scene_xml

    path = check_out_file(args.path, "model export")
    cfg = _resolve(args, **{"trial.scale": args.scale})
    if path.is_file() or not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, scene_xml(cfg))  # a failed write keeps the old file
    else:
        write_text_in_place(path, scene_xml(cfg))  # a device or pipe: written as it is
    print(f"wrote {path}")


def _cmd_bench(args: argparse.Namespace) -> None:
    from elegant_mj.bench.main import main_bench

    for flag, n in (("--repeats", args.repeats), ("--trials", args.trials),
                    ("--soak-trials", args.soak_trials),
                    ("--workers", 1 if args.workers is None else args.workers)):
        if n < 1:
            raise ConfigError(f"{flag} must be at least 1, got {n}")
    if args.soak and args.soak_trials < 10:
        raise ConfigError(f"--soak-trials must be at least 10, got {args.soak_trials}")
    cfg = _resolve(args)
    _prepare(cfg)
    main_bench(cfg, repeats=args.repeats, trials=args.trials,
               reproduce=args.reproduce, soak_trials=args.soak_trials if args.soak else None,
               workers=args.workers, scaling=args.scaling, kinematic=args.kinematic,
               studies=args.studies, everything=args.all)


def _cmd_rollout(args: argparse.Namespace) -> None:
    from elegant_mj.cli.rollout import rollout_command

    if args.video is not None:
        check_out_file(args.video, "--video")
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    # --seed, if given, sets run.seed; otherwise run.seed from --config/--set/the preset.
    cfg = _resolve(args, **{"trial.scale": args.scale, "run.seed": args.seed})
    args.seed = cfg.run.seed
    if args.out is None:
        rollout_command(cfg, args, None)
        return
    with claim(args.out, "rollout") as out:
        rollout_command(cfg, args, out)


def _cmd_compare(args: argparse.Namespace) -> None:
    from elegant_mj.cli.compare import compare_command

    cfg = _resolve(args, **{"trial.scale": args.scale})
    with claim(args.out, "compare") as out:
        compare_command(cfg, args, out)


def _cmd_log(args: argparse.Namespace) -> None:
    from elegant_mj.logs.info import print_info
    from elegant_mj.logs.recover import recover

    if args.log_command == "info":
        print_info(args.file)
    else:
        recover(args.input, args.output)


COMMANDS = {"learn": _cmd_learn, "experiment": _cmd_experiment, "reproduce": _cmd_reproduce,
            "study": _cmd_study, "sweep": _cmd_sweep,
            "model": _cmd_model, "bench": _cmd_bench, "rollout": _cmd_rollout, "log": _cmd_log,
            "compare": _cmd_compare}

"""The `elegant-mj` command line.

Every error caused by input (a bad value, an unknown key, a corrupt file) or by a diverging
simulation ends in one line on stderr, `elegant-mj: error: ...`, and exit code 2. Whatever was
computed before the error stays on disk.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path
from typing import Any, NoReturn

from elegant_mj import __version__
from elegant_mj.cli.paths import check_out_dir, check_out_file, check_run_file
from elegant_mj.cli.safety import run_guarded
from elegant_mj.config import Config, apply_overrides, load_toml, resolve, set_value, validate
from elegant_mj.errors import ConfigError, ResumeError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"elegant-mj: error: {message} (see {self.prog} --help)\n")

    def _print_message(self, message: str, file: Any = None) -> None:
        # argparse swallows write errors; a closed stdout pipe is reported like any other.
        if message:
            (file or sys.stderr).write(message)


def _config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE.toml", help="load the configuration from TOML")
    p.add_argument("--preset", help="default or paper (literal constants); with --resume, the "
                   "run's own config.toml is the default")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field, e.g. --set controller.epsilon=0.5 (repeatable)")


def _backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=["process", "dask"], default="process",
                   help="process: a local process pool; dask: a Dask cluster "
                        "(needs the dask extra; default: %(default)s)")
    p.add_argument("--address", metavar="tcp://HOST:PORT",
                   help="Dask scheduler to use with --backend dask (default: a local cluster)")


def _resolve(args: argparse.Namespace, base: Config | None = None, **fields: object) -> Config:
    """Preset (or `base`), TOML file, `--set`, then the command's own flags; validated."""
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


def _workers(n: int | None) -> int | None:
    if n is not None and n < 1:
        raise ConfigError(f"--workers must be at least 1, got {n}")
    return n


_ADDRESS = re.compile(r"((tcp|tls|ucx|ws|wss)://)?([A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})")


def _address(args: argparse.Namespace) -> str | None:
    a = args.address
    if a is None:
        return None
    if args.backend != "dask":
        raise ConfigError("--address is a Dask scheduler address; it needs --backend dask")
    m = _ADDRESS.fullmatch(a)
    if m is None or not 1 <= int(m.group(4)) <= 65535:
        raise ConfigError(f"--address {a!r} is not a Dask scheduler address "
                          f"(e.g. tcp://host:8786)")
    return a


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="elegant-mj", description="Elegant stepping on a physical MuJoCo leg.")
    ap.add_argument("--version", action="version", version=f"elegant-mj {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("learn", help="one learning run")
    p.add_argument("--scale", type=_float, help="obstacle scale, 0.2-1.5 (trial.scale)")
    p.add_argument("--trials", type=_int, help="number of trials (run.trials)")
    p.add_argument("--seed", type=_int, help="seed (run.seed)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="run directory: config.toml, calibration.json, trials.jsonl, weights.npy")
    p.add_argument("--weights", metavar="FILE.npy", help="start from these weights")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in DIR from its last finished trial")
    p.add_argument("--mcap", action="store_true", help="write an MCAP log (log.mcap)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _config_args(p)

    p = sub.add_parser("experiment", help="one of the paper's experiments")
    p.add_argument("name", choices=["quick-learning", "footstep-variance", "weights-vs-size"],
                   help="experiment 1, 2 or 3 of the paper")
    p.add_argument("--seeds", type=_int, default=10,
                   help="learning runs, seeds 0..N-1 (default: %(default)s)")
    p.add_argument("--trials", type=_int, help="trials per learning run (run.trials)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="experiment directory: one subdirectory per run, summary.json")
    p.add_argument("--workers", type=_int, help="worker processes (default: all cores)")
    _backend_args(p)
    p.add_argument("--resume", action="store_true",
                   help="keep the finished runs in DIR and do only the missing ones")
    p.add_argument("--mcap", action="store_true", help="write an MCAP log per run")
    _config_args(p)

    p = sub.add_parser("reproduce", help="run the paper's experiments and write REPORT.md")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small sizes (default)")
    g.add_argument("--full", action="store_true", help="the paper's sizes")
    p.add_argument("--out", default="runs/reproduce", metavar="DIR",
                   help="output directory: the experiments, figures and REPORT.md "
                        "(default: %(default)s)")
    p.add_argument("--workers", type=_int, help="worker processes (default: all cores)")
    _backend_args(p)
    p.add_argument("--resume", action="store_true",
                   help="keep the finished runs in DIR and do only the missing ones")
    p.add_argument("--extended", action="store_true",
                   help="also run the three studies beyond the paper (gating, course, noise)")
    _config_args(p)

    p = sub.add_parser("study", help="a study beyond the paper: gating, course or noise")
    p.add_argument("name", choices=["gating", "course", "noise"], help="which study")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small sizes, about a minute (default)")
    g.add_argument("--full", action="store_true", help="10 seeds, the study's full sizes")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="study directory: its runs, tables and report")
    p.add_argument("--workers", type=_int, help="worker processes (default: all cores)")
    _backend_args(p)
    p.add_argument("--resume", action="store_true", help="skip the runs already finished")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _config_args(p)

    p = sub.add_parser("model", help="model utilities")
    msub = p.add_subparsers(dest="model_command", required=True, parser_class=_Parser)
    e = msub.add_parser("export", help="write the compiled scene as one MJCF file")
    e.add_argument("path", metavar="PATH.xml", help="file to write")
    e.add_argument("--scale", type=_float, help="obstacle scale, 0.2-1.5 (trial.scale)")
    _config_args(e)

    p = sub.add_parser("bench", help="print throughput figures as JSON")
    p.add_argument("--repeats", type=_int, default=5,
                   help="interleaved repeats; medians are reported (default: %(default)s)")
    p.add_argument("--trials", type=_int, default=10, help="trials per closed-loop repeat")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--reproduce", action="store_true",
                   help="time `reproduce --quick` cold and warm against its physics-limited time")
    g.add_argument("--soak", action="store_true",
                   help="resident memory over a long learning run (--soak-trials)")
    g.add_argument("--scaling", action="store_true",
                   help="time `reproduce --full` with 1 and 2 workers and project it for N")
    p.add_argument("--soak-trials", type=_int, default=10_000, metavar="N",
                   help="trials of the --soak run (default 10000; memory is compared after 1000)")
    p.add_argument("--workers", type=_int,
                   help="workers of the --reproduce runs (default: all cores)")
    _config_args(p)

    p = sub.add_parser("rollout", help="headless rollouts through dm_control")
    p.add_argument("--policy", choices=["elegant", "cpg", "random"], default="elegant",
                   help="elegant: the learning controller; cpg: it with frozen zero weights; "
                        "random: uniform Lift (default: %(default)s)")
    p.add_argument("--episodes", type=_int, default=1,
                   help="episodes (trials) to run (default: %(default)s)")
    p.add_argument("--scale", type=_float, help="obstacle scale, 0.2-1.5 (trial.scale)")
    p.add_argument("--seed", type=_int,
                   help="seed of start distances, noise and the random policy (run.seed; "
                        "default: the configuration's)")
    p.add_argument("--weights", metavar="FILE.npy", help="start the elegant policy from these")
    p.add_argument("--out", metavar="DIR",
                   help="write config.toml, rollouts.jsonl and weights.npy here")
    p.add_argument("--video", metavar="FILE.mp4",
                   help="record the side camera offscreen (needs the video extra)")
    p.add_argument("--mcap", action="store_true", help="write DIR/log.mcap (needs --out)")
    _config_args(p)

    p = sub.add_parser("compare", help="BLN, CMA-ES and PPO learning the same task")
    p.add_argument("--learners", default="bln,cmaes,ppo",
                   help="comma-separated subset of bln, cmaes, ppo (default: all three)")
    p.add_argument("--seeds", type=_int, help="runs per learner, seeds 0..K-1 (default 3)")
    p.add_argument("--budget-trials", type=_int, help="trials (episodes) per run (default 500)")
    p.add_argument("--scale", type=_float, help="obstacle scale (sets trial.scale)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="results, config, curves.png and REPORT.md; rerun to resume")
    p.add_argument("--quick", action="store_true",
                   help="1 seed and 100 trials unless given; trials time out after 10 "
                        "cycles (a small, fast comparison)")
    _config_args(p)

    p = sub.add_parser("log", help="MCAP log utilities")
    lsub = p.add_subparsers(dest="log_command", required=True, parser_class=_Parser)
    i = lsub.add_parser("info", help="topics, counts, time range, trials and reflexes")
    i.add_argument("file", help="an MCAP log (log.mcap)")
    r = lsub.add_parser("recover", help="rewrite a truncated MCAP file into a valid one")
    r.add_argument("input", help="the truncated log")
    r.add_argument("output", help="where to write the recovered log")
    return ap


def _cmd_learn(args: argparse.Namespace) -> None:
    from elegant_mj.sim.run_files import check_run_dir, load_weights, read_trials
    from elegant_mj.sim.runner import learn

    if args.resume and args.weights:
        raise ResumeError("--resume continues the run's own weights; it cannot start from "
                          "--weights (drop one of them)")
    out = check_out_dir(args.out)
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

    out = check_out_dir(args.out)
    cfg = _resolve(args, _resume_base(args, out), **{"run.trials": args.trials})
    if args.mcap:
        cfg.log.mcap = True
    registry.run_experiment(args.name, cfg, out, seeds=args.seeds,
                            workers=_workers(args.workers), resume=args.resume, mcap=args.mcap,
                            backend=args.backend, address=_address(args))


def _cmd_reproduce(args: argparse.Namespace) -> None:
    from elegant_mj.experiments.reproduce import reproduce

    out = check_out_dir(args.out)
    workers, address = _workers(args.workers), _address(args)
    cfg = _resolve(args, _resume_base(args, out))
    reproduce(cfg, out, full=args.full, workers=workers, backend=args.backend,
              address=address, resume=args.resume)
    if args.extended:
        from elegant_mj.experiments.studies.run import extend_report

        extend_report(cfg, out, full=args.full, workers=workers, backend=args.backend,
                      address=address, resume=args.resume)


def _cmd_study(args: argparse.Namespace) -> None:
    from elegant_mj.experiments.studies.run import run_study

    out = check_out_dir(args.out)
    workers, address = _workers(args.workers), _address(args)
    cfg = _resolve(args, _resume_base(args, out))
    run_study(args.name, cfg, out, full=args.full, workers=workers, resume=args.resume,
              backend=args.backend, address=address, progress=not args.quiet)


def _cmd_model(args: argparse.Namespace) -> None:
    from elegant_mj.sim.model import export_xml

    path = check_out_file(args.path, "model export")
    cfg = _resolve(args, **{"trial.scale": args.scale})
    if path.is_file() or not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        # Export beside the target and rename it over, so that a failed write keeps the old.
        tmp = path.with_name(path.name + ".tmp")
        try:
            export_xml(cfg, tmp)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
    else:
        export_xml(cfg, path)  # a device or pipe: written as it is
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
    main_bench(_resolve(args), repeats=args.repeats, trials=args.trials,
               reproduce=args.reproduce, soak_trials=args.soak_trials if args.soak else None,
               workers=args.workers, scaling=args.scaling)


def _cmd_rollout(args: argparse.Namespace) -> None:
    from elegant_mj.cli.rollout import rollout_command

    if args.out is not None:
        check_out_dir(args.out)
    if args.video is not None:
        check_out_file(args.video, "--video")
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    # --seed, if given, sets run.seed; otherwise run.seed from --config/--set/the preset.
    cfg = _resolve(args, **{"trial.scale": args.scale, "run.seed": args.seed})
    args.seed = cfg.run.seed
    rollout_command(cfg, args)


def _cmd_compare(args: argparse.Namespace) -> None:
    from elegant_mj.cli.compare import compare_command

    compare_command(_resolve(args, **{"trial.scale": args.scale}), args)


def _cmd_log(args: argparse.Namespace) -> None:
    from elegant_mj.logs.info import print_info
    from elegant_mj.logs.recover import recover

    if args.log_command == "info":
        print_info(args.file)
    else:
        recover(args.input, args.output)


COMMANDS = {"learn": _cmd_learn, "experiment": _cmd_experiment, "reproduce": _cmd_reproduce,
            "study": _cmd_study,
            "model": _cmd_model, "bench": _cmd_bench, "rollout": _cmd_rollout, "log": _cmd_log,
            "compare": _cmd_compare}


def _quiet_mujoco_warnings() -> None:
    """dm_control logs MuJoCo's warnings through absl; a diverging run is reported once, as
    the one-line error, not also as a log record."""
    from absl import logging as absl_logging  # absl comes with dm_control

    absl_logging.set_verbosity(absl_logging.ERROR)


def _run(argv: list[str] | None) -> Any:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help, or a one-line usage error
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    _quiet_mujoco_warnings()
    COMMANDS[args.command](args)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command; every failure ends in one line on stderr (see `cli.safety`)."""
    return run_guarded(_run, argv)


def entry() -> None:
    """The `elegant-mj` console command: `main`, then exit without the interpreter's last
    garbage collections. numba, scipy and matplotlib leave about a million objects, which
    teardown collected several times over, 0.4 s of every command's wall time; frozen, they
    are left to the operating system. Every file is closed by then (`main` closes its own)."""
    code = main()
    import gc

    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()

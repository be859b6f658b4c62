"""The `elegant-mj` command line.

Every error caused by input (a bad value, an unknown key, a corrupt file) or by a diverging
simulation ends in one line on stderr, `elegant-mj: error: ...`, and exit code 2. Whatever was
computed before the error stays on disk.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import NoReturn

from elegant_mj import __version__
from elegant_mj.config import Config, resolve, set_value, validate
from elegant_mj.errors import ElegantError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"elegant-mj: error: {message} (see {self.prog} --help)\n")


def _config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE.toml", help="load the configuration from TOML")
    p.add_argument("--preset", default="default", help="default or paper (literal constants)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field, e.g. --set controller.epsilon=0.5 (repeatable)")


def _resolve(args: argparse.Namespace, **fields: object) -> Config:
    cfg = resolve(args.preset, args.config, args.overrides)
    for key, value in fields.items():
        if value is not None:
            set_value(cfg, key, value)
    return validate(cfg)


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
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--weights", metavar="FILE.npy", help="start from these weights")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR")
    p.add_argument("--mcap", action="store_true", help="write an MCAP log (log.mcap)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _config_args(p)

    p = sub.add_parser("experiment", help="one of the paper's experiments")
    p.add_argument("name", choices=["quick-learning", "footstep-variance", "weights-vs-size"])
    p.add_argument("--seeds", type=_int, default=10)
    p.add_argument("--trials", type=_int)
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--workers", type=_int, help="worker processes (default: all cores)")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--mcap", action="store_true", help="write an MCAP log per run")
    _config_args(p)

    p = sub.add_parser("reproduce", help="run the paper's experiments and write REPORT.md")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small sizes (default)")
    g.add_argument("--full", action="store_true", help="the paper's sizes")
    p.add_argument("--out", default="runs/reproduce", metavar="DIR")
    p.add_argument("--workers", type=_int)
    p.add_argument("--backend", choices=["process", "dask"], default="process")
    p.add_argument("--address", help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true")
    _config_args(p)

    p = sub.add_parser("model", help="model utilities")
    msub = p.add_subparsers(dest="model_command", required=True, parser_class=_Parser)
    e = msub.add_parser("export", help="write the compiled scene as one MJCF file")
    e.add_argument("path", metavar="PATH.xml")
    e.add_argument("--scale", type=_float)
    _config_args(e)

    p = sub.add_parser("bench", help="print throughput figures as JSON")
    p.add_argument("--repeats", type=_int, default=5)
    p.add_argument("--trials", type=_int, default=10, help="trials per closed-loop repeat")
    _config_args(p)

    p = sub.add_parser("rollout", help="headless rollouts through dm_control")
    p.add_argument("--policy", choices=["elegant", "cpg", "random"], default="elegant")
    p.add_argument("--episodes", type=_int, default=1)
    p.add_argument("--scale", type=_float)
    p.add_argument("--seed", type=_int, default=0)
    p.add_argument("--weights", metavar="FILE.npy")
    p.add_argument("--out", metavar="DIR")
    p.add_argument("--video", metavar="FILE.mp4")
    p.add_argument("--mcap", action="store_true")
    _config_args(p)

    p = sub.add_parser("log", help="MCAP log utilities")
    lsub = p.add_subparsers(dest="log_command", required=True, parser_class=_Parser)
    i = lsub.add_parser("info", help="topics, counts, time range, trials and reflexes")
    i.add_argument("file")
    r = lsub.add_parser("recover", help="rewrite a truncated MCAP file into a valid one")
    r.add_argument("input")
    r.add_argument("output")
    return ap


def _cmd_learn(args: argparse.Namespace) -> None:
    from elegant_mj.sim.runner import learn, load_weights

    cfg = _resolve(args, **{"trial.scale": args.scale, "run.trials": args.trials,
                            "run.seed": args.seed})
    if args.mcap:
        cfg.log.mcap = True
    weights = load_weights(args.weights, cfg.controller.n_cells) if args.weights else None
    hook = None
    if cfg.log.mcap:
        from elegant_mj.logs.mcap_log import run_logger

        hook = run_logger(cfg, Path(args.out) / "log.mcap")
    try:
        summary = learn(cfg, args.out, weights=weights, resume=args.resume,
                        progress=not args.quiet, logger=hook)
    finally:
        if hook is not None:
            hook.close()
    print(f"{summary.trials} trials, {summary.errors_total} errors, last error at trial "
          f"{summary.last_error_trial}; results in {args.out}")


def _cmd_experiment(args: argparse.Namespace) -> None:
    from elegant_mj.experiments import registry

    cfg = _resolve(args, **{"run.trials": args.trials})
    registry.run_experiment(args.name, cfg, Path(args.out), seeds=args.seeds,
                            workers=args.workers, resume=args.resume, mcap=args.mcap)


def _cmd_reproduce(args: argparse.Namespace) -> None:
    from elegant_mj.experiments.reproduce import reproduce

    cfg = _resolve(args)
    reproduce(cfg, Path(args.out), full=args.full, workers=args.workers, backend=args.backend,
              address=args.address, resume=args.resume)


def _cmd_model(args: argparse.Namespace) -> None:
    from elegant_mj.sim.model import export_xml

    cfg = _resolve(args, **{"trial.scale": args.scale})
    export_xml(cfg, args.path)
    print(f"wrote {args.path}")


def _cmd_bench(args: argparse.Namespace) -> None:
    from elegant_mj.bench.main import main_bench

    main_bench(_resolve(args), repeats=max(1, args.repeats), trials=max(1, args.trials))


def _cmd_rollout(args: argparse.Namespace) -> None:
    from elegant_mj.cli.rollout import rollout_command

    cfg = _resolve(args, **{"trial.scale": args.scale})
    rollout_command(cfg, args)


def _cmd_log(args: argparse.Namespace) -> None:
    from elegant_mj.logs import mcap_tools

    if args.log_command == "info":
        mcap_tools.print_info(args.file)
    else:
        mcap_tools.recover(args.input, args.output)


COMMANDS = {"learn": _cmd_learn, "experiment": _cmd_experiment, "reproduce": _cmd_reproduce,
            "model": _cmd_model, "bench": _cmd_bench, "rollout": _cmd_rollout, "log": _cmd_log}


def _quiet_mujoco_warnings() -> None:
    """dm_control logs MuJoCo's warnings through absl; a diverging run is reported once, as
    the one-line error, not also as a log record."""
    try:
        from absl import logging as absl_logging
    except ImportError:  # pragma: no cover - absl comes with dm_control
        return
    absl_logging.set_verbosity(absl_logging.ERROR)


def _sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help, or a one-line usage error
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    signal.signal(signal.SIGTERM, _sigterm)
    _quiet_mujoco_warnings()
    try:
        COMMANDS[args.command](args)
    except ElegantError as exc:
        print(f"elegant-mj: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("elegant-mj: interrupted; finished results are on disk (use --resume)",
              file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:
        print(f"elegant-mj: error: missing module {exc.name!r} (is the package installed with "
              f"its extras?)", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The `elegant-mj` argument parser: every command, its flags and their help."""

from __future__ import annotations

import argparse
import sys
from typing import Any, NoReturn

from elegant_mj import __version__
from elegant_mj.config.declare import SCALE
from elegant_mj.config.validate import DECLARED

SCALE_HELP = f"obstacle scale, {SCALE.dash()} (trial.scale)"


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


def _world_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", choices=DECLARED["world.kind"][1].choices,
                   help="physical: the MuJoCo leg (default); kinematic: the paper's own world, "
                        "whose foot passes through the obstacle (world.kind)")


def _batch_args(p: argparse.ArgumentParser, resume: str) -> None:
    """The flags of a batch of runs, which `cli.commands._backend` makes one
    `experiments.backend.Backend` of; `resume` is the command's own --resume help."""
    p.add_argument("--workers", type=_int, help="worker processes (default: all cores)")
    p.add_argument("--backend", choices=["process", "dask"], default="process",
                   help="process: a local process pool; dask: a Dask cluster "
                        "(needs the dask extra; default: %(default)s)")
    p.add_argument("--address", metavar="tcp://HOST:PORT",
                   help="Dask scheduler to use with --backend dask (default: a local cluster)")
    p.add_argument("--resume", action="store_true", help=resume)


def _size_args(p: argparse.ArgumentParser, quick: str, full: str) -> None:
    """--quick (the default) or --full: a command's preset sizes."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help=quick)
    g.add_argument("--full", action="store_true", help=full)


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
    p.add_argument("--scale", type=_float, help=SCALE_HELP)
    p.add_argument("--trials", type=_int, help="number of trials (run.trials)")
    p.add_argument("--seed", type=_int, help="seed (run.seed)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="run directory: config.toml, calibration.json, trials.jsonl, weights.npy")
    p.add_argument("--weights", metavar="FILE.npy", help="start from these weights")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in DIR from its last finished trial")
    p.add_argument("--mcap", action="store_true", help="write an MCAP log (log.mcap)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _world_arg(p)
    _config_args(p)

    p = sub.add_parser("experiment", help="one of the paper's experiments")
    p.add_argument("name", choices=["quick-learning", "footstep-variance", "weights-vs-size"],
                   help="experiment 1, 2 or 3 of the paper")
    p.add_argument("--seeds", type=_int, default=10,
                   help="learning runs, seeds 0..N-1 (default: %(default)s)")
    p.add_argument("--trials", type=_int, help="trials per learning run (run.trials)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="experiment directory: one subdirectory per run, summary.json")
    _batch_args(p, "keep the finished runs in DIR and do only the missing ones")
    p.add_argument("--mcap", action="store_true", help="write an MCAP log per run")
    _world_arg(p)
    _config_args(p)

    p = sub.add_parser("reproduce", help="run the paper's experiments and write REPORT.md")
    _size_args(p, "small sizes (default)", "the paper's sizes")
    p.add_argument("--out", default="runs/reproduce", metavar="DIR",
                   help="output directory: the experiments, figures and REPORT.md "
                        "(default: %(default)s)")
    _batch_args(p, "keep the finished runs in DIR and do only the missing ones")
    p.add_argument("--extended", action="store_true",
                   help="also run the three studies beyond the paper (gating, course, noise)")
    _world_arg(p)
    _config_args(p)

    p = sub.add_parser("sweep", help="which model parameters decide the claims: every claim "
                       "graded at each value of each parameter, one at a time")
    _size_args(p, "small sizes per point (default)",
               "sizes that decide every claim at every point (SWEEP_FULL)")
    p.add_argument("--world", choices=["physical", "kinematic", "both"],
                   help="the world(s) to sweep in (default: the configuration's world.kind)")
    p.add_argument("--search", action="store_true",
                   help="then search the two most decisive parameters' combinations for a "
                        "setting where every claim holds, and grade the best with reproduce")
    p.add_argument("--out", default="runs/sweep", metavar="DIR",
                   help="output directory: a reproduction per point, results.json, figures "
                        "and REPORT.md (default: %(default)s)")
    _batch_args(p, "keep the finished runs and graded points in DIR; the grid, worlds, "
                   "sizes and configuration must be the ones it was started with")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _config_args(p)

    p = sub.add_parser("study", help="a study beyond the paper: gating, course or noise")
    p.add_argument("name", choices=["gating", "course", "noise"], help="which study")
    _size_args(p, "small sizes, about a minute (default)", "10 seeds, the study's full sizes")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="study directory: its runs, tables and report")
    _batch_args(p, "skip the runs already finished")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _world_arg(p)
    _config_args(p)

    p = sub.add_parser("model", help="model utilities")
    msub = p.add_subparsers(dest="model_command", required=True, parser_class=_Parser)
    e = msub.add_parser("export", help="write the compiled scene as one MJCF file")
    e.add_argument("path", metavar="PATH.xml", help="file to write")
    e.add_argument("--scale", type=_float, help=SCALE_HELP)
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
    g.add_argument("--kinematic", action="store_true",
                   help="the kinematic world: trials per second against the physical one, and "
                        "`reproduce --quick/--full --world kinematic` against 5 s and 60 s")
    g.add_argument("--studies", action="store_true",
                   help="time each study's --quick against its physics-limited time")
    g.add_argument("--all", action="store_true",
                   help="throughput, --reproduce and --studies in one run, with a summary of "
                        "each figure against its goal")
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
    p.add_argument("--scale", type=_float, help=SCALE_HELP)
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

    p = sub.add_parser("compare", help="BLN, CMA-ES, ES and PPO (two tasks) learning the "
                                       "same task")
    p.add_argument("--learners", default="bln,cmaes,es,ppo,ppo_bl",
                   help="comma-separated subset of bln, cmaes, es, ppo, ppo_bl (default: all)")
    p.add_argument("--seeds", type=_int, help="runs per learner, seeds 0..K-1 (default 5)")
    p.add_argument("--budget-trials", type=_int,
                   help="trials (episodes) per run (default 5000)")
    p.add_argument("--scale", type=_float, help="obstacle scale (sets trial.scale)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="results, config, curves.png, results.json and REPORT.md")
    p.add_argument("--resume", action="store_true",
                   help="continue the comparison in --out: finished runs are read back")
    p.add_argument("--tune", action="store_true",
                   help="first search 4 hyperparameter configurations per baseline on "
                        "tuning seeds 1000.. (disjoint from the reported ones)")
    p.add_argument("--tune-budget", type=_int, default=500,
                   help="trials per search run (default 500)")
    p.add_argument("--tune-seeds", type=_int, default=1,
                   help="tuning seeds per configuration (default 1)")
    p.add_argument("--workers", type=_int, default=2,
                   help="processes, one (learner, seed) each (default 2)")
    p.add_argument("--quick", action="store_true",
                   help="1 seed and 100 trials unless given, no search; trials time out "
                        "after 10 cycles (a small, fast comparison)")
    _config_args(p)

    p = sub.add_parser("log", help="MCAP log utilities")
    lsub = p.add_subparsers(dest="log_command", required=True, parser_class=_Parser)
    i = lsub.add_parser("info", help="topics, counts, time range, trials and reflexes")
    i.add_argument("file", help="an MCAP log (log.mcap)")
    r = lsub.add_parser("recover", help="rewrite a truncated MCAP file into a valid one")
    r.add_argument("input", help="the truncated log")
    r.add_argument("output", help="where to write the recovered log")
    return ap



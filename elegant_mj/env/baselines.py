"""Reference policies for the reward's ordering (docs/ENV.md): the trained and untrained
built-in controller against degenerate policies (constant Lift, uniform random), each run
through the dm_control environment from `Task.random` starts.

`python -m elegant_mj.env.baselines` prints the table that docs/ENV.md quotes.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.env.loading import load
from elegant_mj.env.policy import elegant_policy
from elegant_mj.sim.calibration import Calibration, calibrate
from elegant_mj.sim.runner import learn

CONSTANT_LIFTS = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 5.0, 10.0, 20.0)
"""Constant Lift policies: below the preload (foot down), the gait's range, the hip limit
(about 1.4: the foot hovers), and up to the ctrlrange's 20."""

Act = Callable[[Any], np.ndarray]


def trained_weights(cfg: Config, cal: Calibration, trials: int = 100) -> np.ndarray:
    """BLN weights after `trials` learning trials of the batch runner (seed cfg.run.seed)."""
    c = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, trials=trials))
    last: list[np.ndarray] = []
    learn(c, calibration=cal, on_trial=lambda i, res, w: last.append(w.copy()))
    return last[-1]


def episode_returns(cfg: Config, cal: Calibration, make_act: Callable[[Any], Act], seed: int,
                    episodes: int) -> list[dict[str, Any]]:
    """`episodes` episodes from `Task.random` = `seed` starts; the policy is built once per
    environment by `make_act(env)`. Returns the episode records."""
    env = load(config=cfg, calibration=cal, random=seed)
    act = make_act(env)
    out = []
    for _ in range(episodes):
        ts = env.reset()
        while not ts.last():
            ts = env.step(act(ts.observation))
        out.append(env.task.episode_record())
    return out


def policies(weights: np.ndarray, seed: int) -> dict[str, Callable[[Any], Act]]:
    """Name -> `make_act(env)` for every reference policy."""
    made: dict[str, Callable[[Any], Act]] = {
        "elegant (trained, frozen)": lambda env: elegant_policy(env, weights=weights,
                                                                learn=False).act,
        "cpg (untrained)": lambda env: elegant_policy(env, learn=False).act,
    }
    for lift in CONSTANT_LIFTS:
        made[f"constant lift {lift:g}"] = lambda env, v=lift: (lambda obs: np.array([v]))

    def uniform(env: Any) -> Act:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xAC7]))
        spec = env.action_spec()
        return lambda obs: rng.uniform(spec.minimum, spec.maximum)

    made["uniform random"] = uniform
    return made


def ordering_table(scales: Iterable[float], seeds: Iterable[int], episodes: int,
                   trials: int = 100, timeout_cycles: int = 10,
                   weights: dict[float, np.ndarray] | None = None
                   ) -> dict[float, dict[str, list[float]]]:
    """scale -> policy -> mean return per seed. The controller episodes are `episodes` long
    per seed; degenerate ones (deterministic but for the start) one per seed."""
    table: dict[float, dict[str, list[float]]] = {}
    for scale in scales:
        cfg = Config()
        cfg.trial.scale = float(scale)
        cal = calibrate(cfg)
        w = (weights or {}).get(scale)
        if w is None:
            w = trained_weights(cfg, cal, trials)
        short = dataclasses.replace(cfg, trial=dataclasses.replace(
            cfg.trial, timeout_cycles=timeout_cycles))
        row: dict[str, list[float]] = {}
        for seed in seeds:
            for name, make in policies(w, seed).items():
                n = episodes if name.startswith(("elegant", "cpg", "uniform")) else 1
                recs = episode_returns(short, cal, make, seed, n)
                row.setdefault(name, []).append(statistics.fmean(r["return"] for r in recs))
        table[scale] = row
    return table


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scales", type=float, nargs="+", default=[0.8, 1.2, 1.5])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    table = ordering_table(args.scales, args.seeds, args.episodes)
    for scale, row in table.items():
        print(f"\nscale {scale:g} (mean return per seed {args.seeds})")
        for name, vals in sorted(row.items(), key=lambda kv: -statistics.fmean(kv[1])):
            print(f"  {name:28s} " + " ".join(f"{v:8.3f}" for v in vals))


if __name__ == "__main__":
    main()

"""Name -> experiment, for `elegant-mj experiment NAME`."""

from __future__ import annotations

import json
from pathlib import Path

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.experiments.backend import Backend


def run_experiment(name: str, cfg: Config, out: Path, seeds: int = 10,
                   backend: Backend = Backend(), mcap: bool = False) -> dict:
    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {seeds}")
    if mcap:
        cfg.log.mcap = True
    from elegant_mj.sim.run_files import check_tree, refuse_overwrite

    check_tree(out)
    if not backend.resume:
        refuse_overwrite(out, "experiment")
    else:
        from elegant_mj.sim.run_files import check_same_run, saved_trials

        # Extending run.trials continues every run; fewer would drop finished trials.
        check_same_run(cfg, out, done=saved_trials(out), what="experiment")
    if name == "quick-learning":
        from elegant_mj.experiments import quick_learning

        summary = quick_learning.run(cfg, out, seeds=seeds, backend=backend)
    elif name == "footstep-variance":
        from elegant_mj.experiments import footstep_variance

        summary = footstep_variance.run(cfg, out, seeds=seeds, backend=backend)
    elif name == "weights-vs-size":
        from elegant_mj.experiments import weights_size

        summary = weights_size.run(cfg, out, seeds=seeds, backend=backend)
    else:  # pragma: no cover - argparse restricts the names
        raise ConfigError(f"unknown experiment {name!r}")
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, dict)}, indent=2))
    return summary

"""Measure the clearance window: from which last-stance distances does one swing clear the
obstacle without touching it?

With zero weights (no BLN modulation), trials start on a fine grid of d0; each trial's last
stance before the obstacle is paired with whether the trial cleared with no reflex. The window
is the range of last-stance distances (in S) that clear. It is the physical counterpart of the
paper's kinematic sweet spot, and the evidence for the lift-reflex height default.

    python -m experiments.clearance_window --set controller.lift_reflex_height=1.5
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from elegant_mj.config import Config, apply_overrides, validate
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.world import make_runner


def clearance_window(cfg: Config, n: int = 101) -> dict[str, object]:
    params = params_for(cfg, calibrate(cfg))
    params.learn = False
    runner = make_runner(cfg, params)
    pairs = []
    for d0 in np.linspace(cfg.trial.d0_min, cfg.trial.d0_max, n):
        res = runner.run(float(d0))
        before = [x for x in res.footfalls if x > 0.0]
        if before:
            pairs.append((before[-1], not res.error))
    clear = [d for d, ok in pairs if ok]
    hit = [d for d, ok in pairs if not ok]
    return {
        "scale": cfg.trial.scale,
        "lift_reflex_height_u": cfg.controller.lift_reflex_height,
        "window_lo_S": min(clear) if clear else None,
        "window_hi_S": max(clear) if clear else None,
        "window_width_S": (max(clear) - min(clear)) if clear else 0.0,
        "clear_fraction": len(clear) / max(1, len(pairs)),
        "hits_inside_window": sum(1 for d in hit if clear and min(clear) <= d <= max(clear)),
        "trials": len(pairs),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--n", type=int, default=101)
    args = ap.parse_args(argv)
    cfg = Config()
    apply_overrides(cfg, args.set)
    print(json.dumps(clearance_window(validate(cfg), args.n), indent=2))


if __name__ == "__main__":
    main()

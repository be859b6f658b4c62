"""Why each literal constant of `elegant_mj.sim.literals.READINGS` cannot run even in the paper's
own world, measured: the kinematic world with the paper's constants, every other reading
applied, and this one literal (`world.literal_readings` off for it).

`measure(cfg)` returns one record per reading: the declaration (name, keys, literal, reading,
what it is read as, why) and the numbers of the run that shows it. It takes about a second
(learning runs of `EVIDENCE_TRIALS` trials in the kinematic world), so the report measures it
with the code it reports on instead of quoting a stored figure.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from elegant_mj.config import Config, paper_preset, set_value
from elegant_mj.sim import kernel as K
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.literals import READINGS, LiteralReading
from elegant_mj.sim.trial import d0_for_trial
from elegant_mj.sim.world import make_runner

EVIDENCE_TRIALS = 150
"""Trials of each evidence run: the paper's Experiment 1 learns in about 100."""


def literal_config(base: Config, literal: LiteralReading) -> Config:
    """`base` in the kinematic world with every reading but `literal` applied by hand, and the
    literal itself as the paper wrote it; readings off, so it runs as it is."""
    cfg = copy.deepcopy(base)
    cfg.world.kind = "kinematic"
    cfg.world.literal_readings = False
    for r in READINGS:
        values = r.literal if r is literal else r.reading
        for k, v in zip(r.keys, values, strict=True):
            set_value(cfg, k, v)
    return cfg


def _run(cfg: Config, trials: int, log_every: int = 0) -> dict[str, Any]:
    """A learning run of `trials` from seed `cfg.run.seed`, in memory: what the evidence uses."""
    cal = calibrate(cfg)
    runner = make_runner(cfg, params_for(cfg, cal), seed=cfg.run.seed, log_every=log_every)
    errors, touchdowns, bls, outcomes = 0, [], [], {}
    min_h: list[float] = []
    for i in range(trials):
        res = runner.run(d0_for_trial(cfg, cfg.run.seed, i))
        errors += res.error
        touchdowns.append(len(res.footfalls))
        bls += res.bl
        outcomes[res.outcome] = outcomes.get(res.outcome, 0) + 1
        if res.frames is not None:
            late = res.frames[res.frames[:, K.FRAME.time] >= 2 * cfg.controller.period]
            min_h.append(float(late[:, K.FRAME.foot_z].min()) / cfg.model.unit_length)
    w = runner.weights
    return {"trials": trials, "errors": errors, "touchdowns_per_trial": float(np.mean(touchdowns)),
            "outcomes": outcomes, "bl_values": sorted({round(b, 6) for b in bls})[:5],
            "bl_sd": float(np.std(bls)) if bls else 0.0, "weight_norm": float(np.linalg.norm(w)),
            "min_foot_height_u": min(min_h) if min_h else None,
            "amp": cal.amp, "stride_u": cal.stride_m / cfg.model.unit_length,
            "calibration_notes": list(cal.notes)}


def _evidence(r: LiteralReading, cfg: Config) -> dict[str, Any]:
    if r.keys == ("model.tau_flex",):
        # A few trials suffice: the foot never lands in any of them.
        out = _run(cfg, 3, log_every=1)
        out["ground_tolerance_u"] = cfg.world.ground_tolerance
        out["shows"] = (f"the foot's lowest point after the first two cycles is "
                        f"{out['min_foot_height_u']:.3f} u, above the ground tolerance "
                        f"{cfg.world.ground_tolerance:g} u: {out['touchdowns_per_trial']:g} "
                        f"touchdowns per trial, outcomes {out['outcomes']}")
        return out
    out = _run(cfg, EVIDENCE_TRIALS)
    if r.keys == ("controller.bl_min", "controller.bl_max"):
        out["shows"] = (f"bl took the values {out['bl_values']} (SD {out['bl_sd']:.2g}) in every "
                        f"cycle of {out['trials']} trials while the weights grew to norm "
                        f"{out['weight_norm']:.3g}: {out['errors']} errors")
    else:
        out["shows"] = (f"the weights' norm after {out['trials']} trials is "
                        f"{out['weight_norm']:.3g}: {out['errors']} errors")
    return out


def measure(base: Config | None = None) -> list[dict[str, Any]]:
    """Each reading's declaration and evidence, from `base` (default: the paper preset)."""
    base = base if base is not None else paper_preset()
    out = []
    for r in READINGS:
        cfg = literal_config(base, r)
        out.append({"name": r.name, "keys": list(r.keys), "literal": list(r.literal),
                    "reading": list(r.reading), "read_as": r.read_as, "why": r.why,
                    "evidence": _evidence(r, cfg)})
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(measure(), indent=2))

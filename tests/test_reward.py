"""The reward's optimum is the paper's goal: over several seeds and scales, no degenerate
policy (constant Lift anywhere in [0, 20], zero, hovering at the hip limit, uniform random)
returns as much as the trained controller, and the untrained CPG returns less.

The trained weights are made once per session by the batch runner (100 learning trials per
scale, seed 0), so the check follows the code rather than shipped numbers. Episodes time out
after 10 cycles to keep it fast; the controller clears in about 6.4.
"""

from __future__ import annotations

import statistics

import pytest

from elegant_mj.env.baselines import ordering_table

SCALES = (1.2, 1.5)
SEEDS = (0, 1)
EPISODES = 4
TRAINED = "elegant (trained, frozen)"
CPG = "cpg (untrained)"


@pytest.fixture(scope="session")
def table():
    return ordering_table(SCALES, SEEDS, EPISODES, trials=100, timeout_cycles=10)


def test_every_degenerate_policy_is_covered(table):
    names = set(table[SCALES[0]])
    lifts = {float(n.split()[-1]) for n in names if n.startswith("constant lift")}
    assert {0.0, 1.5, 20.0} <= lifts and min(lifts) == 0.0 and max(lifts) == 20.0
    assert "uniform random" in names


@pytest.mark.parametrize("scale", SCALES)
def test_no_degenerate_policy_earns_as_much_as_the_trained_controller(table, scale):
    row = table[scale]
    for i, seed in enumerate(SEEDS):
        best = row[TRAINED][i]
        for name, returns in row.items():
            if name in (TRAINED, CPG):
                continue
            assert returns[i] < best, (scale, seed, name, returns[i], best)


@pytest.mark.parametrize("scale", SCALES)
def test_the_untrained_cpg_earns_less_than_the_trained_controller(table, scale):
    row = table[scale]
    assert statistics.fmean(row[CPG]) < statistics.fmean(row[TRAINED]), row[CPG]
    # A clean trial is worth about 1.3; the trained controller is nearly always clean.
    assert min(row[TRAINED]) > 1.1

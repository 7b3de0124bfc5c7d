"""The claims of Secs. 3.2-3.4 (analysis/claims.py) on hand-made tables with known answers."""

import json

import numpy as np
import pyarrow as pa
import pytest

from terl.analysis import claims as C
from terl.experiments.store import SCHEMA

from conftest import synthetic_table


def test_comparison_is_welch_on_the_means():
    # Welch by hand: t = (2 - 5) / sqrt(1/3 + 1/3) = -3.674, df = 4, two-sided p = 0.0213
    stat = C.comparison([1, 2, 3], [4, 5, 6], "X", "Y")
    assert stat["t"] == pytest.approx(-3.6742, abs=1e-4)
    assert stat["p_value"] == pytest.approx(0.02131, abs=1e-4)
    assert stat["holds"] and stat["values"]["X"]["mean"] == 2.0
    assert stat["values"]["X"]["per_seed"] == [1.0, 2.0, 3.0]
    assert not C.comparison([4, 5, 6], [1, 2, 3], "X", "Y")["holds"]  # the wrong way round
    assert not C.comparison([1, 5, 3], [2, 6, 4], "X", "Y")["holds"]  # lower, not significant


def test_expert_use_needs_a_majority_and_beats_chance():
    assert C.expert_use([True] * 8 + [False] * 2, 0.1, "x")["holds"]
    assert not C.expert_use([True] * 4 + [False] * 6, 0.1, "x")["holds"]  # no majority
    # 6 of 10 at a chance of 0.6 is what chance gives
    assert not C.expert_use([True] * 6 + [False] * 4, 0.6, "x")["holds"]


def _lane_rows(seed, blocks):
    """Rows of one TERL lane: per block (task, [(prior, learning share, copied)] per trial)."""
    rows = []
    for block, (task, trials) in enumerate(blocks):
        for trial, (prior, share, copied) in enumerate(trials):
            E = len(prior)
            rows.append(
                {
                    "experiment": "x",
                    "preset": "reproduce",
                    "model": "TERL",
                    "seed": seed,
                    "phase": "learn",
                    "block": block,
                    "task": task,
                    "trial": trial,
                    "steps": 50,
                    "reward": 1.0,
                    "outcome": "target",
                    "actor_prior": prior,
                    "critic_prior": prior,
                    "actor_frozen": [False] * E,
                    "critic_frozen": [False] * E,
                    "actor_learning": share,
                    "critic_learning": share,
                    "copied": copied,
                }
            )
    return rows


def one_hot(e, E=5, value=0.96):
    g = [(1 - value) / (E - 1)] * E
    g[e] = value
    return g


NONE = [-1, -1, -1, -1]
SHARES = [0.0, 0.834, 0.139, 0.023, 0.004]  # expert 0 acts, 1-4 learn as background copies


def test_fig5_patterns_same_copy_new():
    first = ("A", [(one_hot(0), [0.834, 0.139, 0.023, 0.004, 0.0], NONE)])
    rows = (
        _lane_rows(0, [first, ("B", [(one_hot(0), SHARES, NONE)])])  # same expert
        + _lane_rows(1, [first, ("B", [(one_hot(2), SHARES, NONE)])])  # a background copy
        + _lane_rows(
            2,
            [
                first,
                (
                    "B",
                    [
                        (one_hot(4), SHARES, [0, 4, -1, -1]),  # a recruited copy
                        (one_hot(4), SHARES, NONE),
                    ],
                ),
            ],
        )
        + _lane_rows(3, [first, ("B", [(one_hot(4), SHARES, NONE)])])
    )  # a new expert
    table = pa.Table.from_pylist(rows, schema=SCHEMA)
    kinds = [C._reuses(r) for r in C.fig5_patterns(table)]
    assert kinds == ["same", "copy", "copy", "new"]


def six_task_table(terl_shift):
    blocks = {}
    rng = np.random.default_rng(0)
    for block, task in enumerate("ABCDEF"):
        for model, level in (("SIM", 120), ("EXP", 75), ("TERL", 75 + terl_shift), ("TERLs", 40)):
            blocks[(model, "learn", block, task)] = level + rng.normal(0, 3, (6, 60))
    return synthetic_table("six-tasks", blocks)


@pytest.mark.parametrize("shift, holds", [(-20, True), (20, False)])
def test_six_task_claims_follow_the_data(shift, holds):
    found = {c["claim"]: c for c in C.six_task_claims(six_task_table(shift))}
    assert found["six_tasks_TERL<EXP"]["holds"] == holds
    assert found["six_tasks_TERL<SIM"]["holds"]
    assert found["six_tasks_TERLs<TERL"]["holds"]
    transfer = found["six_tasks_transfer_A->C"]
    assert transfer["holds"] == holds and transfer["measure"].startswith("task C")
    assert json.dumps(list(found.values()))  # every claim is JSON


def test_variance_claim_is_the_rank_correlation_of_means_and_spreads():
    blocks = {}
    rng = np.random.default_rng(1)
    for model, level, spread in (
        ("SIM", 300, 40),
        ("EXP", 100, 10),
        ("TERL", 90, 8),
        ("TERLs", 60, 2),
    ):
        noise = rng.normal(0, 1, (8, 1))
        blocks[(model, "learn", 0, "A")] = (
            level + spread * (noise - noise.mean()) / noise.std() + np.zeros((8, 20))
        )
    claim = C.variance_claim(synthetic_table("interleaved", blocks), "interleaved")
    assert claim["rho"] == pytest.approx(1.0) and claim["holds"]


def test_no_forgetting_claim_catches_a_forgetting_terl():
    before = np.full((6, 10), 40.0) + np.arange(6)[:, None]
    tables = {
        "similar": synthetic_table(
            "similar",
            {
                ("TERL", "learn", 0, "C"): before,
                ("TERL", "before", 0, "C"): before,
                ("TERL", "learn", 1, "D"): before,
                ("TERL", "after", 1, "C"): before + 200 + np.arange(6)[:, None] ** 2,
            },
        )
    }
    claim = C.no_forgetting_claim(tables)
    assert not claim["holds"] and claim["checks"][0]["forgets"]
    tables["similar"] = synthetic_table(
        "similar",
        {
            ("TERL", "learn", 0, "C"): before,
            ("TERL", "before", 0, "C"): before,
            ("TERL", "learn", 1, "D"): before,
            ("TERL", "after", 1, "C"): before,
        },
    )
    assert C.no_forgetting_claim(tables)["holds"]

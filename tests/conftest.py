import numpy as np
import pytest

from terl import make_config


@pytest.fixture
def tiny_config():
    """Two tasks, a few short trials: seconds per lane."""
    return make_config("similar", seeds=[0, 1], models=["SIM", "TERL"],
                       overrides=["experiment.trials_per_task=[6, 6]",
                                  "experiment.forgetting_trials=2", "arm.timeout=200"])


def tables_equal(a, b) -> bool:
    return a.schema == b.schema and a.equals(b)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def synthetic_table(experiment: str, blocks: dict):
    """A results table from hand-made curves: {(model, phase, block, task): (seeds, trials)}."""
    import pyarrow as pa

    from terl.experiments.store import SCHEMA

    rows = []
    for (model, phase, block, task), steps in blocks.items():
        for seed, curve in enumerate(np.asarray(steps)):
            for trial, n in enumerate(curve):
                rows.append({"experiment": experiment, "preset": "reproduce", "model": model,
                             "seed": seed, "phase": phase, "block": block, "task": task,
                             "trial": trial, "steps": int(n), "reward": float(n < 600),
                             "outcome": "target" if n < 600 else "timeout",
                             "actor_prior": [1.0], "critic_prior": [1.0],
                             "actor_frozen": [False], "critic_frozen": [False],
                             "actor_learning": [1.0], "critic_learning": [1.0],
                             "copied": [-1, -1, -1, -1]})
    return pa.Table.from_pylist(rows, schema=SCHEMA)


def paper_layout(agent, name: str):
    """An AgentState field in the paper's indexing: the feature-major expert weights as
    W^A (expert, joint, feature) and W^C (expert, feature); other fields as stored."""
    from terl.agents.terl import expert_weights

    W_A, W_C = expert_weights(agent)
    return {"W_A": W_A, "W_C": W_C}.get(name, getattr(agent, name))


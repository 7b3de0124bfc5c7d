"""`terl inspect`: one lane's gating history from its stored file (analysis/history.py)."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terl.analysis.history import load_history, lock_in
from terl.experiments.store import SCHEMA, lane_path

from conftest import cli


def lane_rows(blocks, E=4, frozen_expert=None):
    """A TERL seed-1 lane: per block (task, per-trial (steps, main expert, prior))."""
    rows = []
    for block, (task, trials) in enumerate(blocks):
        for trial, (steps, main, value) in enumerate(trials):
            prior = [(1 - value) / (E - 1)] * E
            prior[main] = value
            frozen = [e == frozen_expert and task == "B" for e in range(E)]
            rows.append(
                {
                    "experiment": "x",
                    "preset": "reproduce",
                    "model": "TERL",
                    "seed": 1,
                    "phase": "learn",
                    "block": block,
                    "task": task,
                    "trial": trial,
                    "steps": steps,
                    "reward": float(steps < 600),
                    "outcome": "target" if steps < 600 else "timeout",
                    "actor_prior": prior,
                    "critic_prior": prior,
                    "actor_frozen": frozen,
                    "critic_frozen": [False] * E,
                    "actor_learning": [0.0, 0.834, 0.139, 0.027],
                    "critic_learning": [0.0, 0.834, 0.139, 0.027],
                    "copied": [-1, -1, -1, -1],
                }
            )
    return rows


@pytest.fixture
def locked_run(tmp_path):
    """A learns on expert 0 (prior 0.99); B settles on expert 0 too and times out: locked in."""
    rows = lane_rows([("A", [(40, 0, 0.99)] * 60), ("B", [(600, 0, 0.995)] * 60)], frozen_expert=0)
    path = lane_path(tmp_path, "TERL", 1)
    path.parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows, schema=SCHEMA), path)
    return tmp_path


def test_history_names_the_task_that_froze_the_expert(locked_run):
    history = load_history(locked_run, "TERL", 1, "B", freeze_threshold=0.9)
    assert history.frozen_for[0] == {0: ["A"]}
    assert history.actor_frozen[:, 0].all() and len(history.steps) == 60
    assert "frozen for task A" in lock_in(history)
    learned = load_history(locked_run, "TERL", 1, "A", freeze_threshold=0.9)
    assert learned.frozen_for[0] == {} and lock_in(learned) is None


def test_an_older_lane_file_without_the_diagnostic_columns_still_loads(locked_run):
    path = lane_path(locked_run, "TERL", 1)
    table = pq.read_table(path)
    pq.write_table(
        table.drop(
            ["actor_frozen", "critic_frozen", "actor_learning", "critic_learning", "copied"]
        ),
        path,
    )
    history = load_history(locked_run, "TERL", 1, "B", freeze_threshold=0.9)
    assert history.actor_learning is None and history.frozen_for[-1] == {0: ["A"]}


@pytest.mark.slow
def test_inspect_command_prints_plots_and_refuses_bad_input(locked_run, tmp_path):
    figure = tmp_path / "fig.png"
    result = cli("inspect", str(locked_run), "--seed", "1", "--task", "B", "--plot", str(figure))
    assert result.returncode == 0, result.stderr
    assert "locked in" in result.stdout and "e0(A)" in result.stdout
    assert figure.stat().st_size > 10_000
    bad = cli("inspect", str(locked_run), "--seed", "1", "--task", "Q", "--no-plot")
    assert bad.returncode == 2 and "task 'Q' has no learning trials" in bad.stderr
    missing = cli("inspect", str(locked_run), "--seed", "7", "--task", "B", "--no-plot")
    assert missing.returncode == 2 and "no lane TERL seed 7" in missing.stderr


def test_inspect_on_a_real_run(tiny_run):
    """A run made by the runner has every column inspect reads."""
    history = load_history(tiny_run, "TERL", 0, "D")
    assert history.actor_learning.shape == history.actor_prior.shape
    np.testing.assert_allclose(history.actor_prior.sum(axis=1), 1.0)
    assert ((history.actor_learning > 0).sum(axis=1) <= 4).all()  # eq. 17's four ranks


@pytest.fixture
def tiny_run(tiny_config, tmp_path):
    from terl import run_experiment

    run_experiment(tiny_config, tmp_path / "run", workers=1, progress=False)
    return tmp_path / "run"

"""`terl.train`: a whole schedule of trials of a :class:`terl.TERL` agent on a Gymnasium env.

::

    table = terl.train(agent, env, tasks=["C", "D"], trials=[400, 400], callback=my_callback)

Each block learns ``trials[i]`` trials of ``tasks[i]`` (the environment's task, passed as
``env.reset(options={"task": ...})``); the agent's task index of each task is its
position among the distinct tasks in order of first appearance (``task_index`` overrides
it).  Returns one row per trial in the results schema of the experiment lanes
(:data:`terl.experiments.store.SCHEMA`), so every analysis of this package applies.

Callbacks (Stable-Baselines3 style): a :class:`Callback` (``on_trial_end(record)``,
``on_task_end(task, records)``) or a plain function called at each trial end; any hook
returning ``False`` stops training after that trial.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
import pyarrow as pa

from .engine.gym_loop import run_episode
from .engine.records import OUTCOMES, record_trial, trial_records
from .experiments.store import PER_EXPERT, SCHEMA


class Callback:
    """Hooks called during :func:`train`; return ``False`` from one to stop."""

    def on_trial_end(self, record: dict) -> bool | None:
        """After each trial, with its record (one row of the returned table)."""
        return True

    def on_task_end(self, task, records: list[dict]) -> bool | None:
        """After each block, with the block's records."""
        return True


class _FunctionCallback(Callback):
    def __init__(self, function: Callable):
        self.function = function

    def on_trial_end(self, record):
        return self.function(record)


def _callbacks(callback) -> list[Callback]:
    if callback is None:
        return []
    if isinstance(callback, Callback):
        return [callback]
    if callable(callback):
        return [_FunctionCallback(callback)]
    if isinstance(callback, Iterable):
        return [c for item in callback for c in _callbacks(item)]
    raise TypeError(
        f"callback {callback!r} is not allowed: give a terl.Callback, a function "
        f"of the trial record, or a list of them"
    )


def agent_record(agent, task_index: int) -> dict:
    """The agent's part of a trial's row (priors, frozen masks, learning shares, copies), by
    the lanes' own :func:`terl.engine.records.record_trial`."""
    out = trial_records(1, agent.state.b_A.shape[0])
    record_trial(agent.state, agent.hp, task_index, agent.buf, out, 0, 0, 0.0, 0)
    return {key: getattr(out, key)[0].tolist() for key in (*PER_EXPERT, "copied")}


def run_trial(agent, env, task, task_index: int, reset_options: dict | None = None) -> dict:
    """One trial: reset the env on ``task``, run the agent until the trial ends
    (:func:`terl.engine.gym_loop.run_episode`, the loop of the ``gym`` plant's lanes).

    Returns steps, the sum of rewards and the outcome, in the lanes' vocabulary
    (:data:`terl.engine.records.OUTCOMES`): ``info["outcome"]`` of the last step where the
    env gives one of them, else ``timeout`` for a truncation and ``other``."""
    steps, total, outcome = run_episode(
        env,
        {"options": {**(reset_options or {}), "task": task}},
        lambda obs: agent.start(obs, task=task_index),
        agent.step,
    )
    return {"steps": steps, "reward": total, "outcome": OUTCOMES[outcome]}


def train(
    agent,
    env,
    tasks,
    trials,
    callback=None,
    progress: bool = True,
    task_index: dict | None = None,
    experiment: str | None = None,
) -> pa.Table:
    """Run the schedule ``tasks`` x ``trials`` (learning if ``agent.learning``, else frozen
    test trials) and return its per-trial table (:data:`terl.experiments.store.SCHEMA`)."""
    tasks = list(tasks)
    trials = [int(trials)] * len(tasks) if np.isscalar(trials) else [int(n) for n in trials]
    if len(trials) != len(tasks) or any(n < 1 for n in trials):
        raise ValueError(
            f"trials = {trials} is not allowed: one whole number >= 1 per task ({len(tasks)} tasks)"
        )
    distinct = list(dict.fromkeys(tasks))
    index = dict(task_index) if task_index is not None else {t: k for k, t in enumerate(distinct)}
    for t in distinct:
        if t not in index or not 0 <= index[t] < agent.n_tasks:
            raise ValueError(
                f"task {t!r} has no agent task index in 0 .. {agent.n_tasks - 1} "
                f"(task_index = {index})"
            )
    hooks = _callbacks(callback)
    name = experiment or (env.spec.id if getattr(env, "spec", None) else type(env).__name__)
    phase = "learn" if agent.learning else "test"
    rows: list[dict] = []
    bar, job = _progress(progress, sum(trials))
    try:
        for block, (task, n) in enumerate(zip(tasks, trials)):
            block_rows = []
            for trial in range(n):
                result = run_trial(agent, env, task, index[task])
                record = {
                    "experiment": name,
                    "preset": agent.preset,
                    "model": agent.model,
                    "seed": agent.seed,
                    "phase": phase,
                    "block": block,
                    "task": str(task),
                    "trial": trial,
                    **result,
                    **agent_record(agent, index[task]),
                }
                rows.append(record)
                block_rows.append(record)
                if bar is not None:
                    bar.advance(job)
                if any(h.on_trial_end(record) is False for h in hooks):
                    return pa.Table.from_pylist(rows, schema=SCHEMA)
            if any(h.on_task_end(task, block_rows) is False for h in hooks):
                break
    finally:
        if bar is not None:
            bar.stop()
    return pa.Table.from_pylist(rows, schema=SCHEMA)


def _progress(enabled: bool, total: int):
    if not enabled:
        return None, None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    bar = Progress("train", BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    job = bar.add_task("train", total=total)
    bar.start()
    return bar, job

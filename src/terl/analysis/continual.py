"""Continual World's metrics (Wołczyk et al. 2021) on the success of each trial, for runs whose
trials succeed or fail (the ``metaworld`` protocols; any run whose successes are the
``target`` outcome).

Per lane (model, seed) and task i, with success 1 for a trial that ends on its target:

* ``final`` p_i(end): the success of the frozen test of task i after the last block
  (interleaved: the one frozen test after the block);
* ``performance``: the mean over tasks of p_i(end);
* ``forgetting`` F_i = p_i(end of task i) - p_i(end of the sequence), from the frozen tests
  after task i's own block and after the last block; the mean over every task but the last
  (sequential runs);
* ``forward transfer`` FT_i = (AUC_i - AUC_i^ref) / (1 - AUC_i^ref), AUC_i the mean success of
  task i's learning trials and AUC^ref the reference model's mean over its seeds (EXP, a learner
  from scratch on every task, for TERL, TERLs and SIM; SAC-ST for SAC-FT; :data:`REFERENCES`);
  the mean over tasks; where a run holds both families' learners from scratch
  (:data:`FROM_SCRATCH`), every model's FT against each of them too (across families);
* ``trials to criterion``: the first learning trial of task i at which the success of the last
  :data:`CRITERION_WINDOW` trials of that task reaches :data:`CRITERION`, and the environment
  steps of task i's learning trials up to it.

Every mean over seeds comes with a 90% BCa bootstrap interval (Continual World's level;
:func:`terl.analysis.stats.bootstrap_interval`).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from .metrics import forward_transfer
from .stats import bootstrap_interval

#: Continual World's interval level
LEVEL = 0.90
#: the success rate a task is learned at, over the last CRITERION_WINDOW trials of that task
CRITERION, CRITERION_WINDOW = 0.9, 25
#: model -> the learner from scratch its forward transfer is measured against
REFERENCES = {"TERL": "EXP", "TERLs": "EXP", "SIM": "EXP", "SAC-FT": "SAC-ST"}
#: each family's learner from scratch: TERL's (EXP, one network per task) and SAC's (SAC-ST)
FROM_SCRATCH = ("EXP", "SAC-ST")
#: the order models are shown in
ORDER = ("TERL", "TERLs", "EXP", "SIM", "SAC-FT", "SAC-ST")


def _lanes(table: pa.Table) -> dict:
    """{(model, seed): {column: array}} with ``success`` = outcome == 'target'."""
    cols = {
        name: table.column(name).to_numpy(zero_copy_only=False)
        for name in ("model", "seed", "phase", "block", "task", "trial", "steps", "outcome")
    }
    lanes = {}
    keys = np.array([f"{m}\0{s}" for m, s in zip(cols["model"], cols["seed"])])
    for key in dict.fromkeys(keys):
        rows = keys == key
        lane = {name: values[rows] for name, values in cols.items()}
        order = np.lexsort((lane["trial"], lane["block"]))
        lane = {name: values[order] for name, values in lane.items()}
        lane["success"] = (lane["outcome"] == "target").astype(float)
        model, seed = key.split("\0")
        lanes[(model, int(seed))] = lane
    return lanes


def trials_to_criterion(success, steps) -> tuple[float, float]:
    """(trials, environment steps) until the success of the last :data:`CRITERION_WINDOW`
    trials first reaches :data:`CRITERION`; (nan, nan) if it never does."""
    success, steps = np.asarray(success, float), np.asarray(steps, float)
    if len(success) < CRITERION_WINDOW:
        return float("nan"), float("nan")
    window = np.convolve(success, np.ones(CRITERION_WINDOW), "valid") / CRITERION_WINDOW
    hit = np.flatnonzero(window >= CRITERION - 1e-12)
    if not hit.size:
        return float("nan"), float("nan")
    n = int(hit[0]) + CRITERION_WINDOW
    return float(n), float(steps[:n].sum())


def lane_task_values(lane: dict, tasks) -> dict:
    """{task: {auc, final, own_end, trials, env_steps}} of one lane (nan where undefined)."""
    phase, block, task, success = lane["phase"], lane["block"], lane["task"], lane["success"]
    learn = phase == "learn"
    frozen = ~learn
    last_block = int(block.max())
    out = {}
    for name in tasks:
        mine = learn & (task == name)
        blocks = np.unique(block[mine])
        # a task's own block: the last block in which it was learned
        own = int(blocks.max()) if blocks.size else -1
        in_own = mine & (block == own)
        trials, env_steps = trials_to_criterion(success[in_own], lane["steps"][in_own])
        end = frozen & (task == name) & (block == last_block)
        after_own = frozen & (task == name) & (block == own)
        out[name] = {
            "auc": float(success[in_own].mean()) if in_own.any() else float("nan"),
            "final": float(success[end].mean()) if end.any() else float("nan"),
            "own_end": float(success[after_own].mean()) if after_own.any() else float("nan"),
            "own_block": own,
            "trials": trials,
            "env_steps": env_steps,
        }
    return out


def _interval(values) -> tuple[float, float, float]:
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return bootstrap_interval(values, level=LEVEL)


def _ordered(models) -> list[str]:
    return sorted(set(models), key=lambda m: (ORDER.index(m) if m in ORDER else len(ORDER), m))


def _task_order(table: pa.Table, tasks=None) -> list[str]:
    """``tasks`` (the config's order), else the table's tasks in order of first appearance."""
    return list(tasks or dict.fromkeys(table.column("task").to_pylist()))


def continual_values(table: pa.Table, tasks=None) -> tuple[list[str], list[str], dict]:
    """(models, tasks, {(model, seed): lane_task_values}) of a run's table; ``tasks`` as in
    :func:`_task_order`."""
    tasks = _task_order(table, tasks)
    lanes = _lanes(table)
    values = {key: lane_task_values(lane, tasks) for key, lane in lanes.items()}
    return _ordered(m for m, _ in lanes), tasks, values


def _per_seed(values: dict, model: str, task: str, key: str) -> np.ndarray:
    seeds = sorted(s for m, s in values if m == model)
    return np.array([values[(model, s)][task][key] for s in seeds], float)


def transfer_per_seed(values: dict, model: str, reference: str, tasks) -> np.ndarray:
    """(seeds, tasks) of FT_i against ``reference``'s mean AUC_i over its seeds."""
    columns = []
    for task in tasks:
        ref = np.nanmean(_per_seed(values, reference, task, "auc"))
        columns.append(forward_transfer(_per_seed(values, model, task, "auc"), ref))
    return np.array(columns).T


def across_families(models) -> list[str]:
    """The learners from scratch every model is compared with: both of :data:`FROM_SCRATCH`
    where the run holds both (TERL's family and SAC's), else none."""
    return list(FROM_SCRATCH) if set(FROM_SCRATCH) <= set(models) else []


def continual_rows(table: pa.Table, sequential: bool = True, tasks=None) -> list[dict]:
    """One row per model: performance, forgetting (sequential), forward transfer against its
    reference and (``ft_vs``) against each learner from scratch of :func:`across_families`,
    trials and steps to criterion, each mean with its 90% interval."""
    models, tasks, values = continual_values(table, tasks)
    across = across_families(models)
    rows = []
    for model in models:
        final = np.array([_per_seed(values, model, t, "final") for t in tasks]).T
        row = {"model": model, "seeds": final.shape[0], "tasks": len(tasks)}
        row["performance"] = _interval(final.mean(axis=1))
        if sequential and len(tasks) > 1:
            forgot = np.array(
                [
                    _per_seed(values, model, t, "own_end") - _per_seed(values, model, t, "final")
                    for t in tasks[:-1]
                ]
            ).T
            row["forgetting"] = _interval(forgot.mean(axis=1))
        reference = REFERENCES.get(model)
        if reference in models:
            row["ft"] = _interval(transfer_per_seed(values, model, reference, tasks).mean(1))
            row["ft_reference"] = reference
        row["ft_vs"] = {
            other: _interval(transfer_per_seed(values, model, other, tasks).mean(1))
            for other in across
            if other != model
        }
        trials = np.array([_per_seed(values, model, t, "trials") for t in tasks]).T
        steps = np.array([_per_seed(values, model, t, "env_steps") for t in tasks]).T
        row["reached"] = int(np.isfinite(trials).sum())
        row["blocks"] = int(trials.size)
        row["trials_to_criterion"] = float(np.nanmedian(trials)) if row["reached"] else np.nan
        row["steps_to_criterion"] = float(np.nanmedian(steps)) if row["reached"] else np.nan
        rows.append(row)
    return rows


def task_rows(table: pa.Table, tasks=None) -> list[dict]:
    """One row per (model, task): the seed means of AUC, p_i(end of i), p_i(end), FT against
    the reference, and median trials to criterion with how many seeds reached it."""
    models, tasks, values = continual_values(table, tasks)
    rows = []
    for model in models:
        reference = REFERENCES.get(model)
        has_reference = reference and any(m == reference for m, _ in values)
        ft = transfer_per_seed(values, model, reference, tasks) if has_reference else None
        for i, task in enumerate(tasks):
            trials = _per_seed(values, model, task, "trials")
            rows.append(
                {
                    "model": model,
                    "task": task,
                    "auc": float(np.nanmean(_per_seed(values, model, task, "auc"))),
                    "own_end": float(np.nanmean(_per_seed(values, model, task, "own_end"))),
                    "final": float(np.nanmean(_per_seed(values, model, task, "final"))),
                    "ft": _interval(ft[:, i]) if ft is not None else None,
                    "reached": f"{int(np.isfinite(trials).sum())}/{len(trials)}",
                    "trials_to_criterion": float(np.nanmedian(trials))
                    if np.isfinite(trials).any()
                    else float("nan"),
                }
            )
    return rows


def seconds_per_step(lane_seconds: dict, table: pa.Table) -> dict:
    """{model: median over its lanes of wall seconds / environment steps} (learning and frozen
    trials, resets included; a lane that compiled the kernel first counts its compile too,
    the median keeps it out)."""
    steps = {}
    for model, seed, n in zip(
        table.column("model").to_pylist(),
        table.column("seed").to_pylist(),
        table.column("steps").to_pylist(),
    ):
        steps[(model, seed)] = steps.get((model, seed), 0) + n
    per_model: dict[str, list[float]] = {}
    for (model, seed), n in steps.items():
        seconds = lane_seconds.get(f"{model}__seed{seed}")
        if seconds is not None and n:
            per_model.setdefault(model, []).append(seconds / n)
    return {m: float(np.median(v)) for m, v in per_model.items()}


def success_curves(table: pa.Table, tasks=None) -> dict:
    """{(model, task): array (seeds, trials) of the success of task's learning trials in its
    own block, in order} (interleaved: that task's trials of the one block)."""
    tasks = _task_order(table, tasks)
    out = {}
    for (model, _seed), lane in sorted(_lanes(table).items(), key=lambda kv: kv[0][1]):
        for task in tasks:
            mine = (lane["phase"] == "learn") & (lane["task"] == task)
            if not mine.any():
                continue
            own = lane["block"][mine].max()
            out.setdefault((model, task), []).append(lane["success"][mine & (lane["block"] == own)])
    return {
        key: np.array([r[: min(len(x) for x in rows)] for r in rows]) for key, rows in out.items()
    }

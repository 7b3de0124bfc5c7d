"""Summary statistics of a run: first-50 / last-50 reaching times and forgetting.

Every statistic is computed per seed first, then averaged over seeds with a
95% confidence interval (Student t over seeds, :func:`terl.analysis.stats.t_interval`).
"""

from __future__ import annotations

import itertools

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..config import LANE_MODELS
from .stats import t_interval

WINDOW = 50  #: trials averaged for "first" and "last" (docs/spec.md §5)


def model_order(models) -> list[str]:
    present = set(models)
    return [m for m in LANE_MODELS if m in present]


def _codes(column) -> tuple[np.ndarray, list]:
    """Each row's index into the column's sorted distinct values, and those values."""
    values = sorted(pc.unique(column).to_pylist())
    return pc.index_in(column, value_set=pa.array(values, column.type)).to_numpy(), values


def _starts(*keys) -> np.ndarray:
    """Where a run of equal rows of the sorted ``keys`` begins (and the end, len)."""
    change = np.zeros(len(keys[0]), bool)
    change[0:1] = True
    for k in keys:
        change[1:] |= k[1:] != k[:-1]
    return np.append(np.flatnonzero(change), len(keys[0]))


def curves(table: pa.Table, phase: str = "learn", value: str = "steps") -> dict:
    """{(model, block, task): array (seeds, trials) of ``value``}, seeds in ascending order;
    keys in the order of LANE_MODELS, then block, then task."""
    t = table.filter(pc.equal(table.column("phase"), phase))
    if len(t) == 0:
        return {}
    model, models = _codes(t.column("model"))
    task, tasks = _codes(t.column("task"))
    block, seed, trial = (t.column(n).to_numpy() for n in ("block", "seed", "trial"))
    order = np.lexsort((trial, seed, task, block, model))
    model, block, task, seed = model[order], block[order], task[order], seed[order]
    values = t.column(value).to_numpy(zero_copy_only=False)[order]
    groups = {}
    starts = _starts(model, block, task)
    for lo, hi in itertools.pairwise(starts):
        if models[model[lo]] not in LANE_MODELS:
            continue
        cut = _starts(seed[lo:hi]) + lo
        rows = [values[a:b] for a, b in itertools.pairwise(cut)]
        n = min(len(r) for r in rows)
        groups[(models[model[lo]], int(block[lo]), str(tasks[task[lo]]))] = np.stack(
            [r[:n] for r in rows]
        )
    return {
        k: groups[k] for k in sorted(groups, key=lambda k: (LANE_MODELS.index(k[0]), k[1], k[2]))
    }


def summary_table(table: pa.Table) -> pa.Table:
    """Per model and learning block: first-50 and last-50 mean reaching time (steps)."""
    rows = []
    experiment = str(table.column("experiment")[0]) if len(table) else ""
    for (model, block, task), steps in curves(table).items():
        first, first_ci = t_interval(steps[:, :WINDOW].mean(axis=1))
        last, last_ci = t_interval(steps[:, -WINDOW:].mean(axis=1))
        rows.append(
            {
                "experiment": experiment,
                "model": model,
                "block": block,
                "task": task,
                "seeds": steps.shape[0],
                "trials": steps.shape[1],
                "first50": first,
                "first50_ci": first_ci,
                "last50": last,
                "last50_ci": last_ci,
            }
        )
    return pa.Table.from_pylist(rows)


def forgetting_table(table: pa.Table) -> pa.Table:
    """Per model and earlier task: frozen-test reaching time right after learning it
    (``before``) and after each later block (``after``), with the paired difference."""
    before = curves(table, "before")
    after = curves(table, "after")
    rows = []
    for (model, block, task), steps_after in after.items():
        own = [k for k in before if k[0] == model and k[2] == task and k[1] < block]
        if not own:
            continue
        steps_before = before[max(own, key=lambda k: k[1])]
        b = steps_before.mean(axis=1)
        a = steps_after.mean(axis=1)
        mb, cb = t_interval(b)
        ma, ca = t_interval(a)
        md, cd = t_interval(a - b)
        rows.append(
            {
                "model": model,
                "task": task,
                "after_block": block,
                "seeds": len(a),
                "before": mb,
                "before_ci": cb,
                "after": ma,
                "after_ci": ca,
                "forgetting": md,
                "forgetting_ci": cd,
            }
        )
    return pa.Table.from_pylist(rows)

"""Transfer metrics per task (docs/spec.md §6): first/last 50, AUC, jumpstart, forward transfer,
forgetting — each with a 95% BCa bootstrap confidence interval over seeds
(:func:`terl.analysis.stats.bootstrap_interval`).

Performance is normalised as p = 1 - steps / timeout (1 = instant reach,
0 = timeout), as Continual World normalises success.  Over a task's learning
block:

* ``auc``: area under the normalised performance curve divided by the number
  of trials (the mean of p), in [0, 1];
* ``forward_transfer``: (AUC - AUC_EXP) / (1 - AUC_EXP) (Continual World), EXP
  being the learner from scratch;
* ``jumpstart``: EXP's first-10 mean reaching time minus the model's (steps;
  positive = the model starts better);
* ``forgetting``: p_before - p_after of the frozen test of an earlier task
  (positive = forgotten).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from .stats import bootstrap_interval
from .summary import curves

JUMPSTART_TRIALS = 10
WINDOW = 50


def normalised_performance(steps, timeout: int) -> np.ndarray:
    """p = 1 - steps / timeout."""
    return 1.0 - np.asarray(steps, dtype=float) / timeout


def auc(performance) -> np.ndarray:
    """Area under a normalised performance curve per trial, over the last axis, in [0, 1]."""
    return np.asarray(performance, dtype=float).mean(axis=-1)


def forward_transfer(auc_model, auc_baseline):
    """Continual World's forward transfer: (AUC - AUC_b) / (1 - AUC_b)."""
    auc_model, auc_baseline = np.asarray(auc_model, float), np.asarray(auc_baseline, float)
    return (auc_model - auc_baseline) / (1.0 - auc_baseline)


def _with_ci(row: dict, name: str, values) -> None:
    mean, low, high = bootstrap_interval(values)
    row[name], row[f"{name}_low"], row[f"{name}_high"] = mean, low, high


def task_metrics(table: pa.Table, timeout: int) -> list[dict]:
    """One row per (model, block, task) of the learning phase, with every metric and CI.

    Jumpstart and forward transfer are paired by seed with EXP's lane for the
    same block (all models of a seed share start postures, D15).
    """
    learn = curves(table)
    before, after = curves(table, "before"), curves(table, "after")
    rows = []
    for (model, block, task), steps in learn.items():
        row = {
            "model": model,
            "block": block,
            "task": task,
            "seeds": steps.shape[0],
            "trials": steps.shape[1],
        }
        _with_ci(row, "first50", steps[:, :WINDOW].mean(axis=1))
        _with_ci(row, "last50", steps[:, -WINDOW:].mean(axis=1))
        perf_auc = auc(normalised_performance(steps, timeout))
        _with_ci(row, "auc", perf_auc)
        baseline = learn.get(("EXP", block, task))
        if baseline is not None and baseline.shape == steps.shape:
            _with_ci(
                row,
                "jumpstart",
                baseline[:, :JUMPSTART_TRIALS].mean(axis=1)
                - steps[:, :JUMPSTART_TRIALS].mean(axis=1),
            )
            _with_ci(
                row,
                "forward_transfer",
                forward_transfer(perf_auc, auc(normalised_performance(baseline, timeout))),
            )
        own = before.get((model, block, task))
        later = [k for k in after if k[0] == model and k[2] == task and k[1] > block]
        if own is not None and later:
            last = max(later, key=lambda k: k[1])  # the end of the sequence
            row["forgetting_after_block"] = last[1]
            _with_ci(
                row,
                "forgetting",
                normalised_performance(own, timeout).mean(axis=1)
                - normalised_performance(after[last], timeout).mean(axis=1),
            )
        rows.append(row)
    return rows

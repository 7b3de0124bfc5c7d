"""Summary statistics of a run: first-50 / last-50 reaching times and forgetting.

Every statistic is computed per seed first, then averaged over seeds with a
95% confidence interval (Student t over seeds, :func:`terl.analysis.stats.t_interval`).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..config import MODELS
from .stats import t_interval

WINDOW = 50  #: trials averaged for "first" and "last" (SPEC §5)


def _columns(table: pa.Table, value: str) -> dict:
    return {name: table.column(name).to_numpy(zero_copy_only=False)
            for name in ("experiment", "model", "seed", "phase", "block", "task", "trial", value)}


def model_order(models) -> list[str]:
    present = set(models)
    return [m for m in MODELS if m in present]


def curves(table: pa.Table, phase: str = "learn", value: str = "steps") -> dict:
    """{(model, block, task): array (seeds, trials) of ``value``}, seeds in ascending order."""
    c = _columns(table, value)
    out = {}
    mask_phase = c["phase"] == phase
    for model in model_order(np.unique(c["model"])):
        m = mask_phase & (c["model"] == model)
        for block in np.unique(c["block"][m]):
            mb = m & (c["block"] == block)
            for task in np.unique(c["task"][mb]):
                mt = mb & (c["task"] == task)
                rows = [c[value][mt & (c["seed"] == s)][np.argsort(c["trial"][mt & (c["seed"] == s)])]
                        for s in np.unique(c["seed"][mt])]
                n = min(len(r) for r in rows)
                out[(model, int(block), str(task))] = np.stack([r[:n] for r in rows])
    return out


def summary_table(table: pa.Table) -> pa.Table:
    """Per model and learning block: first-50 and last-50 mean reaching time (steps)."""
    rows = []
    experiment = str(table.column("experiment")[0]) if len(table) else ""
    for (model, block, task), steps in curves(table).items():
        first, first_ci = t_interval(steps[:, :WINDOW].mean(axis=1))
        last, last_ci = t_interval(steps[:, -WINDOW:].mean(axis=1))
        rows.append({"experiment": experiment, "model": model, "block": block, "task": task,
                     "seeds": steps.shape[0], "trials": steps.shape[1],
                     "first50": first, "first50_ci": first_ci,
                     "last50": last, "last50_ci": last_ci})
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
        rows.append({"model": model, "task": task, "after_block": block,
                     "seeds": len(a), "before": mb, "before_ci": cb,
                     "after": ma, "after_ci": ca, "forgetting": md, "forgetting_ci": cd})
    return pa.Table.from_pylist(rows)

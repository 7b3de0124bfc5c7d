"""Figures in the style of the paper: learning curves (Fig. 3) and forgetting (Fig. 4)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa

from .stats import t_band
from .summary import curves, forgetting_table

COLOURS = {
    "SIM": "tab:orange",
    "EXP": "tab:blue",
    "TERL": "tab:green",
    "TERLs": "tab:purple",
    "SAC-FT": "tab:red",
    "SAC-ST": "tab:brown",
}


def smooth(curve: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average along the last axis (shorter windows at the start)."""
    cumsum = np.cumsum(curve, axis=-1, dtype=float)
    out = cumsum.copy()
    out[..., window:] = cumsum[..., window:] - cumsum[..., :-window]
    counts = np.minimum(np.arange(1, curve.shape[-1] + 1), window)
    return out / counts


def band(ax, x, per_seed, colour, label, alpha=1.0):
    """Mean over seeds (rows) and its 95% t confidence band."""
    mean, half = t_band(per_seed)
    ax.plot(x, mean, color=colour, label=label, lw=1.5, alpha=alpha)
    if half is not None:
        ax.fill_between(x, mean - half, mean + half, color=colour, alpha=0.2, lw=0)


def learning_panels(data: dict) -> list[tuple[int, str]]:
    """The (block, task) panels of learning curves (:func:`curves`), in order."""
    return sorted({(block, task) for _, block, task in data})


def draw_learning_curves(axes, table: pa.Table, window: int = 10, models=None) -> None:
    """Reaching time per trial of each learning (block, task), one panel each, on ``axes``."""
    data = curves(table)
    experiment = str(table.column("experiment")[0])
    for ax, (block, task) in zip(axes, learning_panels(data)):
        for (model, b, t), steps in data.items():
            if (b, t) == (block, task) and (models is None or model in models):
                band(
                    ax,
                    np.arange(1, steps.shape[1] + 1),
                    smooth(steps, window),
                    COLOURS.get(model, "k"),
                    f"{model} (n={steps.shape[0]})",
                )
        ax.set_title(
            f"{experiment}: task {task}" + (f" (block {block + 1})" if block else "")
            if experiment != "interleaved"
            else f"interleaved: task {task}"
        )
        ax.set_xlabel("trial" if experiment != "interleaved" else f"trial of task {task}")
        ax.grid(alpha=0.3)


def draw_forgetting(ax, table: pa.Table) -> None:
    """Frozen-test reaching time of earlier tasks before / after later learning (Fig. 4)."""
    rows = forgetting_table(table).to_pylist()
    if rows:
        x = np.arange(len(rows))
        ax.bar(
            x - 0.2,
            [r["before"] for r in rows],
            0.4,
            yerr=[r["before_ci"] for r in rows],
            color="0.75",
            label="before",
            capsize=3,
        )
        ax.bar(
            x + 0.2,
            [r["after"] for r in rows],
            0.4,
            yerr=[r["after_ci"] for r in rows],
            color=[COLOURS.get(r["model"], "k") for r in rows],
            label="after",
            capsize=3,
        )
        ax.set_xticks(x, [f"{r['model']}\ntask {r['task']}" for r in rows])
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no forgetting test in this run", ha="center", transform=ax.transAxes)
    ax.set_title(f"{table.column('experiment')[0]}: before / after the next task")
    ax.set_ylabel("reaching time [steps], frozen trials")
    ax.grid(alpha=0.3, axis="y")


def save(fig, path: str | Path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_learning_curves(table: pa.Table, path: str | Path, window: int = 10) -> Path:
    """Reaching time per trial of each learning block, mean +/- 95% CI over seeds (Fig. 3)."""
    panels = learning_panels(curves(table))
    fig, axes = plt.subplots(
        1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False, sharey=True
    )
    draw_learning_curves(axes[0], table, window)
    axes[0, 0].set_ylabel(f"reaching time [steps], {window}-trial mean")
    axes[0, -1].legend(fontsize=8)
    return save(fig, path)


def plot_forgetting(table: pa.Table, path: str | Path) -> Path:
    """Fig. 4 style bars for one run."""
    n = max(forgetting_table(table).num_rows, 1)
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * n, 3.4))
    draw_forgetting(ax, table)
    return save(fig, path)


def plot_success_curves(data: dict, path: str | Path, window: int = 25) -> Path:
    """Success rate over the last ``window`` learning trials of each task, one panel per task,
    mean +/- 95% CI over seeds per model (``data``: :func:`terl.analysis.continual.success_curves`)."""
    tasks = list(dict.fromkeys(task for _, task in data))
    fig, axes = plt.subplots(
        1, len(tasks), figsize=(3.2 * len(tasks), 3.2), squeeze=False, sharey=True
    )
    for ax, task in zip(axes[0], tasks):
        for (model, t), success in data.items():
            if t == task:
                x = np.arange(1, success.shape[1] + 1)
                band(ax, x, smooth(success, window), COLOURS.get(model, "k"), model)
        ax.set_title(f"task {task}")
        ax.set_xlabel("learning trial of the task")
        ax.set_ylim(-0.02, 1.02)
    axes[0, 0].set_ylabel(f"success rate, last {window} trials")
    axes[0, -1].legend(fontsize=8)
    return save(fig, path)

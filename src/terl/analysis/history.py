"""`terl inspect`: one lane's gating, freezing and learning over one task's trials.

From a stored lane file alone (nothing is re-run): per trial of the task, the reaching
time, the actor and critic priors (eqs. 3, 9), which experts were frozen (Sec. 2.3.7)
and for which other task, which experts learned (eq. 17's g^L) and the copies of
D37.  A lock-in — the task's main expert frozen for another task while the
task keeps failing — is named in the summary.

Which task froze an expert is read from the records: a task's gating row changes only
in its own learning trials, so the last recorded prior of every other task before a
trial is that task's prior during the trial.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from ..experiments.store import lane_path, verify_lane

#: columns written since the lane files record freezing and learning (older runs lack them)
DIAGNOSTIC_COLUMNS = (
    "actor_frozen",
    "critic_frozen",
    "actor_learning",
    "critic_learning",
    "copied",
)
LOCK_IN_STEPS = 150  #: last-50 mean reaching time above which a task counts as not learned


@dataclass
class TaskHistory:
    """One task's learning trials of one lane, in order."""

    model: str
    seed: int
    task: str
    trial: np.ndarray  #: (n,) trial index within the block
    steps: np.ndarray  #: (n,)
    actor_prior: np.ndarray  #: (n, E)
    critic_prior: np.ndarray  #: (n, E)
    actor_frozen: np.ndarray | None  #: (n, E) bool, or None for an older lane file
    critic_frozen: np.ndarray | None
    actor_learning: np.ndarray | None  #: (n, E)
    critic_learning: np.ndarray | None
    copied: np.ndarray | None  #: (n, 4)
    frozen_for: list  #: per trial: {expert: [tasks whose prior on it exceeds the threshold]}

    @property
    def n_experts(self) -> int:
        return self.actor_prior.shape[1]


def load_history(
    run_dir, model: str, seed: int, task: str, freeze_threshold: float | None = None
) -> TaskHistory:
    """The learning trials of ``task`` in the lane (``model``, ``seed``) of ``run_dir``."""
    path = lane_path(Path(run_dir), model, seed)
    if not path.exists():
        lanes = sorted(p.name.removesuffix(".parquet") for p in path.parent.glob("*.parquet"))
        raise FileNotFoundError(
            f"no lane {model} seed {seed} in {run_dir}: lanes there are "
            f"{', '.join(lanes) or 'none'}"
        )
    verify_lane(path)  # its checksums (docs/faults.md)
    data = pq.read_table(path).to_pydict()
    learn = [i for i, phase in enumerate(data["phase"]) if phase == "learn"]
    tasks = list(dict.fromkeys(data["task"][i] for i in learn))
    if task not in tasks:
        raise ValueError(
            f"task {task!r} has no learning trials in {path}: its tasks are {', '.join(tasks)}"
        )
    rows = [i for i in learn if data["task"][i] == task]
    has = all(k in data for k in DIAGNOSTIC_COLUMNS)

    def column(key, dtype=float):
        return np.array([data[key][i] for i in rows], dtype=dtype) if has else None

    threshold = freeze_threshold if freeze_threshold is not None else _threshold(run_dir)
    return TaskHistory(
        model,
        seed,
        task,
        np.array([data["trial"][i] for i in rows]),
        np.array([data["steps"][i] for i in rows]),
        np.array([data["actor_prior"][i] for i in rows]),
        np.array([data["critic_prior"][i] for i in rows]),
        column("actor_frozen", bool),
        column("critic_frozen", bool),
        column("actor_learning"),
        column("critic_learning"),
        column("copied", np.int64),
        _frozen_for(data, learn, rows, task, threshold),
    )


def _threshold(run_dir) -> float:
    from ..config import AgentConfig, Config

    config = Path(run_dir) / "config.toml"
    return (Config.from_toml(config).agent if config.exists() else AgentConfig()).freeze_threshold


def _frozen_for(data, learn, rows, task, threshold) -> list:
    """Per trial of ``task``: {expert: [other tasks with an actor prior above threshold]}."""
    latest: dict[str, list] = {}
    wanted = set(rows)
    out = []
    for i in learn:
        if i in wanted:
            out.append(
                {
                    int(e): sorted(k for k, g in latest.items() if g[e] > threshold)
                    for e in range(len(data["actor_prior"][i]))
                    if any(g[e] > threshold for g in latest.values())
                }
            )
        elif data["task"][i] != task:
            latest[data["task"][i]] = data["actor_prior"][i]
    return out


def lock_ins(table, model: str = "TERL") -> list[tuple[int, str, float]]:
    """(seed, task, last-50 mean) of every learning block of ``model`` in a results table
    whose last-50 mean reaching time stays above LOCK_IN_STEPS."""
    from .summary import curves

    seeds = sorted(set(table.column("seed").to_pylist()))
    out = []
    for (m, _, task), steps in curves(table).items():
        if m == model:
            last = steps[:, -50:].mean(axis=1)
            out += [(seeds[i], task, float(v)) for i, v in enumerate(last) if v > LOCK_IN_STEPS]
    return out


def top_experts(prior: np.ndarray, n: int = 3) -> list[tuple[int, float]]:
    order = np.argsort(-prior, kind="stable")[:n]
    return [(int(e), float(prior[e])) for e in order]


def learners(share: np.ndarray) -> list[tuple[int, float]]:
    """Experts with g^L > 0, highest first."""
    order = [int(e) for e in np.argsort(-share, kind="stable") if share[e] > 0]
    return [(e, float(share[e])) for e in order]


def lock_in(history: TaskHistory) -> str | None:
    """A sentence naming a lock-in at the end of the task, or None."""
    last = history.steps[-50:].mean()
    if last <= LOCK_IN_STEPS:
        return None
    main = int(np.argmax(history.actor_prior[-1]))
    owners = history.frozen_for[-1].get(main, [])
    if owners:
        return (
            f"locked in: the last 50 trials average {last:.0f} steps while the task's main "
            f"actor expert e{main} (prior {history.actor_prior[-1, main]:.3f}) is frozen "
            f"for task {', '.join(owners)}"
        )
    return f"not learned: the last 50 trials average {last:.0f} steps (main actor expert e{main})"


def summary_rows(history: TaskHistory, every: int) -> list[dict]:
    """One row per ``every`` trials: the last trial's state and the window's reaching time."""
    rows = []
    for start in range(0, len(history.steps), every):
        i = min(start + every, len(history.steps)) - 1
        row = {
            "trials": f"{history.trial[start]}-{history.trial[i]}",
            "steps": float(history.steps[start : i + 1].mean()),
            "actor_top": top_experts(history.actor_prior[i]),
            "critic_top": top_experts(history.critic_prior[i]),
            "frozen_for": history.frozen_for[i],
        }
        if history.actor_learning is not None:
            row["actor_learns"] = learners(history.actor_learning[i])
            row["actor_frozen"] = [int(e) for e in np.flatnonzero(history.actor_frozen[i])]
            copies = history.copied[start : i + 1]
            row["copies"] = [(int(a), int(b)) for a, b in copies[:, :2] if a >= 0]
        rows.append(row)
    return rows


def _pairs(pairs, digits=3) -> str:
    return " ".join(f"e{e}:{g:.{digits}f}" for e, g in pairs) or "—"


def print_history(history: TaskHistory, console, every: int = 25) -> None:
    from rich.table import Table

    table = Table(
        title=f"{history.model} seed {history.seed}, task {history.task}: "
        f"{len(history.steps)} learning trials, {history.n_experts} experts"
    )
    for name in (
        "trials",
        "steps",
        "acting (actor top priors)",
        "critic top priors",
        "learning (actor g^L)",
        "frozen (for task)",
        "copies",
    ):
        table.add_column(name)
    for row in summary_rows(history, every):
        frozen = " ".join(f"e{e}({','.join(ks)})" for e, ks in row["frozen_for"].items()) or "—"
        table.add_row(
            row["trials"],
            f"{row['steps']:.0f}",
            _pairs(row["actor_top"]),
            _pairs(row["critic_top"]),
            _pairs(row.get("actor_learns", []), 2) if "actor_learns" in row else "n/a",
            frozen,
            " ".join(f"e{a}→e{b}" for a, b in row.get("copies", [])) or "—",
        )
    console.print(table)
    if history.actor_learning is None:
        console.print(
            "this lane file predates the freezing/learning records: learning shares "
            "and copies are not available (frozen-for is derived from the priors)"
        )
    console.print(
        lock_in(history)
        or f"learned: the last 50 trials average {history.steps[-50:].mean():.0f} steps"
    )


def plot_history(history: TaskHistory, path: Path, window: int = 10) -> Path:
    """Reaching time, actor and critic priors (experts that ever exceed 0.05), frozen trials
    marked, copies as vertical lines."""
    import matplotlib.pyplot as plt

    from .figures import save, smooth

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    x = np.arange(len(history.steps))
    axes[0].plot(x, history.steps, color="0.75", lw=0.6)
    axes[0].plot(x, smooth(history.steps[None, :].astype(float), window)[0], color="k")
    axes[0].set_ylabel("reaching time [steps]")
    for ax, prior, frozen, name in (
        (axes[1], history.actor_prior, history.actor_frozen, "actor"),
        (axes[2], history.critic_prior, history.critic_frozen, "critic"),
    ):
        for e in np.flatnonzero(prior.max(axis=0) > 0.05):
            colour = plt.cm.tab20(e % 20)
            ax.plot(x, prior[:, e], color=colour, lw=1.2, label=f"e{e}")
            if frozen is not None and frozen[:, e].any():
                f = frozen[:, e]
                ax.scatter(x[f], prior[f, e], color=colour, marker="x", s=12)
        ax.set_ylabel(f"{name} prior g")
        ax.set_ylim(-0.03, 1.03)
        ax.legend(fontsize=7, ncol=6, loc="center right")
    if history.copied is not None:
        for i in np.flatnonzero(history.copied[:, 0] >= 0):
            for ax in axes:
                ax.axvline(i, color="tab:red", lw=0.6, ls="--")
    axes[2].set_xlabel(f"trial of task {history.task} (× frozen that trial; dashed: a copy, D37)")
    axes[0].set_title(f"{history.model} seed {history.seed}, task {history.task}")
    return save(fig, path)

"""The paper's figures, each named after the figure it reproduces (Figs. 3-5, 7-10)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa
from matplotlib.animation import PillowWriter
from matplotlib.patches import Circle

from ..config import Config
from ..engine.records import OUTCOMES, trace_width
from ..envs.planar_arm import desired_posture, hand_position
from ..experiments.lane import Lane
from ..experiments.store import agent_path
from .figures import (
    COLOURS,
    band,
    draw_forgetting,
    draw_learning_curves,
    learning_panels,
    save,
    smooth,
)
from .stats import bootstrap_interval
from .summary import curves, model_order

SEQUENTIAL = ("same", "similar", "different")


def fig3(tables: dict[str, pa.Table], path, window: int = 10) -> Path:
    """Fig. 3: reaching-time curves of the three sequential tests, both tasks each."""
    tests = [t for t in SEQUENTIAL if t in tables]
    fig, axes = plt.subplots(len(tests), 2, figsize=(9, 3.1 * len(tests)), squeeze=False)
    for row, test in zip(axes, tests):
        draw_learning_curves(row, tables[test], window)
        row[0].set_ylabel("reaching time [steps]")
    axes[0, 1].legend(fontsize=7)
    return save(fig, path)


def fig4(tables: dict[str, pa.Table], path) -> Path:
    """Fig. 4: the first task's performance before / after learning the second."""
    tests = [t for t in SEQUENTIAL if t in tables]
    fig, axes = plt.subplots(1, len(tests), figsize=(5 * len(tests), 3.6), squeeze=False)
    for ax, test in zip(axes[0], tests):
        draw_forgetting(ax, tables[test])
    return save(fig, path)


def fig5(tables: dict[str, pa.Table], path, seed: int = 0, model: str = "TERL") -> Path:
    """Fig. 5: the three highest actor priors at the end of each task, one seed.

    Each point is one expert's prior (g^AG) for the task in the last learning
    trial of its block, labelled with the expert's number: the same expert
    serving both tasks shows reuse, distinct experts show separate skills.
    """
    tests = [t for t in SEQUENTIAL if t in tables]
    fig, axes = plt.subplots(
        1, len(tests), figsize=(3.6 * len(tests), 3.4), squeeze=False, sharey=True
    )
    for ax, test in zip(axes[0], tests):
        table = tables[test]
        c = {
            k: np.asarray(table.column(k).to_pylist(), dtype=object)
            for k in ("model", "seed", "phase", "block", "task")
        }
        priors = table.column("actor_prior").to_pylist()
        panels = learning_panels(curves(table))
        for x, (block, _task) in enumerate(panels):
            rows = np.flatnonzero(
                (c["model"] == model)
                & (c["seed"] == seed)
                & (c["phase"] == "learn")
                & (c["block"] == block)
            )
            if not len(rows):
                continue
            g = np.asarray(priors[rows[-1]])
            for rank, e in enumerate(np.argsort(-g)[:3]):
                ax.scatter(x, g[e], s=60 - 15 * rank, color=plt.cm.tab10(e % 10), zorder=3)
                ax.annotate(
                    f"e{e}",
                    (x, g[e]),
                    xytext=(6, -3 + 8 * rank),
                    textcoords="offset points",
                    fontsize=8,
                )
            ax.set_xticks(range(len(panels)), [f"task {t}" for _, t in panels])
        ax.set_title(f"{test}: {model} seed {seed}")
        ax.set_xlim(-0.5, 1.5)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("actor prior g^AG (three highest)")
    return save(fig, path)


def fig8(table: pa.Table, path, window: int = 10) -> Path:
    """Fig. 8: the six-task test, one panel per task (learned in order)."""
    return _panel_grid(table, path, window)


def fig10(table: pa.Table, path, window: int = 10) -> Path:
    """Fig. 10: the interleaved test, one panel per task (its own trials, in order)."""
    return _panel_grid(table, path, window)


def _panel_grid(table, path, window):
    panels = learning_panels(curves(table))
    cols = 3
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.2 * cols, 3.1 * rows), squeeze=False, sharey=True
    )
    draw_learning_curves(axes.ravel(), table, window)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    axes[0, 0].set_ylabel("reaching time [steps]")
    axes[0, -1].legend(fontsize=7)
    return save(fig, path)


def overall_performance(table: pa.Table) -> list[dict]:
    """Fig. 9's measure: per model, the sum over tasks of the integral (sum over trials) of
    the reaching-time curve (lower = better), per seed, with its bootstrap CI; also the
    mean reaching time over all learning trials."""
    data = curves(table)
    rows = []
    for model in model_order({m for m, _, _ in data}):
        per_seed = sum(steps.sum(axis=1) for (m, _, _), steps in data.items() if m == model)
        trials = sum(steps.shape[1] for (m, _, _), steps in data.items() if m == model)
        mean, low, high = bootstrap_interval(per_seed)
        rows.append(
            {
                "model": model,
                "total_steps": mean,
                "total_steps_low": low,
                "total_steps_high": high,
                "mean_steps": mean / trials,
                "trials": trials,
            }
        )
    return rows


def fig9(table: pa.Table, path) -> Path:
    """Fig. 9: overall performance in the six-task test (sum over tasks of the curve integral)."""
    rows = overall_performance(table)
    fig, ax = plt.subplots(figsize=(5, 3.6))
    x = np.arange(len(rows))
    means = np.array([r["total_steps"] for r in rows])
    err = np.array(
        [
            [r["total_steps"] - r["total_steps_low"] for r in rows],
            [r["total_steps_high"] - r["total_steps"] for r in rows],
        ]
    )
    ax.bar(x, means, yerr=err, capsize=4, color=[COLOURS.get(r["model"], "k") for r in rows])
    ax.set_xticks(x, [r["model"] for r in rows])
    ax.set_ylabel("sum over tasks of reaching time [steps]\n(lower is better)")
    ax.set_title("six tasks: overall performance (95% BCa bootstrap CI)")
    ax.grid(alpha=0.3, axis="y")
    return save(fig, path)


# --- the arm, drawn ------------------------------------------------------------


def _arm_points(arm, theta_s, theta_e):
    elbow = (arm.L_s * math.cos(theta_s), arm.L_s * math.sin(theta_s))
    return [0.0, elbow[0], hand_position(arm, theta_s, theta_e)[0]], [
        0.0,
        elbow[1],
        hand_position(arm, theta_s, theta_e)[1],
    ]


def _draw_arm(ax, arm, theta, **style):
    xs, ys = _arm_points(arm, theta[0], theta[1])
    return ax.plot(xs, ys, **style)[0]


def _desired(arm, action):
    return desired_posture(arm, float(action[0]), float(action[1]))


def draw_snapshot(ax, lane: Lane, row: np.ndarray, task: int, title: str):
    """Current posture, each expert's suggested posture (numbered), MIX and GHOST (Fig. 7).

    Returns ``update(row, title)``, which moves the drawn arms to another row of the trace
    (the animation's frames, without drawing the axes again).
    """
    arm = lane.plant.arm
    for name, (x, y) in zip(lane.task_names, lane.plant.targets):
        ax.add_patch(
            Circle(
                (x, y),
                lane.config.arm.reach_radius,
                color="tab:red" if name == lane.task_names[task] else "0.8",
            )
        )
    experts = [
        (
            _draw_arm(ax, arm, (0.0, 0.0), color="0.6", lw=0.8),
            ax.annotate(str(e), (0.0, 0.0), fontsize=7, color="0.3"),
        )
        for e in range(lane.n_experts)
    ]
    mix = _draw_arm(ax, arm, (0.0, 0.0), color="tab:blue", lw=2, ls="--", label="MIX")
    ghost = _draw_arm(ax, arm, (0.0, 0.0), color="tab:orange", lw=2, ls=":", label="GHOST")
    current = _draw_arm(ax, arm, (0.0, 0.0), color="k", lw=3, marker="o", label="current")
    ax.set_xlim(-0.45, 0.65)
    ax.set_ylim(-0.55, 0.6)
    ax.set_aspect("equal")

    def update(row: np.ndarray, title: str) -> None:
        for e, (line, label) in enumerate(experts):
            theta = _desired(arm, row[6 + 2 * e : 8 + 2 * e])
            line.set_data(*_arm_points(arm, *theta))
            label.xy = label.xyann = hand_position(arm, *theta)
        mix.set_data(*_arm_points(arm, *_desired(arm, row[4:6])))
        ghost.set_data(*_arm_points(arm, *_desired(arm, row[2:4])))
        current.set_data(*_arm_points(arm, row[0], row[1]))
        ax.set_title(title, fontsize=9)

    update(row, title)
    return update


def _trace_lane(
    config: Config, model: str, seed: int, task: int, trained_trials: int, learning_trace: bool
):
    lane = Lane(config, model, seed)
    if trained_trials:
        lane.trials(np.full(trained_trials, task), learning=True)
    trace = np.zeros((config.arm.timeout + 1, trace_width(2, lane.n_experts)))
    out = lane.trials(np.full(1, task), learning=learning_trace, trace=trace)
    return lane, trace[: out["steps"][0] + 1]


def fig7(config: Config, path, seed: int = 0, trained_trials: int = 3, step: int = 150) -> Path:
    """Fig. 7: arm snapshots for TERL and TERLs early in training (task of block 1)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.4))
    for ax, model in zip(axes, ("TERL", "TERLs")):
        lane, trace = _trace_lane(config, model, seed, 0, trained_trials, learning_trace=True)
        t = min(step, len(trace) - 1)
        draw_snapshot(
            ax, lane, trace[t], 0, f"{model}, trial {trained_trials + 1}, step {t} (seed {seed})"
        )
    axes[1].legend(fontsize=7, loc="lower left")
    return save(fig, path)


def reaching_gif(
    config: Config, path, seed: int = 0, trained_trials: int = 150, every: int = 2
) -> Path:
    """An animated GIF of a trained TERL reaching (frozen trial), expert postures shown."""
    lane, trace = _trace_lane(config, "TERL", seed, 0, trained_trials, learning_trace=False)
    fig, ax = plt.subplots(figsize=(4, 4), dpi=70)

    def title(t):
        return f"TERL after {trained_trials} trials: step {t}"

    update = draw_snapshot(ax, lane, trace[0], 0, title(0))
    path, writer = Path(path), PillowWriter(fps=25)
    # one render per frame (FuncAnimation.save drew each twice), the same bytes
    with mpl.rc_context({"savefig.bbox": None}), writer.saving(fig, path, dpi=fig.dpi):
        for t in range(0, len(trace), every):
            update(trace[t], title(t))
            writer.grab_frame()
    plt.close(fig)
    return path


# --- the iCub experiment (Sec. 3.5) ---------------------------------------------


def _icub_panels(table, value: str, label: str, path, window: int) -> Path:
    """(a) TERL on B then C, one axis; (b) TERL vs EXP on C — ``value`` per trial."""
    data = curves(table, value=value)
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6))
    offset = 0
    for (model, block, task), values in sorted(data.items(), key=lambda kv: kv[0][1]):
        if model != "TERL":
            continue
        x = offset + np.arange(1, values.shape[1] + 1)
        band(
            left,
            x,
            smooth(values, window),
            COLOURS["TERL"],
            f"TERL, task {task}",
            alpha=1.0 if block else 0.6,
        )
        offset += values.shape[1]
    left.set_title("TERL: task B, then task C")
    second = sorted({(b, t) for _, b, t in data if b > 0})
    for model in ("TERL", "EXP"):
        for block, task in second[:1]:
            if (model, block, task) in data:
                values = data[(model, block, task)]
                band(
                    right,
                    np.arange(1, values.shape[1] + 1),
                    smooth(values, window),
                    COLOURS[model],
                    f"{model} (n={values.shape[0]})",
                )
                right.set_title(f"task {task}: TERL vs EXP")
    for ax in (left, right):
        ax.set_xlabel("trial")
        ax.set_ylabel(f"{label}, {window}-trial mean")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save(fig, path)


def fig12(table: pa.Table, path, window: int = 100) -> Path:
    """Fig. 12: reward per trial (smoothed over 100 trials), mean over seeds."""
    return _icub_panels(table, "reward", "reward", path, window)


def fig13(table: pa.Table, path, window: int = 100) -> Path:
    """Fig. 13: reaching time per trial (smoothed over 100 trials), mean over seeds."""
    return _icub_panels(table, "steps", "reaching time [steps]", path, window)


def fig14_lanes(config: Config, run_dir: Path) -> list[tuple[str, int]]:
    """The (model, seed) lanes Fig. 14 draws, one per model (TERL first, then the run's
    models in order): each model's first finished seed; empty if no lane has finished."""
    models = sorted(config.experiment.models, key=lambda m: m != "TERL")
    chosen = (
        next((s for s in config.experiment.seeds if agent_path(run_dir, m, s).exists()), None)
        for m in models
    )
    return [(m, s) for m, s in zip(models, chosen) if s is not None]


def _hand_paths(ax, config: Config, run_dir: Path, model: str, seed: int) -> None:
    """One panel of Fig. 14: the spheres and a frozen trial of B and of C of a lane."""
    lane = Lane.trained(config, run_dir, model, seed)
    icub = config.icub
    u = np.linspace(0, 2 * np.pi, 24)
    w = np.linspace(0, np.pi, 12)
    for name, colour in (("A", "tab:red"), ("B", "tab:green"), ("C", "tab:blue")):
        c = np.array(getattr(icub, f"sphere_{name}"))
        r = icub.sphere_radius
        ax.plot_surface(
            c[0] + r * np.outer(np.cos(u), np.sin(w)),
            c[1] + r * np.outer(np.sin(u), np.sin(w)),
            c[2] + r * np.outer(np.ones_like(u), np.cos(w)),
            color=colour,
            alpha=0.5,
        )
        ax.text(*(c + np.array([0.0, 0.0, 0.03])), name)  # the label 3 cm above the centre
    for k, (task, colour) in enumerate((("B", "tab:green"), ("C", "tab:blue"))):
        hand = np.full((icub.timeout + 1, 3), np.nan)
        out = lane.trials(np.full(1, k), learning=False, hand=hand)
        path_xyz = hand[: out["steps"][0] + 1]
        ax.plot(
            *path_xyz.T,
            color=colour,
            lw=2,
            label=f"task {task}: {OUTCOMES[out['outcome'][0]]} in {out['steps'][0]} steps",
        )
    ax.scatter(*path_xyz[0], color="k", s=20, label="start")
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    ax.set_box_aspect(limits[:, 1] - limits[:, 0])  # metres are metres on every axis
    ax.locator_params(axis="x", nbins=4)  # readable ticks on the short axis
    ax.set_xlabel("x [m] (backward)")
    ax.set_ylabel("y [m] (right)")
    ax.set_zlabel("z [m]")
    ax.set_title(f"trained {model}, seed {seed}")
    ax.legend(fontsize=7, loc="upper left")


def fig14(config: Config, run_dir: Path, path) -> Path | None:
    """Fig. 14: hand trajectories of trained lanes (frozen trials of B and of C around A),
    one panel per model of the run (:func:`fig14_lanes`).  None when no lane has finished."""
    lanes = fig14_lanes(config, Path(run_dir))
    if not lanes:
        return None
    fig = plt.figure(figsize=(6 * len(lanes), 5))
    for i, (model, seed) in enumerate(lanes):
        _hand_paths(
            fig.add_subplot(1, len(lanes), i + 1, projection="3d"), config, run_dir, model, seed
        )
    fig.suptitle("hand trajectories of trained lanes (frozen trials)")
    return save(fig, path)


def fig11(config: Config, path) -> Path | None:
    """Fig. 11: the rendered scene at the start posture (None if no GL backend works)."""
    from ..envs.icub import ICubScene

    scene = ICubScene(config.icub, visual=True)
    scene.reset()
    try:
        frame = scene.render(800, 600)
    except RuntimeError as err:
        print(f"Fig. 11 skipped: {err}")
        return None
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.imshow(frame)
    ax.set_axis_off()
    ax.set_title("iCub right arm, obstacle A (red), targets B (green) and C (blue)")
    return save(fig, path)

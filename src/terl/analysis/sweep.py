"""The summary of a sweep: per variant and model, IQM with stratified-bootstrap 95%
intervals and the probability of improvement over the baseline variant.

Measures (lower is better, reaching time in steps), each a (seeds, tasks) score matrix
whose tasks are the strata of the bootstrap (:mod:`terl.analysis.stats`):

* ``second_first50``: the second task's first-50 mean reaching time (one task);
* ``forgetting``: for each task learned before the last block, its frozen-test reaching
  time after the last block minus right after learning it;
* ``overall``: each learning block's (interleaved: each task's) mean reaching time.

A measure an experiment does not define (one task; no forgetting test) is left out.
Written: ``summary.json`` (every number), ``summary.md``, ``summary.png`` (IQM and
interval per variant), ``profile.png`` (rliable performance profiles of the overall
reaching time) and, when two fields were swept as a product, ``heatmap.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..experiments.store import atomic_write
from .stats import iqm_interval, probability_of_improvement
from .summary import WINDOW, curves, model_order

MEASURES = {
    "second_first50": "2nd task, first 50 trials [steps]",
    "forgetting": "forgetting: frozen reaching time after - before [steps]",
    "overall": "overall mean reaching time [steps]",
}


def score_matrices(table: pa.Table) -> dict[str, dict[str, np.ndarray]]:
    """{model: {measure: (seeds, tasks) array}} of one variant's lanes."""
    learn, before, after = curves(table), curves(table, "before"), curves(table, "after")
    out: dict[str, dict[str, np.ndarray]] = {}
    for model in model_order({m for m, _, _ in learn}):
        mine = {(b, t): v for (m, b, t), v in learn.items() if m == model}
        scores = {}
        second = [v for (b, _), v in mine.items() if b == 1]
        blocks = {b for b, _ in mine}
        if second and len(blocks) > 1:
            scores["second_first50"] = second[0][:, :WINDOW].mean(axis=1)[:, None]
        last = max(blocks)
        columns = [
            after[(model, last, t)].mean(axis=1) - before[(model, b, t)].mean(axis=1)
            for (b, t) in sorted(mine)
            if b < last and (model, last, t) in after and (model, b, t) in before
        ]
        if columns:
            scores["forgetting"] = np.column_stack(columns)
        scores["overall"] = np.column_stack([mine[k].mean(axis=1) for k in sorted(mine)])
        out[model] = scores
    return out


def summary_rows(sweep, matrices: dict[str, dict]) -> list[dict]:
    """One row per variant, model and measure (``matrices``: {variant:
    :func:`score_matrices`}): IQM [low, high] and the probability of improvement over the
    baseline variant's same model and measure."""
    base = matrices.get(sweep.baseline_name, {})
    fields = {v.name: dict(v.fields) for v in sweep.variants}
    rows = []
    for name, per_model in matrices.items():
        for model, scores in per_model.items():
            for measure, matrix in scores.items():
                point, low, high = iqm_interval(matrix)
                row = {
                    "variant": name,
                    "model": model,
                    "measure": measure,
                    "fields": fields.get(name, {}),
                    "seeds": int(matrix.shape[0]),
                    "tasks": int(matrix.shape[1]),
                    "iqm": point,
                    "low": low,
                    "high": high,
                    "poi": None,
                    "poi_low": None,
                    "poi_high": None,
                }
                reference = base.get(model, {}).get(measure)
                if (
                    name != sweep.baseline_name
                    and reference is not None
                    and reference.shape[1] == matrix.shape[1]
                ):
                    row["poi"], row["poi_low"], row["poi_high"] = probability_of_improvement(
                        matrix, reference
                    )
                rows.append(row)
    return rows


def _number(x, digits=0) -> str:
    if x is None or x != x:
        return "—"
    text = f"{x:.{digits}f}"
    return text.lstrip("-") if float(text) == 0 else text  # no "-0"


def summary_markdown(sweep, rows: list[dict]) -> str:
    lines = [
        f"# Sweep: {sweep.experiment} ({len(sweep.variants)} variants)",
        "",
        f"Per variant and model: the interquartile mean (IQM) over seeds x tasks with its "
        f"95% stratified-bootstrap interval, and the probability of improvement P(variant "
        f"better than `{sweep.baseline_name}`) with its interval (rliable; lower reaching "
        f"time and forgetting are better). Swept: "
        f"{', '.join(sweep.swept_fields) or 'nothing (presets only)'}.",
        "",
    ]
    for measure, title in MEASURES.items():
        selected = [r for r in rows if r["measure"] == measure]
        if not selected:
            continue
        lines += [
            f"## {title}",
            "",
            "| variant | model | seeds x tasks | IQM [95% CI] | "
            f"P(better than {sweep.baseline_name}) [95% CI] |",
            "|---|---|---|---|---|",
        ]
        for r in selected:
            poi = (
                "baseline"
                if r["variant"] == sweep.baseline_name
                else f"{_number(r['poi'], 2)} [{_number(r['poi_low'], 2)}, {_number(r['poi_high'], 2)}]"
            )
            lines.append(
                f"| {r['variant']} | {r['model']} | {r['seeds']} x {r['tasks']} | "
                f"{_number(r['iqm'])} [{_number(r['low'])}, {_number(r['high'])}] | "
                f"{poi} |"
            )
        lines.append("")
    return "\n".join(lines)


def plot_summary(sweep, rows: list[dict], path: Path) -> Path:
    """IQM and interval per variant (x) and model (colour), one panel per measure."""
    from .figures import COLOURS, plt, save

    measures = [m for m in MEASURES if any(r["measure"] == m for r in rows)]
    names = [v.name for v in sweep.variants if any(r["variant"] == v.name for r in rows)]
    models = model_order({r["model"] for r in rows})
    fig, axes = plt.subplots(
        len(measures),
        1,
        figsize=(max(5.0, 0.6 * len(names) + 2), 2.6 * len(measures)),
        squeeze=False,
    )
    for ax, measure in zip(axes[:, 0], measures):
        for i, model in enumerate(models):
            found = {
                r["variant"]: r for r in rows if r["measure"] == measure and r["model"] == model
            }
            x = [j + (i - (len(models) - 1) / 2) * 0.15 for j, n in enumerate(names) if n in found]
            mid = np.array([found[n]["iqm"] for n in names if n in found])
            err = np.array(
                [
                    [found[n]["iqm"] - found[n]["low"], found[n]["high"] - found[n]["iqm"]]
                    for n in names
                    if n in found
                ]
            ).T
            ax.errorbar(
                x,
                mid,
                yerr=np.nan_to_num(err),
                fmt="o",
                ms=4,
                capsize=2,
                color=COLOURS.get(model),
                label=model,
            )
        ax.set_ylabel("IQM [steps]")
        ax.set_title(MEASURES[measure], fontsize=9)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(
            names if ax is axes[-1, 0] else [""] * len(names), rotation=30, ha="right", fontsize=7
        )
    axes[0, 0].legend(fontsize=7)
    return save(fig, path)


PROFILE_POINTS = 30  #: thresholds of a performance profile


def plot_profiles(sweep, matrices: dict[str, dict], path: Path, measure: str = "overall"):
    """rliable performance profiles of ``measure``: per model, for each variant, the fraction
    of (seed, task) scores below a reaching time tau, with its 95% band."""
    from .figures import plt, save
    from .stats import performance_profile

    models = model_order({m for per_model in matrices.values() for m in per_model})
    found = [
        (name, model, matrices[name][model][measure])
        for name in matrices
        for model in models
        if measure in matrices[name].get(model, {})
    ]
    if not found:
        return None
    values = np.concatenate([m.ravel() for _, _, m in found])
    taus = np.linspace(values.min(), values.max(), PROFILE_POINTS)
    fig, axes = plt.subplots(
        1, len(models), figsize=(4.0 * len(models), 3.2), squeeze=False, sharey=True
    )
    colours = plt.cm.viridis(np.linspace(0, 0.9, max(len(matrices), 1)))
    for ax, model in zip(axes[0], models):
        for i, name in enumerate(matrices):
            if measure not in matrices[name].get(model, {}):
                continue
            fraction, low, high = performance_profile(matrices[name][model][measure], taus)
            ax.plot(taus, fraction, color=colours[i], lw=1.4, label=name)
            ax.fill_between(taus, low, high, color=colours[i], alpha=0.15, lw=0)
        ax.set_title(model, fontsize=9)
        ax.set_xlabel(f"tau: {MEASURES[measure]}", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("fraction of seeds x tasks below tau")
    axes[0, -1].legend(fontsize=6)
    return save(fig, path)


def plot_heatmap(sweep, rows: list[dict], path: Path) -> Path | None:
    """With two swept axes: the IQM of the first measure present over the grid, one panel
    per model."""
    if len(sweep.axes) != 2:
        return None
    from .figures import plt, save

    measure = next((m for m in MEASURES if any(r["measure"] == m for r in rows)), None)
    if measure is None:
        return None
    (kx, ky) = sweep.axes
    xs = list(dict.fromkeys(repr(dict(v.fields)[kx]) for v in sweep.variants))
    ys = list(dict.fromkeys(repr(dict(v.fields)[ky]) for v in sweep.variants))
    models = model_order({r["model"] for r in rows})
    fig, axes = plt.subplots(1, len(models), figsize=(3.4 * len(models), 3.0), squeeze=False)
    values = [r["iqm"] for r in rows if r["measure"] == measure]
    vmin, vmax = np.nanmin(values), np.nanmax(values)
    for ax, model in zip(axes[0], models):
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            if r["measure"] == measure and r["model"] == model:
                grid[ys.index(repr(r["fields"][ky])), xs.index(repr(r["fields"][kx]))] = r["iqm"]
        image = ax.imshow(
            grid, origin="lower", cmap="viridis_r", vmin=vmin, vmax=vmax, aspect="auto"
        )
        for (i, j), value in np.ndenumerate(grid):
            if value == value:
                light = (value - vmin) < 0.5 * (vmax - vmin)  # viridis_r: low is yellow
                ax.text(
                    j,
                    i,
                    f"{value:.0f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="k" if light else "w",
                )
        ax.set_xticks(range(len(xs)), xs, fontsize=7)
        ax.set_yticks(range(len(ys)), ys, fontsize=7)
        ax.set_xlabel(kx, fontsize=8)
        ax.set_ylabel(ky, fontsize=8)
        ax.set_title(model, fontsize=9)
    fig.colorbar(image, ax=axes[0, -1], label="IQM [steps]")
    fig.suptitle(MEASURES[measure], fontsize=9)
    return save(fig, path)


def write_summary(out: Path, sweep, tables: dict[str, pa.Table]) -> dict:
    """summary.json, summary.md, summary.png (and heatmap.png) of a sweep directory."""
    out = Path(out)
    if not tables:
        return {}
    matrices = {name: score_matrices(table) for name, table in tables.items()}
    rows = summary_rows(sweep, matrices)
    paths = {"json": out / "summary.json", "markdown": out / "summary.md"}
    atomic_write(paths["json"], json.dumps(rows, indent=2, default=_plain).encode())
    atomic_write(paths["markdown"], summary_markdown(sweep, rows).encode())
    paths["plot"] = plot_summary(sweep, rows, out / "summary.png")
    profile = plot_profiles(sweep, matrices, out / "profile.png")
    if profile is not None:
        paths["profile"] = profile
    heatmap = plot_heatmap(sweep, rows, out / "heatmap.png")
    if heatmap is not None:
        paths["heatmap"] = heatmap
    return {"rows": rows, "paths": paths}


def _plain(value):
    return value.tolist() if isinstance(value, np.ndarray) else str(value)

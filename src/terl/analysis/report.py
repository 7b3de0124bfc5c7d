"""`terl report`: tables and figures of a stored run, without re-running anything."""

from __future__ import annotations

import csv
import math
from dataclasses import replace
from pathlib import Path

import pyarrow as pa
from rich.console import Console
from rich.table import Table

from ..config import Config, ConfigError
from ..experiments.store import load_runs, run_record
from .continual import (
    CRITERION,
    CRITERION_WINDOW,
    LEVEL,
    continual_rows,
    seconds_per_step,
    success_curves,
    task_rows,
)
from .figures import plot_forgetting, plot_learning_curves, plot_success_curves
from .summary import forgetting_table, summary_table


def _fmt(mean, ci):
    return f"{mean:.0f}" if ci != ci else f"{mean:.0f} ± {ci:.0f}"


def print_tables(summary: pa.Table, forgetting: pa.Table, console: Console) -> None:
    t = Table(title="Reaching time (steps), mean ± 95% CI over seeds")
    for col in ("model", "block", "task", "seeds", "first 50", "last 50"):
        t.add_column(col, justify="right" if col not in ("model", "task") else "left")
    for r in summary.to_pylist():
        t.add_row(
            r["model"],
            str(r["block"] + 1),
            r["task"],
            str(r["seeds"]),
            _fmt(r["first50"], r["first50_ci"]),
            _fmt(r["last50"], r["last50_ci"]),
        )
    console.print(t)
    if forgetting.num_rows:
        f = Table(title="Forgetting: frozen trials of an earlier task, before -> after")
        for col in ("model", "task", "after block", "before", "after", "after - before"):
            f.add_column(col, justify="right" if col not in ("model", "task") else "left")
        for r in forgetting.to_pylist():
            f.add_row(
                r["model"],
                r["task"],
                str(r["after_block"] + 1),
                _fmt(r["before"], r["before_ci"]),
                _fmt(r["after"], r["after_ci"]),
                _fmt(r["forgetting"], r["forgetting_ci"]),
            )
        console.print(f)


def _write_csv(table: pa.Table, path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=table.column_names)
        writer.writeheader()
        writer.writerows(table.to_pylist())


def report(
    run_dir: str | Path,
    console: Console | None = None,
    window: int = 10,
    more: tuple = (),
    out: str | Path | None = None,
) -> dict:
    """Print the summary of ``run_dir`` and write ``summary.csv``, ``forgetting.csv``,
    ``curves.png`` (Fig. 3 style) and ``forgetting.png`` (Fig. 4 style) into it; for the
    iCub also ``fig11.png`` ... ``fig14.png`` (Sec. 3.5).  With ``more`` run directories
    of the same protocol (:func:`merged_runs`) their lanes are reported with ``run_dir``'s,
    and everything is written into ``out`` (needed then; default: ``run_dir``)."""
    run_dir = Path(run_dir)
    if more and out is None:
        raise ConfigError("a report of several run directories needs a directory to write to")
    out = run_dir if out is None else Path(out)
    table, config, meta = merged_runs([run_dir, *map(Path, more)])
    if more and config.experiment.plant == "icub":
        raise ConfigError(
            "an iCub report reads its agents from one run directory: report each one alone"
        )
    out.mkdir(parents=True, exist_ok=True)
    summary, forgetting = summary_table(table), forgetting_table(table)
    print_tables(summary, forgetting, console or Console())
    paths = {"summary": out / "summary.csv", "forgetting": out / "forgetting.csv"}
    _write_csv(summary, paths["summary"])
    _write_csv(forgetting, paths["forgetting"])
    paths["curves"] = plot_learning_curves(table, out / "curves.png", window)
    paths["forgetting_plot"] = plot_forgetting(table, out / "forgetting.png")
    if config.experiment.plant == "metaworld":
        paths.update(continual_report(out, table, config, meta, console or Console()))
    if config.experiment.plant == "icub":
        from .reproduction import icub_figures

        paths.update(icub_figures(out, table, config, run_dir))
    return paths


def merged_runs(run_dirs: list[Path]) -> tuple[pa.Table, Config, dict]:
    """(lanes, config, run record) of one run directory, or of several whose configs differ
    only in their models and seeds (say SAC lanes run apart from TERL's): their lanes
    together (:func:`terl.experiments.store.load_runs`), the first config with every model
    and seed, and one record whose revisions, source hashes and workers list each run's,
    with the earliest start, the latest finish and every lane's seconds."""
    configs = [Config.from_toml(Path(d) / "config.toml") for d in run_dirs]
    table = load_runs(run_dirs)
    if len(run_dirs) == 1:
        return table, configs[0], run_record(Path(run_dirs[0]))
    for run_dir, config in zip(run_dirs[1:], configs[1:]):
        if _protocol_of(config) != _protocol_of(configs[0]):
            raise ConfigError(
                f"{str(run_dir)!r} ran another config than {str(run_dirs[0])!r} (beyond its "
                f"models and seeds): a report reads runs of one protocol together"
            )
    exp = configs[0].experiment
    models = tuple(dict.fromkeys(m for c in configs for m in c.experiment.models))
    seeds = tuple(sorted({s for c in configs for s in c.experiment.seeds}))
    config = replace(configs[0], experiment=replace(exp, models=models, seeds=seeds))
    return table, config, _merged_record([run_record(Path(d)) for d in run_dirs])


def _protocol_of(config: Config) -> dict:
    """A config without its models and seeds: what runs reported together must share."""
    data = config.to_dict()
    data["experiment"] = {
        k: v for k, v in data["experiment"].items() if k not in ("models", "seeds")
    }
    return data


def _merged_record(metas: list[dict]) -> dict:
    """One run record of several (:func:`merged_runs`)."""

    def listed(key):
        return ", ".join(dict.fromkeys(str(m[key]) for m in metas if m.get(key) is not None))

    merged = {**metas[0], "lane_seconds": {}}
    for meta in metas:
        merged["lane_seconds"].update(meta.get("lane_seconds") or {})
    for key in ("git_revision", "source_hash", "workers"):
        merged[key] = listed(key)
    starts = [m["started"] for m in metas if m.get("started")]
    ends = [m.get("finished") for m in metas]
    merged["started"] = min(starts) if starts else None
    merged["finished"] = max(ends) if ends and all(ends) else None
    return merged


def _interval_text(value, digits: int = 2) -> str:
    if value is None:
        return "—"
    mean, low, high = value
    if low != low:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def continual_table(rows: list[dict], per_step: dict) -> Table:
    """Continual World's metrics per model (:func:`terl.analysis.continual.continual_rows`)."""
    t = Table(title=f"Continual World metrics, mean [{LEVEL:.0%} bootstrap interval] over seeds")
    across = _across(rows)
    for col in _continual_columns(across):
        t.add_column(col, justify="left" if col == "model" else "right")
    for r in rows:
        t.add_row(*_model_cells(r, per_step, across))
    return t


def _across(rows: list[dict]) -> list[str]:
    """The learners from scratch the rows compare every model with (``ft_vs``: both families'
    where the run holds both, :func:`terl.analysis.continual.across_families`)."""
    return list(dict.fromkeys(k for r in rows for k in r.get("ft_vs", {})))


def _continual_columns(across: list[str]) -> list[str]:
    """The header of the Continual World table, with a column of forward transfer against
    each learner from scratch of ``across``."""
    return [
        "model",
        "seeds",
        "performance",
        "forgetting",
        "forward transfer (ref.)",
        *(f"FT vs {other}" for other in across),
        f"trials to {CRITERION:g} (reached)",
        f"steps to {CRITERION:g}",
        "ms / step",
    ]


def _median_text(value: float) -> str:
    """A median count of trials or steps, or — where no block reached the criterion."""
    return f"{value:.0f}" if math.isfinite(value) else "—"


def _model_cells(r: dict, per_step: dict, across: list[str]) -> list[str]:
    """A model's cells of the Continual World table (:func:`_continual_columns`): model, seeds,
    performance, forgetting, forward transfer (with its reference), against each learner from
    scratch of ``across`` (— against itself), trials and steps to criterion, ms / step."""
    ft = _interval_text(r.get("ft"))
    if "ft" in r:
        ft += f" ({r['ft_reference']})"
    ms = per_step.get(r["model"])
    return [
        r["model"],
        str(r["seeds"]),
        _interval_text(r["performance"]),
        _interval_text(r.get("forgetting")),
        ft,
        *(_interval_text(r.get("ft_vs", {}).get(other)) for other in across),
        f"{_median_text(r['trials_to_criterion'])} ({r['reached']}/{r['blocks']})",
        _median_text(r["steps_to_criterion"]),
        "—" if ms is None else f"{1e3 * ms:.2f}",
    ]


def continual_metrics(table: pa.Table, config: Config, meta: dict) -> tuple[list, list, dict]:
    """(per-model rows, per-task rows, seconds per step by model) of a run's lanes, its config
    and its record: what :func:`continual_report` and a sweep's tables show."""
    sequential = config.experiment.schedule == "sequential"
    return (
        continual_rows(table, sequential, config.tasks),
        task_rows(table, config.tasks),
        seconds_per_step(meta.get("lane_seconds") or {}, table),
    )


def continual_report(
    run_dir: Path, table: pa.Table, config: Config, meta: dict, console: Console
) -> dict:
    """Continual World's metrics of a run (:mod:`terl.analysis.continual`): the table printed,
    ``continual.csv`` (per model), ``continual_tasks.csv`` (per model and task) and
    ``success.png`` (success-rate curves per task) written into ``run_dir``; ``meta``: the
    run's record (:func:`merged_runs`)."""
    rows, per_task, per_step = continual_metrics(table, config, meta)
    console.print(continual_table(rows, per_step))
    console.print(
        f"trials to {CRITERION:g}: median over (seed, task) of the first learning trial at which "
        f"the last {CRITERION_WINDOW} trials of the task reach a success rate of {CRITERION:g} "
        f"(in brackets: the blocks that reached it); ms / step: median over lanes of wall time "
        f"per environment step, learning, frozen tests and resets included"
    )
    paths = {
        "continual": run_dir / "continual.csv",
        "continual_tasks": run_dir / "continual_tasks.csv",
    }
    flat = [
        {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in {
                **{k: v for k, v in r.items() if k != "ft_vs"},
                **{f"ft_vs_{other}": ft for other, ft in r["ft_vs"].items()},
                "ms_per_step": 1e3 * per_step.get(r["model"], float("nan")),
            }.items()
        }
        for r in rows
    ]
    _write_dicts(flat, paths["continual"])
    _write_dicts(per_task, paths["continual_tasks"])
    paths["success"] = plot_success_curves(
        success_curves(table, config.tasks), run_dir / "success.png"
    )
    paths["continual_md"] = run_dir / "continual.md"
    paths["continual_md"].write_text(
        continual_markdown(config, rows, per_step, per_task) + provenance(meta)
    )
    return paths


def _protocol_sentence(config: Config, preset: bool = True) -> str:
    """The sentence under a Continual World table: experiment, tasks and goals, trials, seeds,
    the preset (with ``preset``) and E."""
    exp = config.experiment
    m = config.metaworld
    return (
        f"Experiment `{exp.name}` ({exp.schedule}), tasks {', '.join(config.tasks)} = "
        f"MT1({m.task!r}, seed={m.seed}) goals {list(m.goals)}, "
        f"trials {list(exp.trials_per_task)}, {exp.forgetting_trials} frozen trials per "
        f"learned task, seeds {exp.seeds[0]}–{exp.seeds[-1]} ({len(exp.seeds)})"
        + (f", preset `{config.preset}`" if preset else "")
        + (f", E = {config.agent.n_experts}" if set(exp.models) & {"TERL", "TERLs"} else "")
        + f". Mean [{LEVEL:.0%} BCa bootstrap interval] over seeds."
    )


_PER_TASK_SENTENCE = (
    "Per task: AUC (mean success of its learning trials), frozen success after its own "
    "block and at the end, forward transfer against the reference, median trials to "
    f"{CRITERION:g} (seeds that reached it)."
)
_PER_TASK_COLUMNS = (
    "model",
    "task",
    "AUC",
    "after its block",
    "at the end",
    "FT (ref.)",
    f"trials to {CRITERION:g}",
)


def _header(columns) -> list[str]:
    return [f"| {' | '.join(columns)} |", "|---" * len(columns) + "|"]


def _task_cells(r: dict) -> list[str]:
    """A (model, task) row of the per-task table (:data:`_PER_TASK_COLUMNS`)."""
    return [
        r["model"],
        r["task"],
        f"{r['auc']:.2f}",
        f"{r['own_end']:.2f}",
        f"{r['final']:.2f}",
        _interval_text(r["ft"]),
        f"{_median_text(r['trials_to_criterion'])} ({r['reached']})",
    ]


def continual_markdown(config: Config, rows: list[dict], per_step: dict, per_task) -> str:
    """The Continual World tables of a run as Markdown (``continual.md``)."""
    across = _across(rows)
    lines = [f"## `{config.experiment.name}`", "", _protocol_sentence(config), ""]
    lines += _header(_continual_columns(across))
    lines += [f"| {' | '.join(_model_cells(r, per_step, across))} |" for r in rows]
    lines += ["", _PER_TASK_SENTENCE, "", *_header(_PER_TASK_COLUMNS)]
    lines += [f"| {' | '.join(_task_cells(r))} |" for r in per_task]
    return "\n".join(lines) + "\n"


def sweep_continual_markdown(name: str, variants: list[tuple[str, str, Path, pa.Table]]) -> str:
    """The Continual World tables of a sweep of a Meta-World protocol as Markdown (`terl report
    SWEEP --results-md`): one row per variant and model, then one per variant, model and task,
    each variant's metrics computed from its own run directory as :func:`continual_report`
    does, and each variant's run record.  ``variants``: (name, what it sets, run directory,
    its finished lanes) of each variant that has any."""
    if not variants:
        raise FileNotFoundError(f"sweep {name!r} has no finished lane")
    runs = [_variant_metrics(*variant) for variant in variants]
    across = list(dict.fromkeys(k for run in runs for k in _across(run["rows"])))
    lines = [f"## Sweep `{name}`", "", _protocol_sentence(runs[0]["config"], preset=False), ""]
    lines += [f"- `{run['variant']}`: {run['setting']}" for run in runs]
    lines += ["", *_header(["variant", *_continual_columns(across)])]
    for run in runs:
        lines += [
            f"| {run['variant']} | {' | '.join(_model_cells(r, run['per_step'], across))} |"
            for r in run["rows"]
        ]
    lines += ["", _PER_TASK_SENTENCE, "", *_header(["variant", *_PER_TASK_COLUMNS])]
    for run in runs:
        lines += [f"| {run['variant']} | {' | '.join(_task_cells(r))} |" for r in run["tasks"]]
    for run in runs:
        label = f"Run of `{run['variant']}` (preset `{run['config'].preset}`):"
        lines += ["", provenance(run["meta"]).strip().replace("Run:", label, 1)]
    return "\n".join(lines) + "\n"


def _variant_metrics(variant: str, setting: str, run_dir: Path, table: pa.Table) -> dict:
    """A sweep variant's Continual World rows, per-task rows, ms per step and run record."""
    config = Config.from_toml(Path(run_dir) / "config.toml")
    meta = run_record(Path(run_dir))
    rows, per_task, per_step = continual_metrics(table, config, meta)
    return {
        "variant": variant,
        "setting": setting,
        "config": config,
        "meta": meta,
        "rows": rows,
        "tasks": per_task,
        "per_step": per_step,
    }


def provenance(meta: dict) -> str:
    """A line of the run's own record (``run.json``, :func:`run_record`): versions,
    revision, source hash, times; empty without one."""
    if not meta:
        return ""
    keys = ("terl_version", "git_revision", "source_hash", "mujoco", "gymnasium", "numpy")
    parts = [f"{k} {meta[k]}" for k in keys if meta.get(k)]
    return (
        f"\nRun: {'; '.join(parts)}; started {meta.get('started')}, finished "
        f"{meta.get('finished')}, {meta.get('workers')} worker(s).\n"
    )


def _write_dicts(rows: list[dict], path: Path) -> None:
    names = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)

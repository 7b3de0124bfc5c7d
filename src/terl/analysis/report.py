"""`terl report`: tables and figures of a stored run, without re-running anything."""

from __future__ import annotations

import csv
from pathlib import Path

import pyarrow as pa
from rich.console import Console
from rich.table import Table

from ..config import Config
from ..experiments.store import load_results
from .figures import plot_forgetting, plot_learning_curves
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


def report(run_dir: str | Path, console: Console | None = None, window: int = 10) -> dict:
    """Print the summary of ``run_dir`` and write ``summary.csv``, ``forgetting.csv``,
    ``curves.png`` (Fig. 3 style) and ``forgetting.png`` (Fig. 4 style) into it; for the
    iCub also ``fig11.png`` ... ``fig14.png`` (Sec. 3.5)."""
    run_dir = Path(run_dir)
    table = load_results(run_dir)
    summary, forgetting = summary_table(table), forgetting_table(table)
    print_tables(summary, forgetting, console or Console())
    paths = {"summary": run_dir / "summary.csv", "forgetting": run_dir / "forgetting.csv"}
    _write_csv(summary, paths["summary"])
    _write_csv(forgetting, paths["forgetting"])
    paths["curves"] = plot_learning_curves(table, run_dir / "curves.png", window)
    paths["forgetting_plot"] = plot_forgetting(table, run_dir / "forgetting.png")
    config = Config.from_toml(run_dir / "config.toml")
    if config.experiment.plant == "icub":
        from .reproduction import icub_figures

        paths.update(icub_figures(run_dir, table, config, run_dir))
    return paths

"""`terl reproduce`: every experiment of the paper, one pool, one report (docs/spec.md
§5-§6)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from ..analysis.reproduction import holdout_label, write_reproduction_report
from ..experiments.protocols import make_config, trial_overrides
from ..experiments.runner import run_many

#: The committed seed list of every reproduction (10 seeds, docs/spec.md §5).
PAPER_SEEDS = tuple(range(10))
EXPERIMENTS = ("same", "similar", "different", "six-tasks", "interleaved", "icub")


def reproduction_configs(
    experiments=EXPERIMENTS,
    seeds=PAPER_SEEDS,
    preset="reproduce",
    overrides=(),
    trials_per_task: int | None = None,
):
    return {
        name: make_config(
            name,
            preset=preset,
            seeds=seeds,
            overrides=[*trial_overrides(name, trials_per_task), *overrides],
        )
        for name in experiments
    }


#: selection decision -> (docs/figures/ name of its sensitivity figure, what it chose);
#: tools/select_transfer.py writes them
SENSITIVITY_FIGURES = {
    "D75": ("d75_sensitivity.png", "the third selection"),
    "D85": ("d85_sensitivity.png", "the fourth selection (freezing by learned tasks)"),
    "D96": ("d96_sensitivity.png", "the fifth selection (freezing after enough trials)"),
}
#: the named target set the six-task and interleaved claims are also judged on, side by
#: side (D74: what each claim rests on)
COMPARED_TARGETS = "six-spec"
#: the first task's evidence when its claim fails (issue 22): TERL's gain over EXP and SIM
#: against the initial spread of the actor biases, with 30 experts
FIRST_TASK_BIASES = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
FIRST_TASK_EXPERTS = 30


def compared_target_configs(experiments, seeds, preset, overrides, trials_per_task):
    """The six-task and interleaved tests of ``experiments`` on :data:`COMPARED_TARGETS`."""
    names = [n for n in experiments if n in ("six-tasks", "interleaved")]
    return {
        name: make_config(
            name,
            preset=preset,
            seeds=seeds,
            targets=COMPARED_TARGETS,
            overrides=[*trial_overrides(name, trials_per_task), *overrides],
        )
        for name in names
    }


def first_task_configs(experiments, seeds, preset, overrides, trials_per_task=None):
    """{(test, bias): the first task of the same / similar test alone, 50 trials (fewer
    with a smaller ``trials_per_task``), with FIRST_TASK_EXPERTS experts and
    ``agent.actor_bias_init = bias``}."""
    trials = 50 if trials_per_task is None else min(50, trials_per_task)
    out = {}
    for test in ("same", "similar"):
        if test not in experiments:
            continue
        task = make_config(test).tasks[0]
        for bias in FIRST_TASK_BIASES:
            out[(test, bias)] = make_config(
                test,
                preset=preset,
                seeds=seeds,
                models=("SIM", "EXP", "TERL"),
                overrides=[
                    f'experiment.tasks=["{task}"]',
                    f"experiment.trials_per_task=[{trials}]",
                    "experiment.forgetting_trials=0",
                    f"agent.n_experts={FIRST_TASK_EXPERTS}",
                    f"agent.actor_bias_init={bias}",
                    *overrides,
                ],
            )
    return out


def reproduce(
    out_dir="runs/reproduce",
    experiments=EXPERIMENTS,
    seeds=PAPER_SEEDS,
    preset="reproduce",
    overrides=(),
    workers=None,
    progress=True,
    command="terl reproduce",
    results_md: str | Path | None = None,
    trials_per_task: int | None = None,
    allow_code_change: bool = False,
    holdout_seeds=(),
) -> dict:
    """Run (or resume) the experiments into ``out_dir/NAME`` and write ``out_dir/report``.

    With ``results_md`` the report is also written there as Markdown, its
    figures copied beside it under ``figures/reproduce/``.  ``holdout_seeds``, a list of
    seed sets, runs every experiment again on each set (into ``out_dir/holdout/LABEL/NAME``)
    and the report adds their Table 1 and claims.  The six-task and interleaved tests
    also run on :data:`COMPARED_TARGETS` (``out_dir/six-spec/NAME``), and the same and
    similar tests' first task against the actor biases' spread (``out_dir/first-task/``).
    """

    out = Path(out_dir)
    configs = reproduction_configs(experiments, seeds, preset, overrides, trials_per_task)
    groups = {"main": {name: (c, out / name) for name, c in configs.items()}}
    for held in holdout_seeds:
        label = holdout_label(held)
        groups[f"holdout {label}"] = {
            name: (c, out / "holdout" / label / name)
            for name, c in reproduction_configs(
                experiments, held, preset, overrides, trials_per_task
            ).items()
        }
    groups["compared"] = {
        name: (c, out / COMPARED_TARGETS / name)
        for name, c in compared_target_configs(
            experiments, seeds, preset, overrides, trials_per_task
        ).items()
    }
    groups["first task"] = {
        key: (c, out / "first-task" / f"{key[0]}-bias{key[1]}")
        for key, c in first_task_configs(
            experiments, seeds, preset, overrides, trials_per_task
        ).items()
    }
    runs = [run for group in groups.values() for run in group.values()]
    results = iter(
        run_many(runs, workers, progress, label="reproduce", allow_code_change=allow_code_change)
    )
    tables = {g: {key: next(results) for key in group} for g, group in groups.items()}
    holdouts = [
        {"seeds": tuple(held), "tables": tables[f"holdout {holdout_label(held)}"]}
        for held in holdout_seeds
    ]
    result = write_reproduction_report(
        out / "report",
        tables["main"],
        configs,
        command,
        {name: d for name, (_, d) in groups["main"].items()},
        holdouts,
        compared={"targets": COMPARED_TARGETS, "tables": tables["compared"]},
        first_task=tables["first task"],
    )
    if results_md is not None:
        write_results_md(Path(results_md), result)
    return result


def write_results_md(path: Path, result: dict) -> None:
    """docs/results.md: the report's Markdown, figures copied to figures/reproduce/."""
    figures = path.parent / "figures" / "reproduce"
    figures.mkdir(parents=True, exist_ok=True)
    for _key, value in result.items():
        if isinstance(value, Path) and value.suffix in (".png", ".gif"):
            shutil.copy(value, figures / value.name)
    markdown = re.sub(
        r"\]\(([^)/]+\.(?:png|gif))\)", r"](figures/reproduce/\1)", result["markdown"]
    )
    note = (
        "> This file is generated by `terl reproduce`; do not edit it by hand. "
        "It holds the latest full run's tables and verdicts.\n\n"
    )
    for decision, (figure, selection) in SENSITIVITY_FIGURES.items():
        if (path.parent / "figures" / figure).exists():
            markdown += (
                f"\n## How the defaults were chosen: sensitivity ({decision})\n\n"
                f"TERL − EXP per candidate of {selection} (seeds 0–9, "
                f"`python tools/select_transfer.py --decision {decision} --write-docs`; "
                f"its rule and table: docs/decisions.md, {decision}).\n\n"
                f"![{decision} candidates: TERL − EXP per test](figures/{figure})\n"
            )
    path.write_text(note + markdown)

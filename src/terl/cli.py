"""Command line: `terl run`, `reproduce`, `ablate`, `sweep`, `report`, `inspect`, `config`."""

from __future__ import annotations

import hashlib
import shlex
import sys
from pathlib import Path

import click
from rich.console import Console

from .config import (
    LANE_MODELS,
    MODELS,
    PRESETS,
    TARGET_SETS,
    Config,
    ConfigError,
    check_path_part,
    field_docs,
    preset_conflicts,
)
from .envs.icub import ICubModelError
from .experiments.protocols import (
    PROTOCOLS,
    make_config,
    parse_choices,
    parse_seeds,
    target_overrides,
    trial_overrides,
)


def _fields_epilog() -> str:
    lines = ["\b", "Config fields (--set section.key=value; defaults = preset 'reproduce'):"]
    for key, default, doc in field_docs():
        lines.append(f"  {key} = {default}")
        lines.append(f"      {doc}")
    lines.append("")
    lines.append("\b")
    lines.append(
        "Presets: "
        + "; ".join(
            f"{name}: {', '.join(f'{k}={v!r}' for k, v in diff.items()) or 'the defaults'}"
            for name, diff in PRESETS.items()
        )
    )
    lines.append(
        "Experiments: "
        + "; ".join(
            f"{p.name}: {' -> '.join(f'{t} {n}' for t, n in zip(p.tasks, p.trials_per_task))} "
            f"({p.figures})"
            for p in PROTOCOLS.values()
        )
    )
    return "\n".join(lines)


def default_out(config: Config) -> Path:
    """runs/EXPERIMENT-PRESET-HASH: the same config always lands (and resumes) in one place."""
    digest = hashlib.sha256(config.to_toml().encode()).hexdigest()[:8]
    return Path("runs") / f"{config.experiment.name}-{config.preset}-{digest}"


def _check_default_workers(ctx, param, value):
    """No --workers: $TERL_WORKERS, if set, must be valid before any work starts."""
    if value is None:
        from .experiments.runner import default_workers

        try:
            default_workers()
        except ConfigError as err:
            raise click.UsageError(str(err)) from None
    return value


workers_option = click.option(
    "--workers",
    type=click.IntRange(min=1),
    callback=_check_default_workers,
    help="parallel lanes [default: $TERL_WORKERS where set, else the cores]",
)
no_progress_option = click.option("--no-progress", is_flag=True, help="no progress bar")
allow_code_change_option = click.option(
    "--allow-code-change",
    is_flag=True,
    help="resume a run directory even though it was started by a different terl source "
    "(run.json's source_hash); its finished lanes keep the older code's results",
)


executor_option = click.option(
    "--executor",
    type=click.Choice(["local", "ray"]),
    default="local",
    show_default=True,
    help="local: a process pool on this machine; ray: one Ray task per lane (pip install "
    "'terl[ray]'), a local Ray instance or the cluster at --address",
)
address_option = click.option(
    "--address",
    metavar="HOST:PORT",
    help="with --executor ray: an existing Ray cluster (`ray start --head`); the output "
    "directory must be a path every node sees [default: start a local Ray instance]",
)


def lane_failures(console, err, out) -> None:
    """Print each failed lane and exit non-zero (the finished lanes are kept)."""
    for message in err.errors:
        console.print(f"[red]error:[/] {message}")
    console.print(f"{len(err.errors)} lane(s) failed; finished lanes are saved in {out}")
    sys.exit(1)


def resume_command() -> str:
    """This command line, which resumes the run it started."""
    return "terl " + shlex.join(sys.argv[1:])


def run_lanes(console, out, work):
    """``work()`` (a run of lanes into ``out``) with docs/faults.md's exits: a bad config,
    a directory in use or not writable, a damaged lane: exit 2 with the message; failed
    lanes: each named, exit 1; a disk that cannot be written: the message, exit 1;
    SIGINT / SIGTERM: how to resume, exit 130 / 143.  Finished lanes are kept."""
    from .experiments.runner import Interrupted, LaneErrors
    from .experiments.store import StorageError

    try:
        return work()
    except (ConfigError, ICubModelError) as err:
        raise click.UsageError(str(err)) from None
    except LaneErrors as err:
        lane_failures(console, err, out)
    except StorageError as err:
        raise click.ClickException(
            f"{err}. Finished lanes are kept in {out}; make room (or "
            f"fix the disk), then resume with the same command: "
            f"{resume_command()}"
        ) from None
    except Interrupted as err:
        click.echo(
            f"interrupted ({err}): finished lanes, and the checkpoints of running ones, "
            f"are kept in {out}; to resume, run the same command: {resume_command()}",
            err=True,
        )
        sys.exit(err.exit_status)


def write_docs_option(what: str):
    return click.option(
        "--write-docs",
        is_flag=True,
        help=f"also write {what} of the terl source checkout this runs from",
    )


def _markdown_target(write_docs: bool, results_md: str | None, name: str):
    """Where the Markdown report goes: ``--results-md``, the checkout's ``docs/NAME`` with
    ``--write-docs``, or nowhere."""
    if not write_docs:
        return results_md
    if results_md is not None:
        raise click.UsageError("give either --write-docs or --results-md, not both")
    from ._source import project_docs_dir

    try:
        return project_docs_dir() / name
    except FileNotFoundError as err:
        raise click.UsageError(str(err)) from None


def trials_option(help_text: str):
    return click.option("--trials-per-task", type=int, help=help_text)


def targets_option():
    return click.option(
        "--targets",
        "target_set",
        type=click.Choice(list(TARGET_SETS)),
        help="a named target set instead of the protocol's (six-transfer: D74, the "
        "six-task default; six-spec: the six targets read from the text; four)",
    )


@click.group()
@click.version_option(package_name="terl")
def main():
    """TERL: Transfer Expert Reinforcement Learning, the paper's experiments."""


@main.command(epilog=_fields_epilog())
@click.argument("experiment", required=False, type=click.Choice(sorted(PROTOCOLS)))
@click.option("--seeds", help="N (seeds 0..N-1), A-B (inclusive) or A,B,... [default: 10]")
@click.option(
    "--models",
    help=f"comma-separated subset of {','.join(LANE_MODELS)} [default: the experiment's]",
)
@click.option(
    "--preset",
    type=click.Choice(sorted(PRESETS)),
    help="agent preset [default: reproduce, or the --config file's]",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="override a config field, e.g. --set agent.eta_actor=1.0 (repeatable)",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="TOML config (e.g. the config.toml saved beside a run) to load first",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="run directory [default: runs/EXPERIMENT-PRESET-CONFIGHASH]; rerunning into it resumes",
)
@targets_option()
@trials_option("N learning trials per task instead of the protocol's (interleaved: N x tasks)")
@workers_option
@executor_option
@address_option
@no_progress_option
@allow_code_change_option
def run(
    experiment,
    seeds,
    models,
    preset,
    overrides,
    config_file,
    out,
    target_set,
    trials_per_task,
    workers,
    executor,
    address,
    no_progress,
    allow_code_change,
):
    """Run one experiment of the paper (docs/spec.md §5) and report it.

    Each model x seed is one lane; lanes run in parallel and are saved as
    soon as they finish (DIR/lanes/*.parquet), next to DIR/config.toml and
    DIR/run.json.  The summary table and figures are written at the end.
    """
    from .analysis.report import report
    from .experiments.runner import run_experiment

    console = Console(stderr=False)
    try:
        if config_file is None and experiment is None:
            raise ConfigError(f"give an EXPERIMENT ({', '.join(PROTOCOLS)}) or --config FILE")
        base = Config.from_toml(config_file) if config_file else None
        if base is not None and experiment is not None and experiment != base.experiment.name:
            raise ConfigError(
                f"EXPERIMENT {experiment!r} disagrees with the --config file's "
                f"experiment.name = {base.experiment.name!r}"
            )
        name = experiment or base.experiment.name
        conflicts = preset_conflicts(base, preset) if base is not None and preset else []
        config = make_config(
            name,
            preset=preset if (preset or base is not None) else "reproduce",
            seeds=parse_seeds(seeds) if seeds else None,
            models=parse_choices(models, "--models", LANE_MODELS),
            overrides=[
                *target_overrides(target_set),
                *trial_overrides(name, trials_per_task, base),
                *overrides,
            ],
            base=base,
        )
    except ConfigError as err:
        raise click.UsageError(str(err)) from None
    out = Path(out) if out else default_out(config)
    for line in conflicts:
        console.print(f"[yellow]note:[/] {line}")
    console.print(
        f"[bold]{config.experiment.name}[/] preset={config.preset} "
        f"models={','.join(config.experiment.models)} "
        f"seeds={len(config.experiment.seeds)} -> {out}"
    )
    run_lanes(
        console,
        out,
        lambda: run_experiment(
            config,
            out,
            workers=workers,
            progress=not no_progress,
            allow_code_change=allow_code_change,
            executor=executor,
            address=address,
        ),
    )
    paths = report(out, console)
    console.print(f"figures: {paths['curves']}, {paths['forgetting_plot']}")


def _holdouts(texts, seeds) -> list[tuple[int, ...]]:
    """--holdout-seeds (repeatable): each set parsed, disjoint from the seeds the defaults
    were chosen on and from the other sets."""
    sets, seen = [], set(seeds)
    for text in texts:
        held = parse_seeds(text)
        both = sorted(set(held) & seen)
        if both:
            raise ConfigError(
                f"--holdout-seeds {text!r} is not allowed: seed(s) "
                f"{', '.join(map(str, both))} are also in --seeds or in another "
                f"--holdout-seeds"
            )
        sets.append(held)
        seen |= set(held)
    return sets


def _seeds_or_default(seeds):
    from .studies.reproduce import PAPER_SEEDS

    return parse_seeds(seeds) if seeds else PAPER_SEEDS


@main.command()
@click.option(
    "--only",
    help="comma-separated subset of same,similar,different,six-tasks,interleaved [default: all]",
)
@click.option("--seeds", help="N, A-B or A,B,... [default: the committed seeds 0-9]")
@click.option(
    "--preset", type=click.Choice(sorted(PRESETS)), default="reproduce", show_default=True
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="override a config field in every experiment (see `terl run --help`)",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="runs/reproduce",
    show_default=True,
    help="one run directory per experiment + report/; resumable",
)
@click.option(
    "--results-md",
    type=click.Path(dir_okay=False),
    help="also write the report as Markdown here (its figures beside it, in figures/reproduce/)",
)
@write_docs_option("docs/results.md (and docs/figures/reproduce/)")
@trials_option(
    "for a quick look: N trials per task (interleaved: N x 6) instead of the paper's counts"
)
@click.option(
    "--holdout-seeds",
    multiple=True,
    help="also run the experiments on these held-out seeds (N, A-B or A,B,...; "
    "repeatable; the committed sets: 10-19 and 20-29) and report their Table 1 "
    "and claims; they must not overlap --seeds or each other",
)
@workers_option
@no_progress_option
@allow_code_change_option
def reproduce(
    only,
    seeds,
    preset,
    overrides,
    out,
    results_md,
    write_docs,
    trials_per_task,
    holdout_seeds,
    workers,
    no_progress,
    allow_code_change,
):
    """Run every experiment of the paper (2D and iCub) and write a self-contained report.

    OUT/report/ receives report.md, report.html (figures inline), verdicts.json
    (one entry per Table 1 cell), claims.json (each claim of Secs. 3.2-3.4 with its
    statistic), fig3-fig14 and reaching.gif, claims_six-spec.json (the six-task and
    interleaved claims on the text-read targets) and first_task.json/.png (the first
    task against the actor biases' spread); with --holdout-seeds also
    verdicts_holdout_LABEL.json and claims_holdout_LABEL.json per set, and
    evidence.json (each claim failing on a set: its effect per set and on every set
    pooled, D94).
    """
    from .analysis.reproduction import holdout_label, match_mark
    from .studies import reproduce as R

    console = Console()
    try:
        experiments = parse_choices(only, "--only", R.EXPERIMENTS, R.EXPERIMENTS)
        seed_list = _seeds_or_default(seeds)
        held = _holdouts(holdout_seeds, seed_list)
        R.reproduction_configs(
            experiments, seed_list, preset, overrides, trials_per_task
        )  # validate before any work
    except ConfigError as err:
        raise click.UsageError(str(err)) from None
    results_md = _markdown_target(write_docs, results_md, "results.md")
    command = "terl reproduce " + " ".join(sys.argv[2:])
    result = run_lanes(
        console,
        out,
        lambda: R.reproduce(
            out,
            experiments,
            seed_list,
            preset,
            overrides,
            workers,
            not no_progress,
            command.strip(),
            results_md,
            trials_per_task,
            allow_code_change,
            held,
        ),
    )
    for cell in result["cells"]:
        colour = {True: "green", False: "red", None: "default"}[cell["match"]]
        mark = f"[{colour}]{match_mark(cell)}[/]"
        console.print(
            f"{cell['test']:>9} {cell['model']:>5} {cell['criterion']:<15} "
            f"ours {cell['ours']}  paper {cell['paper']}  {mark}  p={cell['p_value']}"
        )
    sets = [("", result["claim_list"], result["icub_claim_list"])] + [
        (f" (held-out {holdout_label(h['seeds'])})", h["claims"], h["icub_claims"])
        for h in result["holdouts"]
    ]
    for label, claims, icub in sets:
        for name, group in (("Secs. 3.2-3.4", claims), ("iCub", icub)):
            if group:
                console.print(
                    f"claims of {name}{label}: {sum(c['holds'] for c in group)} of "
                    f"{len(group)} hold; not holding: "
                    f"{', '.join(c['claim'] for c in group if not c['holds']) or 'none'}"
                )
    console.print(
        f"report: {result['report']}, {result['html']}, {result['verdicts']}, "
        f"{result['claims']}" + (f"; {results_md}" if results_md else "")
    )


@main.command()
@click.option("--seeds", help="N, A-B or A,B,... [default: the committed seeds 0-9]")
@click.option(
    "--only",
    help="comma-separated subset of same,similar,different,six-tasks,interleaved [default: all]",
)
@click.option("--out", type=click.Path(file_okay=False), default="runs/ablate", show_default=True)
@trials_option("for a quick look: N trials per task")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="override a config field in every variant",
)
@click.option("--results-md", type=click.Path(dir_okay=False), help="also write the table here")
@write_docs_option("docs/ablation.md")
@workers_option
@executor_option
@address_option
@no_progress_option
@allow_code_change_option
def ablate(
    seeds,
    only,
    out,
    trials_per_task,
    overrides,
    results_md,
    write_docs,
    workers,
    executor,
    address,
    no_progress,
    allow_code_change,
):
    """Each switch (docs/spec.md §3, D37-D39b) and the paper preset against `reproduce`,
    same seeds.

    Writes OUT/ablation.md, .csv and .json: per switch and two-task test, TERL's
    and EXP's second-task first-50 reaching time and SIM's and TERL's forgetting;
    per switch and six-task test (sequential, interleaved), SIM's, EXP's and
    TERL's mean reaching time and TERL's lock-ins.  Each test is a sweep
    (OUT/TEST/variants/NAME/) over the variants of terl/studies/ablation.toml.
    """
    from .experiments.runner import check_executor
    from .studies.ablation import TESTS, ablation_sweeps
    from .studies.ablation import ablate as run_ablation

    try:
        seed_list = _seeds_or_default(seeds)
        tests = parse_choices(only, "--only", TESTS, TESTS)
        ablation_sweeps(seed_list, tests, trials_per_task, overrides)  # validate before any work
        check_executor(executor, address)
    except ConfigError as err:
        raise click.UsageError(str(err)) from None
    results_md = _markdown_target(write_docs, results_md, "ablation.md")
    result = run_lanes(
        Console(),
        out,
        lambda: run_ablation(
            out,
            seed_list,
            tests,
            workers,
            not no_progress,
            trials_per_task,
            overrides,
            allow_code_change,
            executor,
            address,
        ),
    )
    if results_md is not None:
        Path(results_md).write_text(
            "> This file is generated by `terl ablate`; do not edit it "
            "by hand.\n\n" + result["markdown"]
        )
    Console().print(result["markdown"])
    Console().print(f"written: {result['path']}" + (f", {results_md}" if results_md else ""))


@main.command(epilog=_fields_epilog())
@click.argument("experiment", required=False, type=click.Choice(sorted(PROTOCOLS)))
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False),
    help="TOML config to sweep around instead of a protocol's (e.g. a `gym` plant: "
    "examples/reacher_gym.toml)",
)
@click.option(
    "--grid",
    "grid",
    multiple=True,
    metavar="KEY=V1,V2,...",
    help="a config field and its values; several --grid options sweep their "
    "Cartesian product (repeatable), e.g. --grid agent.zeta=3,6,12",
)
@click.option(
    "--grid-file",
    type=click.Path(dir_okay=False),
    help="TOML file of named variants ([variants.NAME] tables of fields, optional "
    "preset and description; optional top-level baseline), for grids that are "
    "not products, e.g. terl/studies/ablation.toml",
)
@click.option("--seeds", help="N, A-B or A,B,... [default: 10]")
@click.option(
    "--models",
    help=f"comma-separated subset of {','.join(LANE_MODELS)} [default: the experiment's]",
)
@click.option(
    "--preset",
    type=click.Choice(sorted(PRESETS)),
    help="the preset of every variant (a grid-file variant may set its own) "
    "[default: reproduce, or the --config file's agent fields]",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="override a config field in every variant (before the variant's fields)",
)
@targets_option()
@trials_option("N learning trials per task instead of the protocol's (interleaved: N x tasks)")
@click.option(
    "--baseline",
    help="the variant the others are compared with (probability of "
    "improvement) [default: the grid file's, else the first]",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="sweep directory [default: runs/sweep-EXPERIMENT-HASH]; rerunning the same "
    "sweep into it resumes, a sweep with more variants extends it",
)
@workers_option
@executor_option
@address_option
@no_progress_option
@allow_code_change_option
def sweep(
    experiment,
    config_file,
    grid,
    grid_file,
    seeds,
    models,
    preset,
    overrides,
    target_set,
    trials_per_task,
    baseline,
    out,
    workers,
    executor,
    address,
    no_progress,
    allow_code_change,
):
    """Run a grid of config variants of one experiment, resumably, and summarise it.

    Writes OUT/sweep.toml, OUT/variants/NAME/ (one run directory per variant),
    OUT/sweep.parquet (every lane, a column per swept field) and OUT/summary.md,
    summary.json, summary.png, profile.png (heatmap.png when two fields are swept): per
    variant and model, the second-task first-50 reaching time, forgetting and overall
    reaching time as IQM with 95% stratified-bootstrap intervals, the probability of
    improvement over the baseline variant and performance profiles (rliable).  A lane
    that fails is reported with its variant and seed; the others go on, and the exit
    status is 1.
    """
    from .experiments.runner import check_executor
    from .studies.sweep import make_sweep, run_sweeps

    console = Console()
    try:
        if experiment is None and config_file is None:
            raise ConfigError(f"give an EXPERIMENT ({', '.join(PROTOCOLS)}) or --config FILE")
        plan = make_sweep(
            experiment,
            grid,
            grid_file,
            preset,
            parse_seeds(seeds) if seeds else None,
            parse_choices(models, "--models", LANE_MODELS),
            trials_per_task,
            (*target_overrides(target_set), *overrides),
            baseline,
            config_file,
        )
        check_executor(executor, address)
    except ConfigError as err:
        raise click.UsageError(str(err)) from None
    digest = hashlib.sha256(plan.to_toml().encode()).hexdigest()[:8]
    out = Path(out) if out else Path("runs") / f"sweep-{plan.experiment}-{digest}"
    console.print(
        f"[bold]sweep {plan.experiment}[/] {len(plan.variants)} variants x "
        f"{len(next(iter(plan.configs().values())).experiment.seeds)} seeds, "
        f"executor {executor} -> {out}"
    )
    run_lanes(
        console,
        out,
        lambda: run_sweeps(
            [(plan, out)], workers, not no_progress, executor, address, allow_code_change
        ),
    )
    _print_sweep_summary(console, out)


def _print_sweep_summary(console, out: Path) -> None:
    summary = out / "summary.md"
    if summary.exists():
        console.print(summary.read_text(), markup=False)
    console.print(
        f"written: {out / 'sweep.parquet'}, {summary}, {out / 'summary.png'}, "
        f"{out / 'profile.png'}"
        + (f", {out / 'heatmap.png'}" if (out / "heatmap.png").exists() else "")
    )


def _sweep_results_md(out: Path, results_md: str) -> str:
    """``--results-md`` of a sweep: its variants' Continual World tables (a Meta-World sweep's;
    another sweep is a usage error, before anything is written)."""
    from .analysis.report import sweep_continual_markdown
    from .studies.sweep import SWEEP_FILE, Sweep, sweep_tables, variant_dir

    sweep = Sweep.from_toml(out / SWEEP_FILE)
    configs = sweep.configs()
    if any(config.experiment.plant != "metaworld" for config in configs.values()):
        raise click.UsageError(
            f"--results-md writes the Continual World tables of a metaworld run or sweep; "
            f"{out} is a sweep of {sweep.experiment!r}"
        )
    finished = sweep_tables(out, sweep)
    variants = [
        (v.name, _variant_setting(v), variant_dir(out, v.name), finished[v.name])
        for v in sweep.variants
        if v.name in finished
    ]
    Path(results_md).write_text(sweep_continual_markdown(sweep.experiment, variants))
    return results_md


def _variant_setting(variant) -> str:
    """What a sweep variant is, for a table's legend: its description and its fields."""
    fields = ", ".join(f"`{a}`" for a in variant.assignments()) or "the sweep's settings"
    return f"{variant.description} ({fields})" if variant.description else fields


@main.command(name="report")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("more_runs", nargs=-1, type=click.Path(exists=True, file_okay=False))
@click.option(
    "--window",
    default=10,
    show_default=True,
    type=click.IntRange(min=1),
    help="smoothing window of the learning curves [trials]",
)
@click.option(
    "--results-md",
    type=click.Path(dir_okay=False),
    help="also write a Meta-World run's Continual World tables (continual.md) here; for a "
    "Meta-World sweep, every variant's in one file",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="with several run directories: where their joint tables and figures go",
)
def report_command(run_dir, more_runs, window, results_md, out):
    """Re-draw the tables and figures of a stored run or sweep (nothing is re-run).

    Several RUN_DIRs of one protocol, whose configs differ only in their models and seeds
    (say SAC lanes run apart from TERL's), are reported together into --out."""
    from .analysis.report import report

    console = Console()
    if more_runs and out is None:
        raise click.UsageError("several run directories are reported into --out DIR: name one")
    if not more_runs and out is not None:
        raise click.UsageError("--out is for several run directories; one is reported in place")
    if (Path(run_dir) / "sweep.toml").exists():
        if more_runs:
            raise click.UsageError(f"{run_dir} is a sweep: report it alone")
        from .studies.sweep import write_sweep_outputs

        try:
            written = _sweep_results_md(Path(run_dir), results_md) if results_md else None
            write_sweep_outputs(Path(run_dir))
        except (FileNotFoundError, ConfigError) as err:  # no finished lane, a damaged file
            raise click.UsageError(str(err)) from None
        _print_sweep_summary(console, Path(run_dir))
        if written:
            console.print(f"written: {written}")
        return
    try:
        paths = report(run_dir, console, window, more=more_runs, out=out)
    except (FileNotFoundError, ConfigError) as err:  # no lane, a damaged lane file
        raise click.UsageError(str(err)) from None
    if results_md:
        if "continual_md" not in paths:
            raise click.UsageError(
                f"--results-md writes the Continual World tables of a metaworld run; "
                f"{run_dir} is not one"
            )
        Path(results_md).write_text(paths["continual_md"].read_text())
        paths["results_md"] = Path(results_md)
    console.print(f"written: {', '.join(str(p) for p in paths.values())}")


@main.command(name="inspect")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--model", default="TERL", show_default=True, type=click.Choice(MODELS))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option("--task", required=True, help="task name, e.g. E")
@click.option(
    "--every",
    default=25,
    show_default=True,
    type=click.IntRange(min=1),
    help="trials per printed row",
)
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False),
    help="figure file [default: RUN_DIR/inspect/MODEL_seedN_TASK.png]",
)
@click.option("--no-plot", is_flag=True, help="print only")
def inspect_command(run_dir, model, seed, task, every, plot_path, no_plot):
    """One lane's gating over one task: priors, frozen experts (and for which task),
    learning experts, copies and reaching time, from the stored lane file."""
    from .analysis.history import load_history, plot_history, print_history

    console = Console()
    try:
        check_path_part(task, "--task")  # it names the figure's file
        history = load_history(run_dir, model, seed, task)
    except (FileNotFoundError, ValueError) as err:
        raise click.UsageError(str(err)) from None
    print_history(history, console, every)
    if not no_plot:
        path = (
            Path(plot_path)
            if plot_path
            else Path(run_dir) / "inspect" / f"{model}_seed{seed}_{task}.png"
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        console.print(f"figure: {plot_history(history, path)}")


@main.command(name="config")
@click.argument("experiment", type=click.Choice(sorted(PROTOCOLS)), default="similar")
@click.option(
    "--preset", type=click.Choice(sorted(PRESETS)), default="reproduce", show_default=True
)
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
def config_command(experiment, preset, overrides):
    """Print the full TOML config of an experiment (a starting point for --config)."""
    try:
        click.echo(make_config(experiment, preset=preset, overrides=overrides).to_toml())
    except ConfigError as err:
        raise click.UsageError(str(err)) from None


if __name__ == "__main__":
    main()

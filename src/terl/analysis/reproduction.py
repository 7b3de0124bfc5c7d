"""The self-contained report of `terl reproduce`: report.md, report.html, verdicts.json,
claims.json, figures."""

from __future__ import annotations

import base64
import contextlib
import json
import multiprocessing as mp
import platform
import re
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numba
import numpy as np
import pyarrow as pa
from markdown_it import MarkdownIt

from .._version import __version__
from ..config import Config
from ..experiments.store import git_revision, now
from . import paper_figures as P
from .claims import (
    all_claims,
    claims_markdown,
    first_task_gains,
    icub_claims,
    interleaved_claims,
    six_task_claims,
    solved_at,
    variance_claim,
)
from .evidence import (
    evidence_markdown,
    evidence_rows,
    interleaved_sharing,
    pooled_tables,
    trap_share,
)
from .metrics import task_metrics
from .summary import curves
from .verdicts import table1

FIGURES = {
    "fig3": "Fig. 3 — reaching time in the three sequential tests",
    "fig4": "Fig. 4 — forgetting: the first task before / after the second",
    "fig5": "Fig. 5 — the three highest actor priors after each task (TERL, seed 0)",
    "fig7": "Fig. 7 — arm, expert postures (numbered), MIX and GHOST early in training",
    "fig8": "Fig. 8 — six tasks learned in sequence",
    "fig9": "Fig. 9 — six tasks: overall performance",
    "fig10": "Fig. 10 — six tasks interleaved",
    "fig11": "Fig. 11 — the iCub scene: obstacle A (red), targets B (green), C (blue)",
    "fig12": "Fig. 12 — iCub: reward per trial (100-trial mean)",
    "fig13": "Fig. 13 — iCub: reaching time per trial (100-trial mean)",
    "fig14": "Fig. 14 — iCub: hand trajectories of trained lanes (frozen trials; TERL and EXP seed 0 in a full run)",
}


def _ci(row, name, digits=0):
    if name not in row or row[name] is None or row[name] != row[name]:
        return "—"
    fmt = f"{{:.{digits}f}}"
    return (
        f"{fmt.format(row[name])} [{fmt.format(row[name + '_low'])}, "
        f"{fmt.format(row[name + '_high'])}]"
    )


def metrics_markdown(name: str, table: pa.Table, timeout: int) -> str:
    rows = task_metrics(table, timeout)
    lines = [
        f"### {name}",
        "",
        "| model | block | task | first 50 | last 50 | AUC | jumpstart vs EXP | "
        "forward transfer vs EXP | forgetting |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['block'] + 1} | {r['task']} | {_ci(r, 'first50')} | "
            f"{_ci(r, 'last50')} | {_ci(r, 'auc', 3)} | {_ci(r, 'jumpstart')} | "
            f"{_ci(r, 'forward_transfer', 3)} | {_ci(r, 'forgetting', 3)} |"
        )
    return "\n".join(lines) + "\n"


def match_mark(cell: dict) -> str:
    """✓ / ✗, or — for a cell that holds by definition (EXP's learning speed)."""
    return "—" if cell["match"] is None else "✓" if cell["match"] else "✗"


def verdicts_markdown(cells: list[dict]) -> str:
    lines = [
        "| test | model | criterion | ours | paper | | statistic | p |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        stat = "—" if c["t"] is None else f"t = {c['t']:.2f}"
        p = "—" if c["p_value"] is None else f"{c['p_value']:.3g}"
        values = ", ".join(
            f"{k.replace('_mean', '')} {v:.3g}" for k, v in c.items() if k.endswith("_mean")
        )
        lines.append(
            f"| {c['test']} | {c['model']} | {c['criterion']} | **{c['ours']}** | "
            f"{c['paper']} | {match_mark(c)} | {stat} ({values}) | {p} |"
        )
    tested = [c for c in cells if c["match"] is not None]
    lines.append("")
    lines.append(
        f"{sum(c['match'] for c in tested)} of {len(tested)} tested cells match the "
        f"paper's Table 1 (— : EXP's learning speed is the from-scratch reference, N by "
        f"definition, not a test)."
    )
    return "\n".join(lines) + "\n"


def overall_markdown(table: pa.Table) -> str:
    rows = P.overall_performance(table)
    lines = [
        "| model | sum over tasks of reaching time [steps] (95% CI) | mean per trial |",
        "|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['total_steps']:.0f} [{r['total_steps_low']:.0f}, "
            f"{r['total_steps_high']:.0f}] | {r['mean_steps']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def icub_markdown(table: pa.Table) -> str:
    """Mean reward per trial over the first and last 500 trials of B and C, per model."""
    from .stats import bootstrap_interval

    lines = [
        "| model | task | first 500: mean reward (95% CI) | last 500 | first 500: reaching time |",
        "|---|---|---|---|---|",
    ]
    rewards, steps = curves(table, value="reward"), curves(table)
    for (model, block, task), values in rewards.items():
        first, low, high = bootstrap_interval(values[:, :500].mean(axis=1))
        last = values[:, -500:].mean()
        lines.append(
            f"| {model} | {task} | {first:.3f} [{low:.3f}, {high:.3f}] | {last:.3f} | "
            f"{steps[(model, block, task)][:, :500].mean():.0f} |"
        )
    return "\n".join(lines) + "\n"


def icub_scene_markdown(table: pa.Table, config: Config) -> str:
    """The scene's properties 1-4 (issue 9), measured on the scene of ``config`` and on
    EXP's lanes of ``table``, and the per-seed outcomes of the transfer claim."""
    from .icub_scene import icub_movement_steps, move_dynamics, scene_geometry
    from .movement import planar_movement_steps, scaled_exploitation_steps
    from .stats import welch

    g, d = scene_geometry(config), move_dynamics(config)
    planar = Config()  # the planar arm and Table 2's M
    planar_steps, icub_steps = planar_movement_steps(planar), icub_movement_steps(config)
    planar_m = planar.agent.exploitation_steps
    rewards = curves(table, value="reward")
    outcomes = curves(table, value="outcome")
    lines = ["| property | measurement |", "|---|---|"]
    for (model, block, task), values in rewards.items():
        if model != "EXP":
            continue
        first = outcomes[(model, block, task)][:, :100]
        lines.append(
            f"| 1. obstacle in the way ({task}) | EXP's first 100 trials: mean reward "
            f"{values[:, :100].mean():+.2f} (per seed {values[:, :100].mean(axis=1).min():+.2f}"
            f" to {values[:, :100].mean(axis=1).max():+.2f}); "
            f"{(first == 'obstacle').mean():.0%} end on A, {(first == 'target').mean():.0%} "
            f"on {task}; the PD move straight to {task}'s touch posture "
            f"{np.round(g[f'posture_{task}'], 1).tolist()} deg touches "
            f"{g[f'direct_{task}'] or 'nothing'} first |"
        )
    lines += [
        f"| 2. distinct targets | \\|B − C\\| = {100 * g['bc_distance_m']:.1f} cm "
        f"({'a posture can touch both' if g['touch_both_possible'] else 'no posture touches both'}); "
        f"the shortest A-free path to B keeps {100 * g['detour_B_clearance_m']:.1f} cm from "
        f"C's touch zone, to C {100 * g['detour_C_clearance_m']:.1f} cm from B's |",
        f"| 2. similar mapping | joint distance from B's touch posture to the nearest touch "
        f"posture of C: {g['joint_distance_deg']:.0f} deg |",
    ]
    for (model, _block, task), values in rewards.items():
        at = solved_at(values)
        solved = [a for a in at if a is not None]
        lines.append(
            f"| 3. difficulty ({model}, {task}) | 100-trial mean reward first > 0.8 at "
            f"trial {', '.join('never' if a is None else str(a) for a in at)} "
            f"(median {np.median(solved) if solved else float('nan'):.0f}; "
            f"{len(solved)} of {len(at)} seeds) |"
        )
    lines += [
        f"| 4. dynamics | move from the start posture to the action box centre: peak hand "
        f"speed {d['peak_hand_speed_m_s']:.2f} m/s, within 1 cm of its end after "
        f"{d['settle_1cm_s']:.2f} s (gains {list(config.icub.kp)} N m/rad, critically "
        f"damped) |",
        f"| 4. movement time | a move from the start posture with a random constant "
        f"action: median {icub_steps:.0f} steps to within 1 cm of its end (the planar "
        f"arm's from a random posture: {planar_steps:.0f}); the exploitation phase "
        f"M = {config.agent.exploitation_steps} (Table 2's {planar_m} × {icub_steps:.0f} / "
        f"{planar_steps:.0f} = "
        f"{scaled_exploitation_steps(planar_m, planar_steps, icub_steps)}, "
        f"docs/decisions.md D72) |",
    ]
    parts = ["### Scene properties", "", "\n".join(lines), ""]
    c_first = {m: v[:, :500].mean(axis=1) for (m, b, t), v in rewards.items() if t == "C"}
    if {"TERL", "EXP"} <= set(c_first):
        t, p_value = welch(c_first["TERL"], c_first["EXP"])
        parts += [
            f"TERL vs EXP, mean reward over the first 500 trials of C: "
            f"{c_first['TERL'].mean():.3f} vs {c_first['EXP'].mean():.3f}, Welch t = "
            f"{t:.2f}, p = {p_value:.3g}.",
            "",
        ]
    before, after = curves(table, "before", "reward"), curves(table, "after", "reward")
    seeds = sorted(set(np.asarray(table.column("seed")).tolist()))
    head = ["seed"]
    cols = []
    for (m, _b, t), v in rewards.items():
        head += [f"{m} {t} first 500", f"{m} {t} last 500"]
        cols += [v[:, :500].mean(axis=1), v[:, -500:].mean(axis=1)]
    for (m, _b, t), v in after.items():
        ref = before.get((m, 0, t))
        if ref is not None:
            head += [f"{m} {t} frozen before → after"]
            cols.append([f"{x:.2f} → {y:.2f}" for x, y in zip(ref.mean(axis=1), v.mean(axis=1))])
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, seed in enumerate(seeds):
        rows.append(
            "| "
            + " | ".join(
                [str(seed)] + [c[i] if isinstance(c[i], str) else f"{c[i]:.3f}" for c in cols]
            )
            + " |"
        )
    parts += ["### Per seed", "", "\n".join(rows), ""]
    return "\n".join(parts)


def snapshot_config(configs: dict[str, Config]) -> Config | None:
    """The config Fig. 7 and the reaching GIF train their lanes with (a planar test's)."""
    planar = {name: c for name, c in configs.items() if c.experiment.plant == "planar"}
    return planar.get("similar") or next(iter(planar.values()), None)


def snapshot_figures(config_dict: dict, out: str) -> dict:
    """Fig. 7 and the reaching GIF, which train lanes of their own from the config alone
    (a worker's entry point: arguments and result pickle)."""
    config, out = Config.from_dict(config_dict), Path(out)
    return {
        "fig7": P.fig7(config, out / "fig7.png"),
        "gif": P.reaching_gif(config, out / "reaching.gif"),
    }


def draw_figures(
    out: Path, tables: dict[str, pa.Table], configs: dict[str, Config], run_dirs: dict[str, Path]
) -> dict:
    """Write every figure of the tables that the present experiments allow (all but
    :func:`snapshot_figures`); return {name: path}."""
    paths = {}
    if "icub" in tables:
        paths.update(icub_figures(out, tables["icub"], configs["icub"], run_dirs["icub"]))
    if any(t in tables for t in P.SEQUENTIAL):
        paths["fig3"] = P.fig3(tables, out / "fig3.png")
        paths["fig4"] = P.fig4(tables, out / "fig4.png")
        paths["fig5"] = P.fig5(tables, out / "fig5.png")
    if "six-tasks" in tables:
        paths["fig8"] = P.fig8(tables["six-tasks"], out / "fig8.png")
        paths["fig9"] = P.fig9(tables["six-tasks"], out / "fig9.png")
    if "interleaved" in tables:
        paths["fig10"] = P.fig10(tables["interleaved"], out / "fig10.png")
    return paths


def icub_figures(out: Path, table: pa.Table, config: Config, run_dir: Path) -> dict:
    """Figs. 11-14 of the 3D experiment (Fig. 11 only where a GL backend works)."""
    paths = {
        "fig12": P.fig12(table, out / "fig12.png"),
        "fig13": P.fig13(table, out / "fig13.png"),
        "fig14": P.fig14(config, run_dir, out / "fig14.png"),
        "fig11": P.fig11(config, out / "fig11.png"),
    }
    return {name: path for name, path in paths.items() if path is not None}


def run_seeds(configs: dict[str, Config]) -> list[int]:
    """Every seed the experiments of ``configs`` ran, ascending (the report's main set)."""
    return sorted({s for c in configs.values() for s in c.experiment.seeds})


def seeds_title(seeds) -> str:
    seeds = list(seeds)
    return (
        f"{seeds[0]}–{seeds[-1]}"
        if seeds == list(range(seeds[0], seeds[-1] + 1))
        else ", ".join(map(str, seeds))
    )


def holdout_markdown(holdout: dict) -> str:
    """A held-out seed set's Table 1 and claims (seeds never used to choose a default)."""
    parts = [
        f"## Held-out seeds {seeds_title(holdout['seeds'])}",
        "",
        "The same experiments and preset on seeds that were never used to choose a "
        "default (docs/decisions.md, D39, D75): Table 1 and the claims, by the same rules.",
        "",
    ]
    if holdout["cells"]:
        parts += ["### Table 1", "", verdicts_markdown(holdout["cells"]), ""]
    parts += ["### Claims", "", claims_markdown(holdout["claims"]), ""]
    if holdout["icub_claims"]:
        parts += ["### iCub claims", "", claims_markdown(holdout["icub_claims"]), ""]
    return "\n".join(parts)


def compared_claims(tables: dict[str, pa.Table]) -> list[dict]:
    """The six-task and interleaved claims of ``tables`` (another target set)."""
    out = []
    if "six-tasks" in tables:
        out += [
            *six_task_claims(tables["six-tasks"]),
            variance_claim(tables["six-tasks"], "six_tasks"),
        ]
    if "interleaved" in tables:
        out += [
            *interleaved_claims(tables["interleaved"]),
            variance_claim(tables["interleaved"], "interleaved"),
        ]
    return [c for c in out if c is not None]


def _verdict(c: dict | None) -> str:
    if c is None:
        return "—"
    p = "" if c.get("p_value") is None else f", p = {c['p_value']:.2g}"
    values = c.get("values", {})
    means = " vs ".join(
        f"{v['mean']:.1f}" for v in values.values() if isinstance(v, dict) and "low" in v
    )
    return f"{'✓' if c['holds'] else '✗'} {means}{p}".strip()


def compared_markdown(claims: list[dict], other: list[dict], targets: str) -> str:
    """The six-task and interleaved claims on the default targets (D74) and on ``targets``,
    side by side."""
    mine = {c["claim"]: c for c in claims}
    lines = [f"| claim | six-transfer (D74, the default) | {targets} |", "|---|---|---|"]
    for c in other:
        lines.append(f"| {c['claim']} | {_verdict(mine.get(c['claim']))} | {_verdict(c)} |")
    held = sum(c["holds"] for c in other)
    mine_held = sum(mine[c["claim"]]["holds"] for c in other if c["claim"] in mine)
    lines += [
        "",
        f"{mine_held} of {len(other)} hold on six-transfer, {held} on {targets} "
        f"(means of the compared models, the first one's first).",
    ]
    return "\n".join(lines) + "\n"


def across_seed_sets_markdown(sets: dict[str, list[dict]]) -> str:
    """Every claim's verdict on each seed set, one column per set."""
    names = list(dict.fromkeys(c["claim"] for claims in sets.values() for c in claims))
    verdicts = {label: {c["claim"]: c["holds"] for c in claims} for label, claims in sets.items()}
    lines = [
        "| claim | " + " | ".join(f"seeds {label}" for label in sets) + " |",
        "|---|" + "---|" * len(sets),
    ]
    for name in names:
        marks = [
            "—" if name not in verdicts[label] else "✓" if verdicts[label][name] else "✗"
            for label in sets
        ]
        lines.append(f"| {name} | " + " | ".join(marks) + " |")
    lines.append(
        "| **held** | "
        + " | ".join(f"**{sum(v.values())} of {len(v)}**" for v in verdicts.values())
        + " |"
    )
    return "\n".join(lines) + "\n"


def first_task_markdown(rows: list[dict], figure: str | None) -> str:
    """TERL's first-task gain over EXP and SIM against ``agent.actor_bias_init``."""

    def ci(g):
        return f"{g['mean']:+.1f} [{g['low']:+.1f}, {g['high']:+.1f}]"

    lines = [
        "| test (first task) | actor_bias_init | TERL | EXP | SIM | gain vs EXP | gain vs SIM |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['test']} ({r['task']}) | {r['actor_bias_init']} | {r['TERL']:.0f} | "
            f"{r['EXP']:.0f} | {r['SIM']:.0f} | {ci(r['gain_vs_EXP'])} | "
            f"{ci(r['gain_vs_SIM'])} |"
        )
    parts = [
        "First-50 mean reaching time of the first task alone (50 trials, 30 experts), "
        "and TERL's gain = baseline − TERL, mean [95% t interval] over seeds. The paper "
        'explains the first-task advantage by "the initial (small) scattering of the '
        'actor experts"; `actor_bias_init` sets that scattering for TERL (and the '
        "initial bias of SIM's and EXP's one expert).",
        "",
        "\n".join(lines),
        "",
    ]
    if figure:
        parts += [f"![first-task gain against actor_bias_init]({figure})", ""]
    return "\n".join(parts)


def first_task_figure(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True)
    for ax, baseline in zip(axes, ("EXP", "SIM")):
        for test in dict.fromkeys(r["test"] for r in rows):
            mine = [r for r in rows if r["test"] == test]
            x = [r["actor_bias_init"] for r in mine]
            g = [r[f"gain_vs_{baseline}"] for r in mine]
            ax.errorbar(
                x,
                [v["mean"] for v in g],
                yerr=[[v["mean"] - v["low"] for v in g], [v["high"] - v["mean"] for v in g]],
                marker="o",
                capsize=3,
                label=f"{test} ({mine[0]['task']})",
            )
        ax.axhline(0, color="grey", lw=0.8)
        ax.set_xlabel("actor_bias_init")
        ax.set_title(f"TERL's first-task gain over {baseline}")
    axes[0].set_ylabel("baseline − TERL, first 50 trials [steps]")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def build_markdown(
    tables,
    configs,
    cells,
    paths,
    command,
    title_note="",
    claims=(),
    holdouts=(),
    compared=None,
    first_task=(),
    main_icub_claims=(),
    evidence=(),
    pooled_label="",
) -> str:
    seeds = run_seeds(configs)
    parts = [
        f"# TERL: reproduction of the paper's evaluation{title_note}",
        "",
        f"- command: `{command}`",
        f"- generated: {now()}; terl {__version__}, git {git_revision()}, "
        f"Python {platform.python_version()}, NumPy {np.__version__}, Numba {numba.__version__}",
        f"- seeds: {', '.join(map(str, seeds))}; preset: "
        f"{', '.join(sorted({c.preset for c in configs.values()}))}",
        f"- experiments: {', '.join(tables)}",
        "",
        "## Table 1 — verdicts",
        "",
        "Learning speed: second task, first 50 trials' reaching time (icub: first 500 "
        "trials' reward), Welch t-test against EXP (α = 0.05): "
        "G faster, N not different, B slower (EXP: N by definition). Forgetting: first "
        "task's frozen trials after vs before the second task, paired t-test: B if "
        "significantly worse, else G.",
        "",
        verdicts_markdown(cells) if cells else "(no sequential test in this run)",
        "",
    ]
    if claims:
        parts += [
            "## Claims of Secs. 3.2–3.4",
            "",
            "Each qualitative claim of the paper, its statistic over seeds and whether it "
            "holds (`claims.json` has every value per seed).",
            "",
            claims_markdown(claims),
            "",
        ]
    if compared and compared.get("claims"):
        parts += [
            f"### Six tasks and interleaved on the text-read targets ({compared['targets']})",
            "",
            "The same claims on the six targets read from the text (before D74), same "
            "seeds and preset.",
            "",
            compared_markdown(claims, compared["claims"], compared["targets"]),
            "",
        ]
    if first_task:
        parts += [
            "### The first task against the initial spread of the actor biases",
            "",
            first_task_markdown(
                first_task, paths["first_task"].name if "first_task" in paths else None
            ),
            "",
        ]
    if main_icub_claims:
        parts += ["### iCub claims (Sec. 3.5)", "", claims_markdown(main_icub_claims), ""]
    if holdouts:
        seeds_main = seeds_title(seeds)
        parts += [
            "## Claims on every seed set",
            "",
            "Each claim's verdict on the seeds the defaults were chosen on and on each "
            "held-out set (2D claims, then the iCub's).",
            "",
            across_seed_sets_markdown(
                {
                    seeds_main: list(claims),
                    **{seeds_title(h["seeds"]): h["claims"] for h in holdouts},
                }
            ),
            "",
        ]
        if main_icub_claims:
            parts += [
                across_seed_sets_markdown(
                    {
                        seeds_main: list(main_icub_claims),
                        **{seeds_title(h["seeds"]): h["icub_claims"] for h in holdouts},
                    }
                ),
                "",
            ]
        if evidence:
            parts += [
                "### Why a claim fails",
                "",
                "Every claim that fails on at least one seed set: its effect on each set "
                "(a comparison: the first model's mean minus the other's, with its Welch 95% "
                "interval; an expert-use claim: the seeds showing the pattern), the same "
                "claim judged on every set's lanes pooled, and what the pooled data say "
                "about the failure. The chance that one set passes is computed as if the "
                "pooled estimates were the truth (docs/decisions.md D94); the verdicts stay "
                "per set.",
                "",
                evidence_markdown(list(evidence), pooled_label),
                "",
            ]
        parts += [holdout_markdown(h) for h in holdouts]
    if "six-tasks" in tables:
        parts += [
            "## Six tasks — overall performance (Fig. 9)",
            "",
            overall_markdown(tables["six-tasks"]),
            "",
        ]
    if "icub" in tables:
        parts += [
            "## iCub — reward over the first 500 trials of each task",
            "",
            icub_markdown(tables["icub"]),
            "",
            icub_scene_markdown(tables["icub"], configs["icub"]),
            "",
        ]
    parts += ["## Figures", ""]
    for name, caption in FIGURES.items():
        if name in paths:
            parts += [f"### {caption}", "", f"![{caption}]({paths[name].name})", ""]
    if "gif" in paths:
        parts += [
            "### A trained TERL reaching (frozen trial)",
            "",
            f"![TERL reaching]({paths['gif'].name})",
            "",
        ]
    parts += [
        "## Metrics per task",
        "",
        "Mean over seeds [95% BCa bootstrap CI]. Reaching times in steps; AUC, forward "
        "transfer and forgetting on the normalised performance 1 − steps/timeout "
        "(Continual World's definitions; forgetting = before − after, at the end of the "
        "sequence). Jumpstart = EXP's first-10 mean − the model's.",
        "",
    ]
    for name, table in tables.items():
        parts.append(metrics_markdown(name, table, configs[name].timeout))
    parts += ["## Configurations", ""]
    for name, config in configs.items():
        parts += [
            f"<details><summary>{name}</summary>",
            "",
            "```toml",
            config.to_toml(),
            "```",
            "",
            "</details>",
            "",
        ]
    return "\n".join(parts)


def to_html(markdown: str, folder: Path) -> str:
    """HTML with every referenced image embedded (the file opens anywhere)."""
    body = MarkdownIt("commonmark", {"html": True}).enable("table").render(markdown)

    def embed(match):
        path = folder / match.group(1)
        if not path.exists():
            return match.group(0)
        mime = "image/gif" if path.suffix == ".gif" else "image/png"
        return f'src="data:{mime};base64,{base64.b64encode(path.read_bytes()).decode()}"'

    body = re.sub(r'src="([^"/:]+\.(?:png|gif))"', embed, body)
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;"
        "padding:2px 6px}img{max-width:100%}code{background:#f4f4f4}"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>TERL reproduction</title>"
        f"<style>{style}</style></head><body>{body}</body></html>"
    )


@contextlib.contextmanager
def _beside(function, config: Config | None, out: Path):
    """Run ``function(config_dict, out)`` in a second process while the caller goes on, where
    this machine has a second core (else in this process, when asked); yields a callable
    that returns its result ({} without a config)."""
    from ..experiments.runner import default_workers

    if config is None:
        yield dict
    elif default_workers() < 2:
        yield lambda: function(config.to_dict(), str(out))
    else:
        with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
            future = pool.submit(function, config.to_dict(), str(out))
            yield future.result


def claims_evidence(tables, configs, claims, main_icub, judged, gains) -> tuple[list, str]:
    """:func:`terl.analysis.evidence.evidence_rows` over the main seeds and every held-out
    set, with the claims judged on all of their lanes pooled; and the pooled column's
    label."""
    seeds = run_seeds(configs)
    pooled = pooled_tables([tables, *(h["tables"] for h in judged)])
    pooled_claims = all_claims(pooled)
    trap = None
    if "icub" in pooled:
        pooled_claims += icub_claims(pooled["icub"])
        trap = {m: trap_share(pooled["icub"], m) for m in ("TERL", "EXP")}
    sharing = interleaved_sharing(pooled["interleaved"]) if "interleaved" in pooled else None
    sets = {
        seeds_title(seeds): [*claims, *main_icub],
        **{seeds_title(h["seeds"]): [*h["claims"], *h["icub_claims"]] for h in judged},
    }
    n_pooled = len(seeds) + sum(len(h["seeds"]) for h in judged)
    rows = evidence_rows(sets, pooled_claims, len(seeds), gains, trap, sharing)
    return rows, f"all {n_pooled} seeds pooled"


def holdout_label(seeds) -> str:
    """A held-out seed set's name: ``10-19`` for a range, else the seeds joined by commas."""
    seeds = list(seeds)
    if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 1:
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


def write_reproduction_report(
    out: Path,
    tables: dict[str, pa.Table],
    configs: dict[str, Config],
    command: str,
    run_dirs: dict[str, Path],
    holdouts=(),
    compared: dict | None = None,
    first_task: dict | None = None,
) -> dict:
    """Write report.md, report.html, verdicts.json, claims.json and the figures into ``out``.
    ``holdouts``: a list of {"seeds", "tables"}, each also written as
    verdicts_holdout_LABEL.json and claims_holdout_LABEL.json, and every claim failing on a
    set in evidence.json (:func:`claims_evidence`); ``compared``: {"targets",
    "tables"} of the six-task and interleaved tests on another target set
    (claims_TARGETS.json); ``first_task``: {(test, actor_bias_init): table} of the first
    task alone (first_task.json, first_task.png)."""

    out.mkdir(parents=True, exist_ok=True)
    with _beside(snapshot_figures, snapshot_config(configs), out) as snapshots:
        cells = table1(tables)
        claims = all_claims(tables)
        paths = draw_figures(out, tables, configs, run_dirs)
        paths.update(snapshots())
    main_icub = icub_claims(tables["icub"]) if "icub" in tables else []
    (out / "verdicts.json").write_text(json.dumps(cells, indent=2))
    (out / "claims.json").write_text(json.dumps([*claims, *main_icub], indent=2))
    judged = []
    for holdout in holdouts:
        h = {
            **holdout,
            "cells": table1(holdout["tables"]),
            "claims": all_claims(holdout["tables"]),
            "icub_claims": icub_claims(holdout["tables"]["icub"])
            if "icub" in holdout["tables"]
            else [],
        }
        label = holdout_label(h["seeds"])
        (out / f"verdicts_holdout_{label}.json").write_text(json.dumps(h["cells"], indent=2))
        (out / f"claims_holdout_{label}.json").write_text(
            json.dumps([*h["claims"], *h["icub_claims"]], indent=2)
        )
        judged.append(h)
    if compared and compared["tables"]:
        compared = {**compared, "claims": compared_claims(compared["tables"])}
        (out / f"claims_{compared['targets']}.json").write_text(
            json.dumps(compared["claims"], indent=2)
        )
    gains = first_task_gains(first_task) if first_task else []
    if gains:
        (out / "first_task.json").write_text(json.dumps(gains, indent=2))
        paths["first_task"] = first_task_figure(gains, out / "first_task.png")
    evidence, pooled_label = [], ""
    if judged:
        evidence, pooled_label = claims_evidence(tables, configs, claims, main_icub, judged, gains)
        (out / "evidence.json").write_text(json.dumps(evidence, indent=2))
    markdown = build_markdown(
        tables,
        configs,
        cells,
        paths,
        command,
        claims=claims,
        holdouts=judged,
        compared=compared,
        first_task=gains,
        main_icub_claims=main_icub,
        evidence=evidence,
        pooled_label=pooled_label,
    )
    (out / "report.md").write_text(markdown)
    (out / "report.html").write_text(to_html(markdown, out))
    return {
        "report": out / "report.md",
        "html": out / "report.html",
        "verdicts": out / "verdicts.json",
        "claims": out / "claims.json",
        "cells": cells,
        "claim_list": claims,
        "icub_claim_list": main_icub,
        "holdouts": judged,
        "markdown": markdown,
        **paths,
    }

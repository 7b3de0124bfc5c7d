"""The paper's qualitative claims of Secs. 3.2-3.4, each checked on our data.

Every claim has the paper's words (a short quote and its section), the statistic
behind it (per-seed values, means with 95% t intervals, a test and its p-value)
and a verdict.  One rule for every comparison claim ("model X is better than Y"):
it holds when X's mean reaching time over seeds is lower than Y's **and** Welch's
t-test rejects equality at alpha = 0.05 (:func:`comparison`).  Expert-use claims
of Fig. 5 count the seeds that show the pattern, with a one-sided binomial test
against the chance of the pattern under a uniformly random choice of expert
(:func:`expert_use`); they hold when most seeds show it and the test rejects
chance.  Definitions of every measure: docs/decisions.md D40.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from scipy import stats

from .stats import t_interval, welch
from .summary import WINDOW, curves
from .verdicts import ALPHA, finite_or_none, forgetting_letter

#: Sec. 3.3: tasks that the paper says TERL learns by transfer in the six-task test
#: (task learned by transfer -> the earlier task of its cluster)
SIX_TASK_TRANSFERS = {"C": "A", "E": "A", "D": "B", "F": "B"}


def overall_per_seed(table: pa.Table, model: str) -> np.ndarray:
    """Per seed (ascending), the mean reaching time over every learning trial (Figs. 9-10's
    measure, per trial: the six-task sum of Fig. 9 divided by its 3000 trials)."""
    c = {
        k: table.column(k).to_numpy(zero_copy_only=False)
        for k in ("model", "seed", "phase", "steps")
    }
    mask = (c["model"] == model) & (c["phase"] == "learn")
    return np.array(
        [c["steps"][mask & (c["seed"] == s)].mean() for s in np.unique(c["seed"][mask])]
    )


def _summary(values) -> dict:
    mean, half = t_interval(values)
    return {
        "mean": mean,
        "low": mean - half,
        "high": mean + half,
        "per_seed": [float(v) for v in values],
    }


def comparison(better, worse, better_name: str, worse_name: str) -> dict:
    """'``better_name`` has a lower reaching time than ``worse_name``': the statistic and
    whether it holds (lower mean and Welch p < alpha)."""
    better, worse = np.asarray(better, float), np.asarray(worse, float)
    t, p = welch(better, worse)
    holds = bool(better.mean() < worse.mean() and p < ALPHA)
    return {
        "test": f"Welch t-test, {better_name} vs {worse_name}",
        "t": finite_or_none(t),
        "p_value": finite_or_none(p),
        "values": {better_name: _summary(better), worse_name: _summary(worse)},
        "holds": holds,
    }


def expert_use(pattern: list[bool], chance: float, description: str) -> dict:
    """Seeds showing an expert-use pattern of Fig. 5, with a binomial test against chance."""
    k, n = int(sum(pattern)), len(pattern)
    p = stats.binomtest(k, n, chance, alternative="greater").pvalue if n else float("nan")
    return {
        "test": f"one-sided binomial test, {k} of {n} seeds vs chance {chance:.2f}",
        "seeds_with_pattern": k,
        "seeds": n,
        "chance": chance,
        "pattern": description,
        "p_value": finite_or_none(p),
        "holds": bool(n and k > n / 2 and p < ALPHA),
    }


def claim(key: str, section: str, quote: str, statistic: dict) -> dict:
    return {"claim": key, "section": section, "paper": quote, **statistic}


# --- Fig. 5: which experts serve the second task -------------------------------------


def _block_end(table: pa.Table, model: str, block: int) -> dict:
    """{seed: the last learning-trial row of ``block``} (priors, learning shares, copies)."""
    rows = table.filter(
        pc.and_(
            pc.and_(
                pc.equal(table.column("model"), model), pc.equal(table.column("phase"), "learn")
            ),
            pc.equal(table.column("block"), block),
        )
    )
    c = {
        k: rows.column(k).to_pylist()
        for k in ("seed", "trial", "actor_prior", "actor_learning", "copied")
    }
    out = {}
    for i, seed in enumerate(c["seed"]):
        if seed not in out or c["trial"][i] > out[seed]["trial"]:
            out[seed] = {k: c[k][i] for k in ("trial", "actor_prior", "actor_learning")}
    for i, seed in enumerate(c["seed"]):  # every copy made during the block, in order
        if c["copied"][i][0] >= 0 and seed in out:
            out[seed].setdefault("copies", []).append(tuple(c["copied"][i][:2]))
    return out


def fig5_patterns(table: pa.Table, model: str = "TERL") -> list[dict]:
    """Per seed: the first task's main expert and background copies at the end of its block,
    the second task's main expert at the end of its block, and the copies made for it."""
    first, second = _block_end(table, model, 0), _block_end(table, model, 1)
    rows = []
    for seed in sorted(set(first) & set(second)):
        main_1 = int(np.argmax(first[seed]["actor_prior"]))
        copies_1 = [e for e, g in enumerate(first[seed]["actor_learning"]) if g > 0 and e != main_1]
        main_2 = int(np.argmax(second[seed]["actor_prior"]))
        copied_from = {dst: src for src, dst in second[seed].get("copies", [])}
        rows.append(
            {
                "seed": int(seed),
                "first_main": main_1,
                "first_background": copies_1,
                "second_main": main_2,
                "second_copied_from": copied_from.get(main_2),
                "n_experts": len(first[seed]["actor_prior"]),
            }
        )
    return rows


def _reuses(row) -> str:
    """'same' (the first task's main expert), 'copy' (one of its background copies, or a
    recruited copy of its main expert, D37) or 'new' (any other expert)."""
    if row["second_main"] == row["first_main"]:
        return "same"
    if (
        row["second_main"] in row["first_background"]
        or row["second_copied_from"] == row["first_main"]
    ):
        return "copy"
    return "new"


def fig5_claims(tables: dict[str, pa.Table]) -> list[dict]:
    specs = {
        "same": (
            "same",
            "Fig. 5a: when the two tasks require the same sensorimotor mapping, "
            "TERL uses the same experts with the same responsibilities",
        ),
        "similar": (
            "copy",
            "Fig. 5b: TERL solves the second task … by re-using a copy expert "
            "developed in background while solving the previous task",
        ),
        "different": (
            "new",
            "Fig. 5c: when the two tasks require very different sensorimotor "
            "mappings, TERL uses different experts",
        ),
    }
    out = []
    for test, (kind, quote) in specs.items():
        if test not in tables or "actor_learning" not in tables[test].column_names:
            continue
        rows = fig5_patterns(tables[test])
        if not rows:
            continue
        E = rows[0]["n_experts"]
        n_copies = np.mean([len(r["first_background"]) for r in rows])
        chance = {"same": 1 / E, "copy": n_copies / E, "new": 1 - (1 + n_copies) / E}[kind]
        stat = expert_use(
            [_reuses(r) == kind for r in rows],
            chance,
            f"the second task's main actor expert is {kind!r} relative to the "
            f"first task's (same: its main expert; copy: one of its background "
            f"copies or a recruited copy; new: any other)",
        )
        stat["per_seed"] = {r["seed"]: _reuses(r) for r in rows}
        out.append(claim(f"fig5_{test}", "3.2", quote, stat))
    return out


# --- first task, six tasks, interleaved ----------------------------------------------


def first50(learn: dict, model: str, block: int, task: str) -> np.ndarray | None:
    """Per seed, the first-WINDOW mean reaching time of (model, block, task) in ``learn``
    (:func:`terl.analysis.summary.curves`)."""
    steps = learn.get((model, block, task))
    return None if steps is None else steps[:, :WINDOW].mean(axis=1)


def first_task_claims(tables: dict[str, pa.Table]) -> list[dict]:
    quote = (
        "TERL has also some advantage on the other models in the Task A solved as first "
        "… the initial (small) scattering of the actor experts used in TERL also explains "
        "the advantage it has with respect to SIM and EXP in learning the first task"
    )
    out = []
    for test in ("same", "similar"):  # different's first task is same's A: the same lanes
        if test not in tables:
            continue
        learn = curves(tables[test])
        task = next((t for (_, b, t) in learn if b == 0), None)
        terl = first50(learn, "TERL", 0, task)
        for baseline in ("EXP", "SIM"):
            other = first50(learn, baseline, 0, task)
            if terl is None or other is None:
                continue
            stat = comparison(terl, other, "TERL", baseline)
            stat["measure"] = f"{test} test, first task {task}: first-{WINDOW} mean reaching time"
            out.append(claim(f"first_task_{test}_TERL<{baseline}", "3.2, 3.3", quote, stat))
    return out


def overall_claims(table: pa.Table, test: str, pairs, quotes: dict, section: str) -> list[dict]:
    out = []
    models = set(table.column("model").to_pylist())
    for better, worse in pairs:
        if better not in models or worse not in models:
            continue
        stat = comparison(
            overall_per_seed(table, better), overall_per_seed(table, worse), better, worse
        )
        stat["measure"] = "mean reaching time over every learning trial, per seed"
        out.append(claim(f"{test}_{better}<{worse}", section, quotes[(better, worse)], stat))
    return out


def six_task_claims(table: pa.Table) -> list[dict]:
    better = "TERL performs better than both the EXP and the SIM architectures"
    scattered = (
        "When the actor experts start with a higher scattering of the initial EPs "
        "(TERLs), the system has an even higher performance"
    )
    out = overall_claims(
        table,
        "six_tasks",
        [("TERL", "EXP"), ("TERL", "SIM"), ("TERLs", "TERL")],
        {("TERL", "EXP"): better, ("TERL", "SIM"): better, ("TERLs", "TERL"): scattered},
        "3.3",
    )
    learn = curves(table)
    blocks = {task: block for (_, block, task) in learn}
    for task, source in SIX_TASK_TRANSFERS.items():
        terl, exp = (
            first50(learn, "TERL", blocks.get(task, -1), task),
            first50(learn, "EXP", blocks.get(task, -1), task),
        )
        if terl is None or exp is None:
            continue
        stat = comparison(terl, exp, "TERL", "EXP")
        stat["measure"] = f"task {task}: first-{WINDOW} mean reaching time (after {source})"
        out.append(
            claim(
                f"six_tasks_transfer_{source}->{task}",
                "3.3",
                f"to exploit transfer opportunities when this is possible (e.g., when "
                f"learning Tasks C and E after Task A, and Tasks D and F after Task B) "
                f"— here {task} after {source}",
                stat,
            )
        )
    return out


def interleaved_claims(table: pa.Table) -> list[dict]:
    advantage = (
        "The first interesting point is the advantage of TERL on EXP, which learns "
        "from scratch. Although not large, this advantage is important"
    )
    scattered = "A second relevant point is the large advantage of TERLs versus all other models"
    return overall_claims(
        table,
        "interleaved",
        [("TERL", "EXP"), ("TERLs", "TERL"), ("TERLs", "EXP"), ("TERLs", "SIM")],
        {
            ("TERL", "EXP"): advantage,
            ("TERLs", "TERL"): scattered,
            ("TERLs", "EXP"): scattered,
            ("TERLs", "SIM"): scattered,
        },
        "3.4",
    )


def variance_claim(table: pa.Table, test: str) -> dict | None:
    """Sec. 3.4: across models, a lower mean reaching time goes with a lower spread over seeds
    (Spearman correlation of the models' means and standard deviations > 0)."""
    models = [
        m for m in ("SIM", "EXP", "TERL", "TERLs") if m in set(table.column("model").to_pylist())
    ]
    if len(models) < 3:
        return None
    per_seed = {m: overall_per_seed(table, m) for m in models}
    means = [per_seed[m].mean() for m in models]
    spreads = [per_seed[m].std(ddof=1) for m in models]
    rho, p = stats.spearmanr(means, spreads)
    return claim(
        f"{test}_performance_vs_variance",
        "3.4",
        "for all conditions a higher performance also tends to produce a lower "
        "statistical variation of the results of different repetitions of the tests",
        {
            "test": f"Spearman rank correlation over the {len(models)} models of mean and "
            f"standard deviation (over seeds) of the reaching time",
            "rho": finite_or_none(rho),
            "p_value": finite_or_none(p),
            "values": {
                m: {"mean": float(a), "std": float(b)} for m, a, b in zip(models, means, spreads)
            },
            "holds": bool(rho > 0),
        },
    )


def no_forgetting_claim(tables: dict[str, pa.Table]) -> dict | None:
    """TERL's frozen test of every earlier task, after every later block of every sequential
    test, is never significantly worse than right after learning it (Table 1's rule)."""
    checks = []
    for test, table in tables.items():
        before, after = curves(table, "before"), curves(table, "after")
        for (model, block, task), steps_after in after.items():
            own = [k for k in before if k[0] == model == "TERL" and k[2] == task and k[1] < block]
            if not own:
                continue
            b = before[max(own, key=lambda k: k[1])].mean(axis=1)
            letter, _t, p = forgetting_letter(b, steps_after.mean(axis=1))
            checks.append(
                {
                    "test": test,
                    "task": task,
                    "after_block": block,
                    "before": float(b.mean()),
                    "after": float(steps_after.mean()),
                    "p_value": finite_or_none(p),
                    "forgets": letter == "B",
                }
            )
    if not checks:
        return None
    return claim(
        "TERL_never_forgets",
        "3.2, 3.3",
        "TERL does not suffer of the problem of catastrophic forgetting in any of the three tests",
        {
            "test": "paired t-test per (test, earlier task, later block): frozen trials "
            "after vs right after learning; forgets = significantly worse",
            "checks": checks,
            "holds": not any(c["forgets"] for c in checks),
        },
    )


# --- the 3D test (Sec. 3.5, Figs. 12-13) ----------------------------------------------

#: Fig. 12's measure of solving a task: the trial at which the 100-trial mean reward first
#: exceeds this (D63's rule 4, the report's property 3)
SOLVED_LEVEL, SOLVED_WINDOW = 0.8, 100
#: a TERL lane "learns C" when its mean reward over the last 500 trials of C reaches this
LEARNED_REWARD = 0.5


def solved_at(rewards, window: int = SOLVED_WINDOW, level: float = SOLVED_LEVEL):
    """Per seed: the trial at which the ``window``-trial mean reward first exceeds ``level``
    (None if never)."""
    out = []
    for row in rewards:
        mean = np.convolve(row, np.ones(window) / window, mode="valid")
        above = np.flatnonzero(mean > level)
        out.append(int(above[0]) + window if len(above) else None)
    return out


def _median_solved(rewards) -> float:
    """The median over seeds of :func:`solved_at` (a seed that never solves counts as
    after the last trial)."""
    at = [len(r) + 1 if a is None else a for a, r in zip(solved_at(rewards), rewards)]
    return float(np.median(at))


def icub_claims(table: pa.Table) -> list[dict]:
    """Sec. 3.5's claims on the iCub (B then C): TERL's early reward on C above EXP's
    (Welch), C solved sooner than by EXP and than TERL's own B (median trial to a 100-trial
    mean reward of 0.8), and every TERL seed learning C."""
    rewards = curves(table, value="reward")
    keys = {(m, t): k for k in rewards for (m, _, t) in [k]}
    if not {("TERL", "B"), ("TERL", "C"), ("EXP", "C")} <= set(keys):
        return []
    terl_c, exp_c, terl_b = (rewards[keys[k]] for k in (("TERL", "C"), ("EXP", "C"), ("TERL", "B")))
    quote = (
        "Reward acquired by TRL and EXP during learning of Task C and showing the "
        "advantage of TRL over EXP due to its capacity for transfer"
    )
    terl_first, exp_first = terl_c[:, :500].mean(axis=1), exp_c[:, :500].mean(axis=1)
    t, p = welch(terl_first, exp_first)
    first = {
        "test": "Welch t-test, TERL vs EXP",
        "t": finite_or_none(t),
        "p_value": finite_or_none(p),
        "digits": 3,
        "measure": "task C: first-500 mean reward (higher is better)",
        "values": {"TERL": _summary(terl_first), "EXP": _summary(exp_first)},
        "holds": bool(terl_first.mean() > exp_first.mean() and p < ALPHA),
    }
    out = [claim("icub_C_first500_TERL>EXP", "3.5", quote, first)]
    medians = {
        "TERL C": _median_solved(terl_c),
        "EXP C": _median_solved(exp_c),
        "TERL B": _median_solved(terl_b),
    }
    for other in ("EXP C", "TERL B"):
        out.append(
            claim(
                f"icub_C_solved_TERL<{other.replace(' ', '_')}",
                "3.5",
                "Fig. 12: TERL learns C much faster than EXP and than its own B",
                {
                    "test": f"median trial to a {SOLVED_WINDOW}-trial mean reward above "
                    f"{SOLVED_LEVEL} (never: after the last trial)",
                    "medians": medians,
                    "p_value": None,
                    "holds": bool(medians["TERL C"] < medians[other]),
                },
            )
        )
    last = terl_c[:, -500:].mean(axis=1)
    out.append(
        claim(
            "icub_TERL_learns_C",
            "3.5",
            "Fig. 12: TERL solves Task C",
            {
                "test": f"seeds whose mean reward over the last 500 trials of C is below "
                f"{LEARNED_REWARD}",
                "per_seed": [float(v) for v in last],
                "below": int((last < LEARNED_REWARD).sum()),
                "p_value": None,
                "holds": bool((last >= LEARNED_REWARD).all()),
            },
        )
    )
    return out


# --- the first task against the initial spread of the actor biases --------------------


def first_task_gains(tables: dict) -> list[dict]:
    """Per (test, actor_bias_init) of ``tables`` ({(test, bias): table of the first task
    alone}): the first-WINDOW mean reaching time per model and TERL's gain over EXP and SIM
    (baseline - TERL), mean and 95% t interval over seeds."""
    rows = []
    for (test, bias), table in sorted(tables.items()):
        learn = curves(table)
        task = next(t for (_, b, t) in learn if b == 0)
        first = {m: first50(learn, m, 0, task) for m in ("TERL", "EXP", "SIM")}
        row = {"test": test, "task": task, "actor_bias_init": bias}
        for m, v in first.items():
            row[m] = float(v.mean())
        for baseline in ("EXP", "SIM"):
            mean, half = t_interval(first[baseline] - first["TERL"])
            row[f"gain_vs_{baseline}"] = {"mean": mean, "low": mean - half, "high": mean + half}
        rows.append(row)
    return rows


def all_claims(tables: dict[str, pa.Table]) -> list[dict]:
    """Every claim that the present experiments allow, in the paper's order."""
    out = [*fig5_claims(tables), *first_task_claims(tables)]
    if "six-tasks" in tables:
        out += six_task_claims(tables["six-tasks"])
        out.append(variance_claim(tables["six-tasks"], "six_tasks"))
    if "interleaved" in tables:
        out += interleaved_claims(tables["interleaved"])
        out.append(variance_claim(tables["interleaved"], "interleaved"))
    planar = {k: v for k, v in tables.items() if k != "icub"}
    out.append(no_forgetting_claim(planar))
    return [c for c in out if c is not None]


def claims_markdown(claims: list[dict]) -> str:
    lines = ["| claim | Sec. | the paper | statistic | p | |", "|---|---|---|---|---|---|"]
    for c in claims:
        lines.append(
            f"| {c['claim']} | {c['section']} | {_short(c['paper'])} | "
            f"{_statistic(c)} | {_p(c)} | {'✓' if c['holds'] else '✗'} |"
        )
    held = sum(c["holds"] for c in claims)
    lines += [
        "",
        f"{held} of {len(claims)} claims hold. Comparisons hold when the mean is lower "
        f"and Welch's p < {ALPHA}; expert-use claims when most seeds show the pattern and "
        f"a binomial test rejects chance (docs/decisions.md D40).",
    ]
    return "\n".join(lines) + "\n"


def _short(quote: str, limit: int = 110) -> str:
    return quote if len(quote) <= limit else quote[:limit].rsplit(" ", 1)[0] + " …"


def _p(c: dict) -> str:
    return "—" if c.get("p_value") is None else f"{c['p_value']:.3g}"


def _statistic(c: dict) -> str:
    if "values" in c and "rho" not in c:
        d = c.get("digits", 1)
        parts = [
            f"{m} {v['mean']:.{d}f} [{v['low']:.{d}f}, {v['high']:.{d}f}]"
            for m, v in c["values"].items()
        ]
        return f"{c.get('measure', '')}: " + " vs ".join(parts)
    if "rho" in c:
        return (
            "ρ = "
            + ("—" if c["rho"] is None else f"{c['rho']:.2f}")
            + " ("
            + ", ".join(f"{m} {v['mean']:.0f}±{v['std']:.0f}" for m, v in c["values"].items())
            + ")"
        )
    if "seeds_with_pattern" in c:
        return f"{c['seeds_with_pattern']} of {c['seeds']} seeds (chance {c['chance']:.2f})"
    if "medians" in c:
        return ", ".join(f"{k} {v:.0f}" for k, v in c["medians"].items())
    if "below" in c:
        return f"{c['below']} of {len(c['per_seed'])} seeds below (lowest {min(c['per_seed']):.3f})"
    if "checks" in c:
        bad = [f"{x['test']} {x['task']}" for x in c["checks"] if x["forgets"]]
        return f"{len(c['checks'])} frozen tests; significantly worse: {', '.join(bad) or 'none'}"
    return ""

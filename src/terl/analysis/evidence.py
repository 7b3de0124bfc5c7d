"""Why a claim fails: each claim's effect on every seed set, on all of them pooled, and
what one seed set can resolve (D94).

A claim judged on ten seeds can fail because the effect is absent or because it is
smaller than ten seeds resolve.  For every claim that fails on at least one seed set
this module measures which: the effect on each set (a comparison's difference of means
with its Welch 95% interval; an expert-use claim's share of seeds; a variance claim's
Spearman ρ), the same claim judged on every set's lanes pooled, and the probability
that one set of that size passes the claim's rule if the pooled estimates were the
truth (a comparison: the noncentral t power of its Welch test; an expert-use claim: the
binomial probability of its majority-and-test rule).  The pooled column is evidence
about the effect's size, not a held-out verdict: the verdicts stay per set.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from scipy import stats

from .transfer_geometry import CLUSTERS
from .verdicts import ALPHA

#: the iCub's measure of the trap behind the claim that TERL solves C sooner than its B
#: (D76): the share of the first trials of C that end on the other target, B
TRAP_TRIALS = 1000


def pooled_tables(sets: list[dict[str, pa.Table]]) -> dict[str, pa.Table]:
    """Every test's lanes of every seed set in one table per test (the tests all have)."""
    tests = [t for t in sets[0] if all(t in s for s in sets)]
    return {t: pa.concat_tables([s[t] for s in sets]) for t in tests}


def _per_seed(claim: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """A two-model comparison's per-seed values (the better-named model's first)."""
    values = [v for v in claim.get("values", {}).values() if isinstance(v, dict)]
    if len(values) != 2 or not all("per_seed" in v for v in values):
        return None
    return tuple(np.asarray(v["per_seed"], float) for v in values)


def difference(claim: dict) -> dict | None:
    """A comparison claim's difference of means (the first-named model's minus the
    other's) and its Welch 95% interval."""
    pair = _per_seed(claim)
    if pair is None:
        return None
    a, b = pair
    interval = stats.ttest_ind(a, b, equal_var=False).confidence_interval(1 - ALPHA)
    return {"mean": float(a.mean() - b.mean()), "low": interval.low, "high": interval.high}


def welch_power(effect: float, sd_a: float, sd_b: float, n: int, sign: int = -1) -> float:
    """The probability that a two-sided Welch test of ``n`` seeds per model rejects
    equality at ALPHA in the claimed direction (``sign`` -1: the first model lower), when
    the true difference of means is ``effect`` and the spreads are ``sd_a``, ``sd_b``
    (noncentral t with the Welch-Satterthwaite degrees of freedom)."""
    va, vb = sd_a**2 / n, sd_b**2 / n
    se = np.sqrt(va + vb)
    if not se > 0:
        return float(np.sign(effect) == sign)
    df = (va + vb) ** 2 / (va**2 / (n - 1) + vb**2 / (n - 1))
    critical = stats.t.ppf(1 - ALPHA / 2, df)
    return float(stats.nct.sf(critical, df, sign * effect / se))


def majority_power(rate: float, n: int, chance: float) -> float:
    """The probability that ``n`` seeds, each showing a pattern with probability ``rate``,
    pass the expert-use rule (more than half show it and the one-sided binomial test
    against ``chance`` rejects at ALPHA)."""
    return float(
        sum(
            stats.binom.pmf(k, n, rate)
            for k in range(n + 1)
            if k > n / 2 and stats.binomtest(k, n, chance, alternative="greater").pvalue < ALPHA
        )
    )


def trap_share(table: pa.Table, model: str, task: str = "C", other: str = "other") -> float:
    """The share of ``model``'s first TRAP_TRIALS learning trials of ``task`` (every seed)
    that end on the other target."""
    rows = table.filter(
        pc.and_(
            pc.and_(pc.equal(table["model"], model), pc.equal(table["phase"], "learn")),
            pc.and_(pc.equal(table["task"], task), pc.less(table["trial"], TRAP_TRIALS)),
        )
    )
    if rows.num_rows == 0:
        return float("nan")
    return float(pc.mean(pc.cast(pc.equal(rows["outcome"], other), pa.int8())).as_py())


#: the interleaved test's measure of the sharing the paper describes (Sec. 3.4): tasks of one
#: cluster "can initially" train the same experts; the overlap is read over each task's
#: first SHARING_TRIALS trials of the schedule, TERL's gain over EXP split at EARLY_TRIALS
SHARING_TRIALS, EARLY_TRIALS = 100, 500


def _cluster(task: str) -> str | None:
    """The source task whose cluster ``task`` belongs to (D74's clusters), or None."""
    return next((s for s, later in CLUSTERS.items() if task == s or task in later), None)


def _learning_overlap(rows: pa.Table) -> tuple[list[float], list[float]]:
    """One TERL lane's overlaps of the tasks' learning responsibilities, Σ_e min(ḡa_e, ḡb_e)
    with ḡ a task's mean actor g^L (eq. 17, recorded at each trial's end) over its trials
    before SHARING_TRIALS: (pairs of one cluster, pairs of different clusters)."""
    tasks = np.asarray(rows["task"].to_pylist())
    learning = np.asarray(rows["actor_learning"].to_pylist(), float)
    early = np.asarray(rows["trial"].to_pylist()) < SHARING_TRIALS
    mean = {t: learning[early & (tasks == t)].mean(axis=0) for t in np.unique(tasks[early])}
    same, other = [], []
    names = sorted(mean)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            overlap = float(np.minimum(mean[a], mean[b]).sum())
            cluster = _cluster(a)
            one_cluster = cluster is not None and cluster == _cluster(b)
            (same if one_cluster else other).append(overlap)
    return same, other


def interleaved_sharing(table: pa.Table) -> dict | None:
    """The interleaved test's mechanism, every seed of ``table``: TERL − EXP in mean reaching
    time over the learning trials before and from EARLY_TRIALS (the difference of the
    seeds' means), and TERL's mean learning overlap of task pairs of one cluster and of
    different clusters (:func:`_learning_overlap`); None without both models' lanes."""
    learn = table.filter(pc.equal(table["phase"], "learn"))
    lanes = {m: learn.filter(pc.equal(learn["model"], m)) for m in ("TERL", "EXP")}
    if any(rows.num_rows == 0 for rows in lanes.values()):
        return None
    split = {}
    for model, rows in lanes.items():
        seeds = np.asarray(rows["seed"].to_pylist())
        steps = np.asarray(rows["steps"].to_pylist(), float)
        early = np.asarray(rows["trial"].to_pylist()) < EARLY_TRIALS
        split[model] = [
            np.mean([steps[(seeds == s) & part].mean() for s in np.unique(seeds)])
            for part in (early, ~early)
        ]
    same, other = [], []
    terl = lanes["TERL"]
    for seed in np.unique(np.asarray(terl["seed"].to_pylist())):
        s, o = _learning_overlap(terl.filter(pc.equal(terl["seed"], int(seed))))
        same += s
        other += o
    return {
        "early": split["TERL"][0] - split["EXP"][0],
        "late": split["TERL"][1] - split["EXP"][1],
        "same_cluster": float(np.mean(same)) if same else float("nan"),
        "other_cluster": float(np.mean(other)) if other else float("nan"),
    }


def _sharing_cause(sharing: dict) -> str:
    """:func:`interleaved_sharing` in words, with what the numbers show."""
    early, late = sharing["early"], sharing["late"]
    same, other = sharing["same_cluster"], sharing["other_cluster"]
    shared = (
        "more than across clusters, the sharing Sec. 3.4 describes"
        if same > other
        else "no more than across clusters"
    )
    where = "; the gain is in the early trials" if early < 0 and abs(late) < abs(early) / 3 else ""
    return (
        f"; pooled, TERL − EXP is {early:+.1f} steps over the first {EARLY_TRIALS} trials and "
        f"{late:+.1f} over the rest{where}; over their first {SHARING_TRIALS} trials two "
        f"tasks of one cluster share {same:.2f} of TERL's actor learning responsibility "
        f"(two of different clusters {other:.2f}): {shared}"
    )


def _sign(claim: dict) -> int:
    """-1 where the claim's first model must be lower ("TERL<EXP": reaching time), +1 where
    higher ("TERL>EXP": the iCub's reward)."""
    return 1 if ">" in claim["claim"].replace("->", "") else -1


def _effect(claim: dict) -> str:
    """The claim's effect on one seed set, in a few characters."""
    d = difference(claim)
    if d is not None:
        digits = claim.get("digits", 1)
        return f"{d['mean']:+.{digits}f} [{d['low']:+.{digits}f}, {d['high']:+.{digits}f}]"
    if "seeds_with_pattern" in claim:
        return f"{claim['seeds_with_pattern']} of {claim['seeds']}"
    if "rho" in claim:
        return "ρ = —" if claim["rho"] is None else f"ρ = {claim['rho']:+.2f}"
    if "medians" in claim:
        return ", ".join(f"{k} {v:.0f}" for k, v in claim["medians"].items())
    if "below" in claim:
        return f"{claim['below']} of {len(claim['per_seed'])} below"
    return ""


def _first_task_cause(name: str, first_task: list[dict]) -> str:
    """TERL - baseline in the first-task table at its smallest spread of the actor biases,
    and the first spread at which its interval is below 0."""
    test, baseline = name.split("_")[2], name.rsplit("<", 1)[1]
    rows = sorted((r for r in first_task if r["test"] == test), key=lambda r: r["actor_bias_init"])
    gain = rows[0][f"gain_vs_{baseline}"]  # baseline - TERL: shown as TERL - baseline
    clear = [r["actor_bias_init"] for r in rows if r[f"gain_vs_{baseline}"]["low"] > 0]
    return (
        f"TERL − {baseline} in the first-task table (the first task alone, 30 experts) "
        f"at its smallest spread of the actor biases, actor_bias_init = "
        f"{rows[0]['actor_bias_init']}: {-gain['mean']:+.1f} [{-gain['high']:+.1f}, "
        f"{-gain['low']:+.1f}]; "
        + (
            f"its interval is below 0 from {min(clear)} on"
            if clear
            else "its interval includes 0 at every spread measured"
        )
    )


def _comparison_cause(pooled: dict, one_set: int) -> str:
    """Whether the pooled comparison holds, and the power of one set against its effect."""
    a, b = _per_seed(pooled)
    d = difference(pooled)
    power = welch_power(d["mean"], a.std(ddof=1), b.std(ddof=1), one_set, sign=_sign(pooled))
    chance = f"a set of {one_set} passes with probability {power:.2f}"
    if pooled["holds"]:
        return (
            f"an effect smaller than {one_set} seeds resolve: it holds on the "
            f"{len(a)} seeds pooled, and {chance}"
        )
    if np.sign(d["mean"]) == _sign(pooled):
        return f"not significant on the {len(a)} seeds pooled either ({chance})"
    return f"the other way round on the {len(a)} seeds pooled ({chance})"


def _expert_use_cause(pooled: dict, one_set: int) -> str:
    """The pooled share of the pattern, the patterns seen, and one set's chance of a
    passing majority."""
    rate = pooled["seeds_with_pattern"] / pooled["seeds"]
    seen = ", ".join(
        f"{k} {n}" for k, n in Counter(pooled.get("per_seed", {}).values()).most_common()
    )
    return (
        f"the pattern in {rate:.0%} of the {pooled['seeds']} seeds pooled ({seen}); "
        f"a set of {one_set} shows a majority that passes with probability "
        f"{majority_power(rate, one_set, pooled['chance']):.2f}"
    )


def _variance_cause(pooled: dict) -> str:
    """The pooled order of the models' means and of their spreads."""
    v = pooled["values"]
    means, spreads = (" < ".join(sorted(v, key=lambda m: v[m][k])) for k in ("mean", "std"))
    return (
        f"pooled, the means order the models {means} and their spreads over seeds "
        f"{spreads} (ρ = {pooled['rho']:+.2f})"
    )


def _cause(
    pooled: dict, one_set: int, first_task: list[dict], trap: dict | None, sharing: dict | None
) -> str:
    """What the pooled data say about why the claim fails on a set of ``one_set`` seeds."""
    if pooled["claim"].startswith("first_task_") and first_task:
        return _first_task_cause(pooled["claim"], first_task)
    if _per_seed(pooled) is not None:
        cause = _comparison_cause(pooled, one_set)
        if pooled["claim"] == "interleaved_TERL<EXP" and sharing is not None:
            cause += _sharing_cause(sharing)
        return cause
    if "seeds_with_pattern" in pooled:
        return _expert_use_cause(pooled, one_set)
    if "rho" in pooled:
        return _variance_cause(pooled)
    if "medians" in pooled and trap is not None:
        return (
            f"{trap['TERL']:.0%} of TERL's first {TRAP_TRIALS} trials of C (all seeds "
            f"pooled) end on B, whose route its copy starts from (D76), against "
            f"{trap['EXP']:.0%} of EXP's"
        )
    if "below" in pooled:
        last = np.asarray(pooled["per_seed"])
        return (
            f"TERL's mean reward over its last 500 trials of C, {len(last)} seeds pooled: "
            f"lowest {last.min():.3f}, median {np.median(last):.3f}"
        )
    return ""


def evidence_rows(
    sets: dict[str, list[dict]],
    pooled: list[dict],
    one_set: int,
    first_task: list[dict] = (),
    trap: dict | None = None,
    sharing: dict | None = None,
) -> list[dict]:
    """One row per claim that fails on at least one of ``sets`` ({label: claims}): its
    effect and verdict per set, pooled, and the measured cause (:func:`_cause`; ``trap``:
    the iCub's :func:`trap_share` per model, ``sharing``: :func:`interleaved_sharing`)."""
    by_set = {label: {c["claim"]: c for c in claims} for label, claims in sets.items()}
    rows = []
    for c in pooled:
        name = c["claim"]
        per_set = {label: claims.get(name) for label, claims in by_set.items()}
        if all(x is None or x["holds"] for x in per_set.values()):
            continue
        rows.append(
            {
                "claim": name,
                "per_set": {
                    label: None if x is None else {"holds": x["holds"], "effect": _effect(x)}
                    for label, x in per_set.items()
                },
                "pooled": {"holds": c["holds"], "effect": _effect(c), "p_value": c.get("p_value")},
                "cause": _cause(c, one_set, list(first_task), trap, sharing),
            }
        )
    return rows


def evidence_markdown(rows: list[dict], pooled_label: str) -> str:
    """The rows of :func:`evidence_rows` as a table."""
    if not rows:
        return "Every claim holds on every seed set.\n"
    labels = list(rows[0]["per_set"])

    def mark(x):
        return "—" if x is None else f"{'✓' if x['holds'] else '✗'} {x['effect']}"

    lines = [
        "| claim | "
        + " | ".join(f"seeds {label}" for label in labels)
        + f" | {pooled_label} | measured cause |",
        "|---|" + "---|" * (len(labels) + 2),
    ]
    for r in rows:
        p = r["pooled"]["p_value"]
        pooled = mark(r["pooled"]) + ("" if p is None else f", p = {p:.2g}")
        lines.append(
            f"| {r['claim']} | "
            + " | ".join(mark(r["per_set"][label]) for label in labels)
            + f" | {pooled} | {r['cause']} |"
        )
    return "\n".join(lines) + "\n"

"""Why a claim fails (D94): effects per seed set and pooled, and what one set resolves,
checked against simulation and hand computation rather than the code's own formulas."""

import numpy as np
import pyarrow as pa
import pytest
from scipy import stats

from terl.analysis.claims import claim, comparison, expert_use
from terl.analysis.evidence import (
    difference,
    evidence_markdown,
    evidence_rows,
    interleaved_sharing,
    majority_power,
    pooled_tables,
    trap_share,
    welch_power,
)


def simulated_power(effect, sd_a, sd_b, n, sign=-1, draws=40_000, seed=0):
    """The share of simulated n-seed sets whose Welch test finds the claimed direction."""
    rng = np.random.default_rng(seed)
    a = rng.normal(effect, sd_a, (draws, n))
    b = rng.normal(0.0, sd_b, (draws, n))
    t, p = stats.ttest_ind(a, b, axis=1, equal_var=False)
    return float(np.mean((p < 0.05) & (np.sign(t) == sign)))


@pytest.mark.parametrize(
    "effect, sd_a, sd_b, sign",
    [(-10.0, 15.0, 12.0, -1), (-5.0, 19.0, 8.0, -1), (-25.0, 10.0, 10.0, -1), (0.2, 0.1, 0.3, 1)],
)
def test_welch_power_matches_simulated_welch_tests(effect, sd_a, sd_b, sign):
    assert welch_power(effect, sd_a, sd_b, 10, sign) == pytest.approx(
        simulated_power(effect, sd_a, sd_b, 10, sign), abs=0.01
    )


def test_welch_power_counts_only_the_claimed_direction():
    """A large effect the wrong way round is never a pass."""
    assert welch_power(+30.0, 5.0, 5.0, 10, sign=-1) < 1e-6
    assert welch_power(-30.0, 5.0, 5.0, 10, sign=-1) > 0.999


def test_majority_power_is_the_binomial_tail_where_the_test_rejects():
    # chance 0.1, n = 10: 6 or more of 10 always reject chance, so the rule is k >= 6
    assert majority_power(0.6, 10, 0.1) == pytest.approx(stats.binom.sf(5, 10, 0.6))
    # chance 0.6: 6 of 10 do not reject (p = 0.63), 9 do (0.046); 8 do not (0.17)
    assert majority_power(0.7, 10, 0.6) == pytest.approx(0.7**10 + 10 * 0.7**9 * 0.3)


def test_difference_is_the_welch_interval_written_out():
    a, b = np.array([1.0, 2.0, 4.0, 7.0]), np.array([5.0, 6.0, 9.0])
    va, vb = a.var(ddof=1) / 4, b.var(ddof=1) / 3
    df = (va + vb) ** 2 / (va**2 / 3 + vb**2 / 2)
    half = stats.t.ppf(0.975, df) * np.sqrt(va + vb)
    d = difference(comparison(a, b, "TERL", "EXP"))
    assert d["mean"] == pytest.approx(3.5 - 20 / 3)
    assert (d["low"], d["high"]) == pytest.approx((d["mean"] - half, d["mean"] + half))


def _comparison(name, better, worse):
    return claim(name, "3.4", "quote", comparison(better, worse, "TERL", "EXP"))


def test_a_claim_that_fails_on_one_set_is_listed_with_its_pooled_effect_and_power():
    rng = np.random.default_rng(1)
    sets, pooled_terl, pooled_exp = {}, [], []
    for label, shift in (("0–9", -20.0), ("10–19", -3.0)):
        terl, exp = 150 + shift + rng.normal(0, 10, 10), 150 + rng.normal(0, 10, 10)
        pooled_terl += list(terl)
        pooled_exp += list(exp)
        sets[label] = [
            _comparison("x_TERL<EXP", terl, exp),
            _comparison("z_TERL<EXP", terl, exp + 99),
        ]
    pooled = [
        _comparison("x_TERL<EXP", pooled_terl, pooled_exp),
        _comparison("z_TERL<EXP", pooled_terl, np.array(pooled_exp) + 99),
    ]
    assert pooled[0]["holds"] and not sets["10–19"][0]["holds"] and sets["0–9"][0]["holds"]
    rows = evidence_rows(sets, pooled, one_set=10)
    assert [r["claim"] for r in rows] == ["x_TERL<EXP"]  # z holds on every set: not listed
    (row,) = rows
    assert row["per_set"]["10–19"]["holds"] is False and row["pooled"]["holds"] is True
    d = np.mean(pooled_terl) - np.mean(pooled_exp)
    assert f"{d:+.1f}" in row["pooled"]["effect"]
    power = welch_power(d, np.std(pooled_terl, ddof=1), np.std(pooled_exp, ddof=1), 10)
    assert f"probability {power:.2f}" in row["cause"] and "smaller than 10 seeds" in row["cause"]
    table = evidence_markdown(rows, "all 20 seeds pooled")
    assert "| claim | seeds 0–9 | seeds 10–19 | all 20 seeds pooled | measured cause |" in table


def test_a_claim_without_its_effect_in_the_pooled_seeds_is_listed_as_no_effect():
    worse, better = np.arange(10.0), np.arange(10.0) + 50  # "better" is higher: no effect
    sets = {"a": [_comparison("y_TERL<EXP", better, worse)]}
    (row,) = evidence_rows(sets, [_comparison("y_TERL<EXP", better, worse)], one_set=10)
    assert row["pooled"]["holds"] is False
    assert row["cause"].startswith("the other way round on the 10 seeds pooled")


def test_a_higher_is_better_claim_is_powered_in_its_own_direction():
    """The iCub's first-500 reward claim (TERL>EXP): a TERL reward far above EXP's is a
    sure pass; the same numbers as a lower-is-better claim would never pass."""
    terl, exp = np.linspace(-0.25, -0.15, 10), np.linspace(-0.42, -0.40, 10)
    high = claim("icub_C_first500_TERL>EXP", "3.5", "q", comparison(terl, exp, "TERL", "EXP"))
    high["holds"] = True
    sets = {"a": [dict(high, holds=False)]}  # listed because it fails on set "a"
    (row,) = evidence_rows(sets, [high], one_set=10)
    assert "probability 1.00" in row["cause"]
    low = dict(high, claim="icub_C_first500_TERL<EXP")
    (row,) = evidence_rows({"a": [dict(low, holds=False)]}, [dict(low, holds=False)], one_set=10)
    assert "probability 0.00" in row["cause"]


def test_an_expert_use_claim_reports_the_patterns_seen_and_the_majority_chance():
    per_seed = {s: k for s, k in enumerate(["same"] * 12 + ["copy"] * 8)}
    pooled = claim(
        "fig5_same", "3.2", "q", expert_use([k == "same" for k in per_seed.values()], 0.1, "d")
    )
    pooled["per_seed"] = per_seed
    one = claim("fig5_same", "3.2", "q", expert_use([True] * 3 + [False] * 7, 0.1, "d"))
    (row,) = evidence_rows({"10–19": [one]}, [pooled], one_set=10)
    assert row["per_set"]["10–19"]["effect"] == "3 of 10"
    assert "60% of the 20 seeds pooled (same 12, copy 8)" in row["cause"]
    assert f"{stats.binom.sf(5, 10, 0.6):.2f}" in row["cause"]


def test_pooled_tables_stack_every_set_of_the_tests_they_all_have():
    t = pa.table({"seed": [0, 1]})
    u = pa.table({"seed": [2, 3]})
    pooled = pooled_tables([{"same": t, "icub": t}, {"same": u}])
    assert list(pooled) == ["same"] and pooled["same"].column("seed").to_pylist() == [0, 1, 2, 3]


def test_trap_share_counts_the_first_trials_of_C_that_end_on_the_other_target():
    n = 1200
    table = pa.table(
        {
            "model": ["TERL"] * n + ["TERL"] * 10,
            "phase": ["learn"] * n + ["after"] * 10,
            "task": ["C"] * n + ["C"] * 10,
            "trial": list(range(n)) + list(range(10)),
            "outcome": ["other" if i % 4 == 0 or i >= 1000 else "target" for i in range(n)]
            + ["other"] * 10,
        }
    )
    assert trap_share(table, "TERL") == pytest.approx(0.25)  # trials >= 1000, frozen: out
    assert np.isnan(trap_share(table, "EXP"))


def test_a_first_task_claim_points_at_the_spread_where_its_gain_appears():
    def gain(mean, half):
        return {"mean": mean, "low": mean - half, "high": mean + half}

    first_task = [
        {"test": "same", "actor_bias_init": b, "gain_vs_EXP": gain(m, 60.0)}
        for b, m in ((0.5, 135.0), (0.1, 11.6), (0.3, 3.6), (1.0, 169.0))
    ]
    stat = comparison(np.arange(10.0), np.arange(10.0) + 1, "TERL", "EXP")
    c = claim("first_task_same_TERL<EXP", "3.2", "q", dict(stat, holds=False))
    (row,) = evidence_rows({"a": [c]}, [c], one_set=10, first_task=first_task)
    assert "actor_bias_init = 0.1: -11.6 [-71.6, +48.4]" in row["cause"]
    assert "below 0 from 0.5 on" in row["cause"]


def test_a_comparison_in_the_claimed_direction_but_not_significant_pooled():
    rng = np.random.default_rng(1)
    terl, exp = 148 + rng.normal(0, 15, 30), 150 + rng.normal(0, 15, 30)
    c = _comparison("x_TERL<EXP", terl, exp)
    assert not c["holds"] and terl.mean() < exp.mean()
    (row,) = evidence_rows({"a": [c]}, [c], one_set=10)
    assert row["cause"].startswith("not significant on the 30 seeds pooled either")


def _interleaved_table(cluster_experts, early_steps, late_steps=50, n=600, E=6):
    """Two seeds of an interleaved test: trial i learns task 'ABCDEF'[i % 6]; TERL's actor
    g^L puts all of a task's weight on ``cluster_experts[task]`` before trial 100 and on
    expert 5 after it (outside the window: must not count); steps ``early_steps[model]``
    before trial 500, ``late_steps`` from it."""
    cols = {k: [] for k in ("model", "seed", "phase", "task", "trial", "steps", "actor_learning")}
    for model in ("TERL", "EXP"):
        for seed in (0, 1):
            for i in range(n):
                task = "ABCDEF"[i % 6]
                g = np.zeros(E)
                g[cluster_experts[task] if i < 100 else 5] = 1.0
                for key, value in (
                    ("model", model),
                    ("seed", seed),
                    ("phase", "learn"),
                    ("task", task),
                    ("trial", i),
                    ("steps", early_steps[model] + seed if i < 500 else late_steps),
                    ("actor_learning", list(g)),
                ):
                    cols[key].append(value)
    return pa.table(cols)


def test_interleaved_sharing_splits_the_gain_and_measures_cluster_overlap_by_hand():
    # tasks of cluster A (A, C, E) learn on expert 0, those of cluster B on expert 1
    by_cluster = {"A": 0, "C": 0, "E": 0, "B": 1, "D": 1, "F": 1}
    s = interleaved_sharing(_interleaved_table(by_cluster, {"TERL": 100, "EXP": 150}))
    assert s["early"] == pytest.approx(-50.0) and s["late"] == pytest.approx(0.0)
    assert s["same_cluster"] == pytest.approx(1.0) and s["other_cluster"] == pytest.approx(0.0)
    # every task on its own expert (E, F share expert 5 only after trial 100: not counted)
    own = {t: k for k, t in enumerate("ABCDEF") if k < 5} | {"F": 4}
    s = interleaved_sharing(_interleaved_table(own, {"TERL": 160, "EXP": 150}))
    assert s["early"] == pytest.approx(10.0)
    assert s["same_cluster"] == pytest.approx(0.0)
    assert s["other_cluster"] == pytest.approx(1 / 9)  # E and F's pair, 1 of 9 across


def test_only_the_interleaved_claim_gets_the_sharing_cause():
    sharing = {"early": -30.0, "late": 1.0, "same_cluster": 0.31, "other_cluster": 0.04}
    terl, exp = np.arange(10.0), np.arange(10.0) + 5

    def causes(sharing):
        claims = [
            _comparison("interleaved_TERL<EXP", exp, terl),
            _comparison("y_TERL<EXP", exp, terl),
        ]
        rows = evidence_rows({"a": claims}, claims, one_set=10, sharing=sharing)
        return {r["claim"]: r["cause"] for r in rows}

    cause = causes(sharing)
    assert (
        "-30.0 steps over the first 500 trials and +1.0 over the rest; the gain is in the early"
        in cause["interleaved_TERL<EXP"]
    )
    assert (
        "share 0.31 of TERL's actor learning responsibility (two of different clusters 0.04): more than across"
        in cause["interleaved_TERL<EXP"]
    )
    assert "cluster" not in cause["y_TERL<EXP"]
    cause = causes(dict(sharing, same_cluster=0.04, late=-20.0))["interleaved_TERL<EXP"]
    assert "no more than across clusters" in cause and "the gain is in the early" not in cause

"""Transfer metrics and the Table 1 verdicts on hand-made data with known answers."""

import numpy as np
import pytest

from terl.analysis.metrics import auc, forward_transfer, normalised_performance, task_metrics
from terl.analysis.verdicts import forgetting_letter, learning_letter, table1

from conftest import synthetic_table


def test_auc_of_known_curves():
    assert auc(np.full(100, 0.5)) == pytest.approx(0.5)
    assert auc(np.linspace(0, 1, 101)) == pytest.approx(0.5)
    perf = normalised_performance([600, 300, 0], 600)
    np.testing.assert_allclose(perf, [0.0, 0.5, 1.0])
    assert auc(perf) == pytest.approx(0.5)


def test_forward_transfer_definition():
    assert forward_transfer(0.75, 0.5) == pytest.approx(0.5)
    assert forward_transfer(0.5, 0.5) == pytest.approx(0.0)
    assert forward_transfer(0.25, 0.5) == pytest.approx(-0.5)


def test_task_metrics_on_hand_made_curves():
    ones = np.ones((4, 60))
    table = synthetic_table(
        "similar",
        {
            ("EXP", "learn", 0, "C"): 300 * ones,
            ("EXP", "learn", 1, "D"): 300 * ones,
            ("TERL", "learn", 0, "C"): 300 * ones,
            ("TERL", "learn", 1, "D"): 150 * ones,
            ("TERL", "before", 0, "C"): 60 * ones[:, :5],
            ("TERL", "after", 1, "C"): 120 * ones[:, :5],
        },
    )
    rows = {(r["model"], r["task"]): r for r in task_metrics(table, 600)}
    terl_d = rows[("TERL", "D")]
    assert terl_d["first50"] == 150 and terl_d["jumpstart"] == 150
    assert terl_d["auc"] == pytest.approx(0.75)
    assert terl_d["forward_transfer"] == pytest.approx((0.75 - 0.5) / 0.5)
    assert rows[("TERL", "C")]["forgetting"] == pytest.approx((540 - 480) / 600)
    assert rows[("EXP", "D")]["forward_transfer"] == 0.0


@pytest.mark.parametrize("shift,letter", [(-100, "G"), (100, "B"), (0, "N")])
def test_learning_letters(shift, letter):
    rng = np.random.default_rng(1)
    exp = rng.normal(300, 20, 10)
    model = exp + shift + rng.normal(0, 20, 10) if shift else rng.normal(300, 20, 10)
    assert learning_letter(model, exp)[0] == letter


def test_learning_letter_on_rewards_prefers_higher():
    rng = np.random.default_rng(4)
    exp = rng.normal(0.9, 0.02, 10)
    assert learning_letter(exp - 0.4, exp, higher_is_better=True)[0] == "B"
    assert learning_letter(np.minimum(exp + 0.05, 1), exp, higher_is_better=True)[0] == "G"


def test_forgetting_letters():
    rng = np.random.default_rng(2)
    before = rng.normal(45, 5, 10)
    assert forgetting_letter(before, before + 200 + rng.normal(0, 10, 10))[0] == "B"
    assert forgetting_letter(before, before + rng.normal(0, 5, 10))[0] == "G"
    assert forgetting_letter(before, before - 30 + rng.normal(0, 5, 10))[0] == "G"  # better after
    letter, t, p = forgetting_letter(before, before.copy())  # unchanged skill, same trials
    assert letter == "G" and np.isnan(t) and np.isnan(p)


def test_table1_from_synthetic_similar_test():
    rng = np.random.default_rng(3)
    s = lambda mean, n=50: np.clip(rng.normal(mean, 10, (10, n)), 1, 600)  # noqa: E731
    table = synthetic_table(
        "similar",
        {
            **{(m, "learn", 0, "C"): s(300) for m in ("SIM", "EXP", "TERL")},
            ("SIM", "learn", 1, "D"): s(150),
            ("EXP", "learn", 1, "D"): s(300),
            ("TERL", "learn", 1, "D"): s(200),
            **{(m, "before", 0, "C"): s(45, 5) for m in ("SIM", "EXP", "TERL")},
            ("SIM", "after", 1, "C"): s(300, 5),
            ("EXP", "after", 1, "C"): s(45, 5),
            ("TERL", "after", 1, "C"): s(45, 5),
        },
    )
    cells = {(c["model"], c["criterion"]): c for c in table1({"similar": table})}
    assert len(cells) == 6
    assert cells[("SIM", "learning speed")]["ours"] == "G"
    assert cells[("TERL", "learning speed")]["ours"] == "G"
    exp = cells[("EXP", "learning speed")]  # the yardstick: reported, never tested
    assert exp["match"] is None and exp["p_value"] is None and "by definition" in exp["statistic"]
    assert cells[("SIM", "forgetting")]["ours"] == "B"
    assert cells[("TERL", "forgetting")]["ours"] == "G" and cells[("TERL", "forgetting")]["match"]
    assert all(cells[k]["match"] for k in cells if k != ("EXP", "learning speed"))


def test_curves_group_rows_in_any_order():
    """summary.curves: one (seeds, trials) array per (model, block, task), keys in MODELS
    order, then block, then task; rows sorted by seed and trial whatever the table's row
    order; seeds cut to the shortest; other phases and unknown models left out."""
    from terl.analysis.summary import curves

    rng = np.random.default_rng(0)
    blocks = {
        ("TERL", "learn", 1, "B"): rng.integers(1, 600, (3, 5)),
        ("TERL", "learn", 0, "C"): rng.integers(1, 600, (3, 4)),
        ("EXP", "learn", 0, "C"): rng.integers(1, 600, (2, 4)),
        ("SIM", "before", 0, "C"): rng.integers(1, 600, (2, 4)),
        ("OTHER", "learn", 0, "C"): rng.integers(1, 600, (2, 4)),
    }
    table = synthetic_table("similar", blocks)
    table = table.take(rng.permutation(len(table)))
    short = table.filter(
        ~(
            (np.asarray(table["model"]) == "TERL")
            & (np.asarray(table["block"]) == 1)
            & (np.asarray(table["seed"]) == 2)
            & (np.asarray(table["trial"]) == 4)
        )
    )
    got = curves(short)
    assert list(got) == [("EXP", 0, "C"), ("TERL", 0, "C"), ("TERL", 1, "B")]
    np.testing.assert_array_equal(got[("EXP", 0, "C")], blocks[("EXP", "learn", 0, "C")])
    np.testing.assert_array_equal(got[("TERL", 0, "C")], blocks[("TERL", "learn", 0, "C")])
    np.testing.assert_array_equal(got[("TERL", 1, "B")], blocks[("TERL", "learn", 1, "B")][:, :4])
    assert list(curves(short, "before")) == [("SIM", 0, "C")]
    rewards = curves(short, value="outcome")[("EXP", 0, "C")]
    assert rewards.dtype == object and set(rewards.ravel()) <= {"target", "timeout"}
    assert curves(short, "after") == {}

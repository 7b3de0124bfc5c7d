"""The paper's Table 1 rebuilt from our data, with the statistic behind each letter.

Learning speed (L.), for SIM, EXP and TERL on the second task of the *same*,
*similar* and *different* tests (and TERL and EXP on task C of the 3D *icub*
test): the per-seed mean reaching time over its first 50 trials (icub: the
mean reward over its first 500) against EXP's, Welch's t-test at alpha = 0.05 — ``G``
significantly faster than EXP, ``B`` significantly slower, ``N`` not
different; EXP itself is ``N`` by definition.

Catastrophic forgetting (C.f.): the first task's frozen-test reaching time
after learning the second task against right after learning it, paired t-test
over seeds — ``B`` if significantly worse after, else ``G``.

A cell where our letter differs from the paper's is reported as such; the
criterion is never adjusted to make it pass.
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa

from .stats import paired, welch
from .summary import curves

ALPHA = 0.05
WINDOW = 50
#: test -> (per-trial measure of learning speed, trials compared, higher is better).  The 3D
#: test compares the reward of the first 500 of its 5000 trials: its trials also end when the
#: hand touches the obstacle or the other target, so a short trial is not a success there.
LEARNING_MEASURES = {"icub": ("reward", 500, True)}
TESTS = ("same", "similar", "different", "icub")
VERDICT_MODELS = ("SIM", "EXP", "TERL")

#: Table 1 of the paper: (test, model) -> (learning speed, catastrophic forgetting).
PAPER_TABLE1 = {
    ("same", "SIM"): ("G", "G"),
    ("same", "EXP"): ("N", "G"),
    ("same", "TERL"): ("G", "G"),
    ("similar", "SIM"): ("G", "B"),
    ("similar", "EXP"): ("N", "G"),
    ("similar", "TERL"): ("G", "G"),
    ("different", "SIM"): ("B", "B"),
    ("different", "EXP"): ("N", "G"),
    ("different", "TERL"): ("N", "G"),
    # Sec. 3.5 (Figs. 12-13): TERL learns C much faster than EXP and keeps B.
    ("icub", "EXP"): ("N", "G"),
    ("icub", "TERL"): ("G", "G"),
}


def finite_or_none(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def learning_letter(
    model_first50, exp_first50, alpha: float = ALPHA, higher_is_better: bool = False
) -> tuple[str, float, float]:
    """(letter, Welch t statistic, p-value); G = significantly better than EXP (lower
    reaching time, or higher reward with ``higher_is_better``)."""
    t, p = welch(model_first50, exp_first50)
    if not (p < alpha):  # also when the test is undefined (no variance)
        return "N", float(t), float(p)
    better = np.mean(model_first50) < np.mean(exp_first50)
    return ("G" if better != higher_is_better else "B"), float(t), float(p)


def forgetting_letter(before, after, alpha: float = ALPHA) -> tuple[str, float, float]:
    """(letter, paired t statistic, p-value); B only if significantly worse after.

    Identical before and after (an unchanged skill replayed on the same trials) is G
    with no statistic."""
    if np.array_equal(after, before):
        return "G", float("nan"), float("nan")
    t, p = paired(after, before)
    worse = np.mean(after) > np.mean(before)
    return ("B" if p < alpha and worse else "G"), float(t), float(p)


def table1(tables: dict[str, pa.Table]) -> list[dict]:
    """One entry per Table 1 cell present in ``tables`` ({test name: results table})."""
    cells = []
    for test in TESTS:
        if test not in tables:
            continue
        measure, window, higher = LEARNING_MEASURES.get(test, ("steps", WINDOW, False))
        learn, before, after = (
            curves(tables[test]),
            curves(tables[test], "before"),
            curves(tables[test], "after"),
        )
        speed = learn if measure == "steps" else curves(tables[test], value=measure)
        for model in VERDICT_MODELS:
            if (test, model) not in PAPER_TABLE1:
                continue
            paper_l, paper_c = PAPER_TABLE1[(test, model)]
            second = speed.get((model, 1, _task(learn, 1)))
            exp_second = speed.get(("EXP", 1, _task(learn, 1)))
            if second is not None and exp_second is not None:
                m, e = second[:, :window].mean(axis=1), exp_second[:, :window].mean(axis=1)
                yardstick = model == "EXP"  # no test of EXP against itself, no match counted
                if yardstick:
                    letter, t, p = "N", float("nan"), float("nan")
                    statistic = "none: EXP is the learning-from-scratch reference (N by definition)"
                else:
                    letter, t, p = learning_letter(m, e, higher_is_better=higher)
                    statistic = f"Welch t ({measure}, second task, first {window} trials vs EXP)"
                cells.append(
                    _cell(
                        test,
                        model,
                        "learning speed",
                        letter,
                        paper_l,
                        statistic,
                        t,
                        p,
                        {"model_mean": float(m.mean()), "exp_mean": float(e.mean())},
                        by_definition=yardstick,
                    )
                )
            first_task = _task(learn, 0)
            b, a = before.get((model, 0, first_task)), after.get((model, 1, first_task))
            if b is not None and a is not None:
                bm, am = b.mean(axis=1), a.mean(axis=1)
                letter, t, p = forgetting_letter(bm, am)
                cells.append(
                    _cell(
                        test,
                        model,
                        "forgetting",
                        letter,
                        paper_c,
                        "paired t (first task after vs before, frozen trials)",
                        t,
                        p,
                        {"before_mean": float(bm.mean()), "after_mean": float(am.mean())},
                    )
                )
    return cells


def _task(learn: dict, block: int) -> str | None:
    return next((task for (_, b, task) in learn if b == block), None)


def _cell(
    test, model, criterion, ours, paper, statistic, t, p, values, by_definition: bool = False
) -> dict:
    """A Table 1 cell; a ``by_definition`` cell (EXP's learning speed) is not a finding, so its
    ``match`` is None."""
    return {
        "test": test,
        "model": model,
        "criterion": criterion,
        "ours": ours,
        "paper": paper,
        "match": None if by_definition else ours == paper,
        "statistic": statistic,
        "t": finite_or_none(t),
        "p_value": finite_or_none(p),
        **values,
    }

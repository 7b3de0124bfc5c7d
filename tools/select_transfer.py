"""Choose the `reproduce` defaults of decision D75, D85 or D96 (docs/decisions.md) by its rule.

Runs (or resumes) one `terl sweep` per 2D test over the decision's candidates
(``tools/transfer_candidates.toml``, D75; ``tools/freeze_candidates.toml``, D85;
``tools/freeze_after_candidates.toml``, D96) on the selection seeds (0-9), scores every
candidate by D75's rule (D85 and D96 use it unchanged), prints
the table and the ranking, and writes ``OUT/selection.json`` and ``OUT/sensitivity.png``
(TERL - EXP per candidate and test, with 95% intervals).  The rule is fixed in
decisions.md; this script only applies it.  The 3D check of the winner (and D96's
Meta-World check) is a separate run (``terl run icub --set ...``,
``terl run metaworld-interleaved --set ...``), as the rule says.

    python tools/select_transfer.py --out runs/select-d75
    python tools/select_transfer.py --decision D85 --out runs/select-d85
    python tools/select_transfer.py --decision D96 --out runs/select-d96
    python tools/select_transfer.py --out runs/select-d75 --seeds 0-3   # a quick look
    python tools/select_transfer.py --out runs/select-d75 --write-docs  # + docs/figures/

``--write-docs`` copies the sensitivity figure to ``docs/figures/d75_sensitivity.png``
(``d85_...``) and the scores to ``docs/d75_selection.json`` (``d85_...``) of this checkout
(docs/results.md shows the figures).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from terl.analysis.claims import all_claims, fig5_claims, overall_per_seed
from terl.analysis.history import lock_ins
from terl.analysis.stats import t_interval
from terl.analysis.verdicts import table1
from terl.experiments.protocols import parse_seeds
from terl.studies.reproduce import SENSITIVITY_FIGURES
from terl.studies.sweep import Sweep, grid_file_variants, run_sweeps

#: decision -> its candidates (a `terl sweep` grid file)
GRIDS = {
    "D75": Path(__file__).with_name("transfer_candidates.toml"),
    "D85": Path(__file__).with_name("freeze_candidates.toml"),
    "D96": Path(__file__).with_name("freeze_after_candidates.toml"),
}
TESTS = ("same", "similar", "different", "six-tasks", "interleaved")
#: D75's score: claim keys of the claims report, plus "no lock-in"
SCORED = (
    "six_tasks_TERL<EXP",
    "interleaved_TERL<EXP",
    "six TERLs<TERL mean",
    "interleaved TERLs<TERL mean",
    "no TERL lock-in",
    "six_tasks_transfer_A->C",
    "six_tasks_transfer_A->E",
    "six_tasks_transfer_B->D",
    "six_tasks_transfer_B->F",
)
MODELS = ("SIM", "EXP", "TERL", "TERLs")


def score(tables: dict) -> dict:
    """One candidate's admissibility inputs and score (D75)."""
    claims = {c["claim"]: c for c in all_claims(tables)}
    mean = {
        (t, m): float(overall_per_seed(tables[t], m).mean())
        for t in ("six-tasks", "interleaved")
        for m in MODELS
    }
    locked = lock_ins(tables["six-tasks"]) + lock_ins(tables["interleaved"])
    held = {
        "six TERLs<TERL mean": mean["six-tasks", "TERLs"] < mean["six-tasks", "TERL"],
        "interleaved TERLs<TERL mean": mean["interleaved", "TERLs"] < mean["interleaved", "TERL"],
        "no TERL lock-in": not locked,
    }
    held.update({k: bool(claims[k]["holds"]) for k in SCORED if k in claims})
    cells = [c for c in table1(tables) if c["test"] in ("same", "similar", "different")]
    return {
        "table1_mismatches": [
            f"{c['test']} {c['model']} {c['criterion']}" for c in cells if c["match"] is False
        ],
        "fig5": {c["claim"]: c["holds"] for c in fig5_claims(tables)},
        "scored": {k: held.get(k, False) for k in SCORED},
        "score": sum(held.get(k, False) for k in SCORED),
        "claims_held": sum(bool(c["holds"]) for c in claims.values()),
        "claims": len(claims),
        "terl_mean": (mean["six-tasks", "TERL"] + mean["interleaved", "TERL"]) / 2,
        "means": {f"{t} {m}": v for (t, m), v in mean.items()},
        "lock_ins": [list(x) for x in locked],
        "difference": differences(tables),
    }


def differences(tables: dict) -> dict:
    """TERL - EXP per test: second-task first-50 (two-task tests), mean reaching time per
    learning trial (six-task, interleaved); mean and 95% t interval over seeds."""
    from terl.analysis.claims import first50
    from terl.analysis.summary import curves

    out = {}
    for test, table in tables.items():
        if test in ("six-tasks", "interleaved"):
            d = overall_per_seed(table, "TERL") - overall_per_seed(table, "EXP")
        else:
            learn = curves(table)
            second = next(t for (_, b, t) in learn if b == 1)
            d = first50(learn, "TERL", 1, second) - first50(learn, "EXP", 1, second)
        m, half = t_interval(d)
        out[test] = {"mean": m, "low": m - half, "high": m + half}
    return out


def n_changed(variant, variants) -> int:
    base = dict(variants[0].fields)
    return sum(base.get(k) != v for k, v in variant.fields)


def ranking(scores: dict, variants) -> list[str]:
    """D75: the admissible candidates, best first (score, claims held, lower TERL mean,
    fewer fields changed from the first candidate)."""
    first = variants[0].name
    held_by_first = {k for k, v in scores[first]["fig5"].items() if v}
    admissible = [
        c
        for c in scores
        if not scores[c]["table1_mismatches"] and all(scores[c]["fig5"][k] for k in held_by_first)
    ]
    changed = {v.name: n_changed(v, variants) for v in variants}
    return sorted(
        admissible,
        key=lambda c: (
            -scores[c]["score"],
            -scores[c]["claims_held"],
            scores[c]["terl_mean"],
            changed[c],
        ),
    )


def sensitivity_figure(scores: dict, path: Path, decision: str) -> None:
    fig, axes = plt.subplots(1, len(TESTS), figsize=(3.0 * len(TESTS), 3.2), sharey=False)
    names = list(scores)
    for ax, test in zip(axes, TESTS):
        d = [scores[n]["difference"][test] for n in names]
        y = np.arange(len(names))
        ax.errorbar(
            [x["mean"] for x in d],
            y,
            xerr=[[x["mean"] - x["low"] for x in d], [x["high"] - x["mean"] for x in d]],
            fmt="o",
            color="k",
            capsize=3,
        )
        ax.axvline(0, color="grey", lw=0.8)
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        ax.set_title(test)
        ax.set_xlabel("TERL − EXP [steps]")
    fig.suptitle(
        f"{decision} candidates: TERL − EXP (second task's first 50 trials; six-task and "
        "interleaved: every trial), mean and 95% t interval over seeds",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--decision", choices=sorted(GRIDS), default="D75")
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--workers", type=int)
    parser.add_argument(
        "--write-docs",
        action="store_true",
        help="also copy the sensitivity figure and the scores into docs/",
    )
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    variants, baseline = grid_file_variants(GRIDS[args.decision])
    sweeps = [
        (
            Sweep(test, variants, "reproduce", tuple(seeds), MODELS, None, (), baseline),
            args.out / test,
        )
        for test in TESTS
    ]
    results = run_sweeps(sweeps, args.workers, label="select", summary=False)
    scores = {
        v.name: score({test: results[args.out / test][v.name] for test in TESTS}) for v in variants
    }
    order = ranking(scores, variants)
    for name, s in scores.items():
        missed = [k for k, v in s["scored"].items() if not v]
        print(
            f"{name}: Table 1 mismatches {s['table1_mismatches'] or 'none'}; score "
            f"{s['score']}/{len(SCORED)} (missed {missed}); claims {s['claims_held']}/"
            f"{s['claims']}; TERL mean {s['terl_mean']:.1f}; lock-ins {len(s['lock_ins'])}; "
            f"Fig. 5 {s['fig5']}"
        )
    print(f"ranking (admissible, best first): {order}")
    sensitivity_figure(scores, args.out / "sensitivity.png", args.decision)
    (args.out / "selection.json").write_text(
        json.dumps({"seeds": list(seeds), "scores": scores, "ranking": order}, indent=2)
    )
    if args.write_docs:
        import shutil

        docs = Path(__file__).resolve().parents[1] / "docs"
        figure, _ = SENSITIVITY_FIGURES[args.decision]
        shutil.copy(args.out / "sensitivity.png", docs / "figures" / figure)
        shutil.copy(args.out / "selection.json", docs / f"{args.decision.lower()}_selection.json")


if __name__ == "__main__":
    main()

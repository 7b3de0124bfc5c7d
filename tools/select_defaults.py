"""Choose the `reproduce` defaults of the issue-8 switches by the rule of decisions.md, rows
39 and 39b.

Runs (or resumes) the five 2D experiments for every candidate on the selection seeds
(0-9), scores each candidate on the seven targets, and prints the table and the winner;
``OUT/selection.json`` keeps the scores.  The rule is fixed here and in decisions.md;
this script only applies it.

    python tools/select_defaults.py --out runs/select            # run + score
    python tools/select_defaults.py --out runs/select --score-only
    python tools/select_defaults.py --out runs/select --run R4   # run some, score all
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from terl.analysis.claims import fig5_claims, first50, overall_per_seed
from terl.analysis.history import lock_ins
from terl.analysis.summary import curves
from terl.analysis.verdicts import table1
from terl.experiments.protocols import parse_seeds
from terl.experiments.store import load_results
from terl.studies.reproduce import reproduce

EXPERIMENTS = ("same", "similar", "different", "six-tasks", "interleaved")
#: candidate -> the --set overrides on top of `reproduce`; R0-R3: D39 (a copy after any
#: failed trial, failure_memory = 1), R4: D39b
CANDIDATES = {
    "R0": ("agent.recruit_copy=false", "agent.baseline_rate='one'", "agent.failure_memory=1.0"),
    "R1": ("agent.recruit_copy=true", "agent.baseline_rate='one'", "agent.failure_memory=1.0"),
    "R2": (
        "agent.recruit_copy=false",
        "agent.baseline_rate='main_expert'",
        "agent.failure_memory=1.0",
    ),
    "R3": (
        "agent.recruit_copy=true",
        "agent.baseline_rate='main_expert'",
        "agent.failure_memory=1.0",
    ),
    "R4": (
        "agent.recruit_copy=true",
        "agent.baseline_rate='main_expert'",
        "agent.failure_memory=0.1",
    ),
}


def score(tables) -> dict:
    mean = {
        (test, m): float(overall_per_seed(tables[test], m).mean())
        for test in ("six-tasks", "interleaved")
        for m in ("SIM", "EXP", "TERL", "TERLs")
    }
    first = {}
    for test in ("same", "similar"):
        learn = curves(tables[test])
        task = next(t for (_, b, t) in learn if b == 0)
        first[test] = {m: float(first50(learn, m, 0, task).mean()) for m in ("SIM", "EXP", "TERL")}
    locked = lock_ins(tables["six-tasks"]) + lock_ins(tables["interleaved"])
    targets = {
        "a six TERL<EXP": mean["six-tasks", "TERL"] < mean["six-tasks", "EXP"],
        "b six EXP<SIM": mean["six-tasks", "EXP"] < mean["six-tasks", "SIM"],
        "c six TERLs<TERL": mean["six-tasks", "TERLs"] < mean["six-tasks", "TERL"],
        "d interleaved TERL<EXP": mean["interleaved", "TERL"] < mean["interleaved", "EXP"],
        "e interleaved TERLs<TERL": mean["interleaved", "TERLs"] < mean["interleaved", "TERL"],
        "f no lock-in": not locked,
        "g first task TERL<=EXP,SIM": all(
            f["TERL"] <= min(f["EXP"], f["SIM"]) for f in first.values()
        ),
    }
    cells = [c for c in table1(tables) if c["test"] in ("same", "similar", "different")]
    return {
        "table1_mismatches": [
            f"{c['test']} {c['model']} {c['criterion']}" for c in cells if c["match"] is False
        ],
        "fig5": {c["claim"]: c["holds"] for c in fig5_claims(tables)},
        "targets": targets,
        "n_targets": sum(targets.values()),
        "terl_mean": (mean["six-tasks", "TERL"] + mean["interleaved", "TERL"]) / 2,
        "means": {f"{t} {m}": v for (t, m), v in mean.items()},
        "first_task": first,
        "lock_ins": locked,
    }


def choose(scores: dict) -> str | None:
    """The rule of docs/decisions.md D39 and D39b: admissible (Table 1 matches and the Fig. 5
    claims that hold for R0 hold), most targets, then the lower TERL mean, then fewer
    switches on."""
    held_by_r0 = {k for k, v in scores["R0"]["fig5"].items() if v}
    admissible = [
        c
        for c in scores
        if not scores[c]["table1_mismatches"] and all(scores[c]["fig5"][k] for k in held_by_r0)
    ]
    switches = {
        c: sum(o.endswith(("true", "'main_expert'", "=0.1")) for o in CANDIDATES[c])
        for c in CANDIDATES
    }
    return min(
        admissible,
        key=lambda c: (-scores[c]["n_targets"], scores[c]["terl_mean"], switches[c]),
        default=None,
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--score-only", action="store_true")
    parser.add_argument(
        "--run", help="comma-separated candidates to run (default: all); the others are only scored"
    )
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    to_run = set(args.run.split(",")) if args.run else set(CANDIDATES)
    scores = {}
    for name, overrides in CANDIDATES.items():
        out = args.out / name
        if not args.score_only and name in to_run:
            reproduce(
                out,
                EXPERIMENTS,
                seeds,
                overrides=overrides,
                command=f"tools/select_defaults.py ({name})",
            )
        scores[name] = score({e: load_results(out / e) for e in EXPERIMENTS})
    winner = choose(scores)
    for name, s in scores.items():
        print(
            f"{name} {' '.join(CANDIDATES[name])}: Table 1 mismatches "
            f"{s['table1_mismatches'] or 'none'}; targets {s['n_targets']}/7 "
            f"{[k for k, v in s['targets'].items() if not v]} missed; TERL mean "
            f"{s['terl_mean']:.1f}; lock-ins {len(s['lock_ins'])}; Fig. 5 {s['fig5']}"
        )
    print(f"chosen: {winner}")
    (args.out / "selection.json").write_text(
        json.dumps({"seeds": list(seeds), "scores": scores, "chosen": winner}, indent=2)
    )


if __name__ == "__main__":
    main()

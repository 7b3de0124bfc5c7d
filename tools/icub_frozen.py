"""Where the trained policies of an iCub run go: frozen trials of each lane's final agent.

A learning trial's reward mixes the policy with its exploration (with D71's clock,
a task that keeps failing explores from the first step of every trial); a frozen trial
(no learning; the exploitation phase up to M, then the schedule's rising noise) shows where
the policy itself takes the hand.  For every lane of RUN_DIR, runs ``--trials`` frozen
trials of each task from the lane's saved final agent and prints, per task, how many end on
the target, on the other target, on A, or by timeout, with the median number of steps of
each outcome.  ``--json FILE`` also writes the table.

    python tools/icub_frozen.py runs/icub-reproduce-XXXX --trials 100
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def frozen_outcomes(config, run_dir: Path, model: str, seed: int, task: int, trials: int) -> dict:
    """{outcome: (trials, median steps or None)} of ``trials`` frozen trials of ``task``, from
    a fresh lane holding the saved final agent (so each task's trials draw the same streams)."""
    from terl.engine.records import OUTCOMES
    from terl.experiments.lane import Lane

    out = Lane.trained(config, run_dir, model, seed).trials(np.full(trials, task), False)
    table = {}
    for code, name in enumerate(OUTCOMES):
        steps = out["steps"][out["outcome"] == code]
        table[name] = (len(steps), int(np.median(steps)) if len(steps) else None)
    return table


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    from terl.config import Config
    from terl.experiments.store import agent_path

    config = Config.from_toml(args.run_dir / "config.toml")
    lanes = [
        (m, s)
        for m in config.experiment.models
        for s in config.experiment.seeds
        if agent_path(args.run_dir, m, s).exists()
    ]
    rows = []
    for model, seed in lanes:
        for task, name in enumerate(config.experiment.tasks):
            row = frozen_outcomes(config, args.run_dir, model, seed, task, args.trials)
            rows.append({"model": model, "seed": seed, "task": name, **row})
            print(
                f"{model:5s} seed {seed:2d} task {name}: "
                + "  ".join(f"{k} {n:3d} ({'-' if s is None else s})" for k, (n, s) in row.items()),
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

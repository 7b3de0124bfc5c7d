"""Where a learned Meta-World goal fails again inside its block (D97's question): a lane's
first learning block replayed trial by trial, with the tcp's distance to the goal logged at
every step, beside the lane's stored records (the replay must give the stored trial lengths,
or the tool stops: it would be looking at another lane).

For each trial of ``--trials`` it prints the steps, the outcome, the tcp's closest approach
to the goal and the step of it, M (the end of the exploitation phase, the noise's schedule,
docs/spec.md §3.2), the tcp's distance at step M and ``rest``; then, over the whole block,
``rest`` of the successes and the closest approach of the failures.  ``rest``: where the actor's action of a
trial's last step (a^A, without the noise) would bring the tcp to rest, as a distance from
the goal.  Meta-World's success radius is 5 cm.  Needs
Meta-World (``pip install 'terl[metaworld]'``); about a minute per 250 trials here.

    python tools/metaworld_near_miss.py RUN_DIR --model TERL --seed 4 --trials 84-100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow.compute as pc

from terl.config import Config
from terl.engine.records import OUTCOMES, trace_width
from terl.experiments.lane import Lane
from terl.experiments.store import lane_path, load_results
from terl.kernel.equations import exploitation_steps


def trial_range(text: str) -> range:
    first, _, last = text.partition("-")
    return range(int(first), int(last or first) + 1)


def replay_first_block(run_dir: Path, model: str, seed: int):
    """Per trial of the lane's first learning block: (steps, outcome, tcp distance per step,
    M, the distance from the goal at which the actor's last action would rest the tcp),
    checked against the stored records."""
    config = Config.from_toml(run_dir / "config.toml")
    if config.experiment.plant != "metaworld" or config.experiment.schedule != "sequential":
        sys.exit(f"{run_dir} is not a sequential metaworld run")
    if not lane_path(run_dir, model, seed).exists():
        sys.exit(f"{run_dir} has no finished lane {model} seed {seed}")
    table = load_results(run_dir)
    mask = pc.and_(
        pc.and_(pc.equal(table["model"], model), pc.equal(table["seed"], seed)),
        pc.and_(pc.equal(table["phase"], "learn"), pc.equal(table["block"], 0)),
    )
    stored = table.filter(mask).column("steps").to_numpy()
    lane = Lane(config, model, seed)
    env = lane.plant.env.unwrapped
    distances: list[float] = []
    offsets: list[np.ndarray] = []
    step = env.step

    def logged_step(action):
        out = step(action)
        distances.append(out[4]["tcp_distance"])
        offsets.append(env.inner.tcp_center - env.inner.data.mocap_pos[0])
        return out

    env.step = logged_step
    task = config.tasks.index(config.experiment.tasks[0])
    trials = []
    for i, expected in enumerate(stored):
        distances.clear()
        offsets.clear()
        M = int(exploitation_steps(lane.hp, lane.agent, task, True))  # this trial's
        trace = np.zeros((config.metaworld.timeout + 1, trace_width(3, lane.n_experts)))
        out = lane.trials(np.full(1, task), True, trace=trace)
        steps = int(out["steps"][0])
        if steps != expected:
            sys.exit(f"trial {i}: the replay took {steps} steps, the stored lane {expected}")
        outcome = OUTCOMES[out["outcome"][0]]
        # where the tcp would come to rest under the actor's action of the last step, a^A
        # (noise left out): its equilibrium point, less the mocap's offset from the tcp
        rest = lane.plant.action(trace[steps - 1, 6:9]) + offsets[-1]
        aim = float(np.linalg.norm(rest - env.goal))
        trials.append((steps, outcome, np.array(distances), M, aim))
    return trials


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--model", default="TERL")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", default="0-20", help="FIRST-LAST of the block to print")
    args = parser.parse_args(argv)
    trials = replay_first_block(args.run_dir, args.model, args.seed)
    print(f"{args.model} seed {args.seed}, first block; distances in cm")
    print("trial  steps  outcome  closest (step)    M  at M  rest")
    for i in trial_range(args.trials):
        if i >= len(trials):
            break
        steps, outcome, d, M, aim = trials[i]
        at_m = d[min(max(M, 1), len(d)) - 1]
        print(
            f"{i:5d}  {steps:5d}  {outcome:7s}  {100 * d.min():5.1f} ({d.argmin() + 1:3d})"
            f"  {M:5d}  {100 * at_m:4.1f}  {100 * aim:4.1f}"
        )
    rests = np.array([t[4] for t in trials if t[1] == "target"])
    closest = np.array([t[2].min() for t in trials if t[1] != "target"])
    print(
        f"successes: {len(rests)}; the actor's last action would rest the tcp "
        f"{100 * np.median(rests):.1f} cm from the goal (median; {100 * rests.min():.1f} "
        f"... {100 * rests.max():.1f}; {int(np.sum(rests > 0.04))} beyond 4 cm)"
    )
    if len(closest):
        print(
            f"failures: {len(closest)}, their closest approach {100 * np.median(closest):.1f} cm "
            f"(median; {100 * closest.min():.1f} ... {100 * closest.max():.1f}); "
            f"{int(np.sum(closest < 0.06))} came within 6 cm"
        )


if __name__ == "__main__":
    main()

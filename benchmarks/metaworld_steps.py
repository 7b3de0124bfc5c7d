"""Wall time per environment step on Meta-World's reach-v3 (the `metaworld` protocol), learning
included: the environment alone, and each model's lane (what `terl run metaworld` runs).

    python benchmarks/metaworld_steps.py                 # a table
    python benchmarks/metaworld_steps.py --json          # one JSON object
    python benchmarks/metaworld_steps.py --models TERL,EXP,SAC-ST --trials 20

Needs Meta-World (``terl[metaworld]``); the SAC rows need Stable-Baselines3
(``terl[baselines]``).  Each lane learns goal A (the protocol's first task) for ``--trials``
trials after a warm-up of ``--warmup`` trials (compilation, SB3's 100 random steps); the
number is wall seconds / environment steps of the timed trials, resets included.  The
environment alone steps uniformly random equilibrium points, resetting every 200 steps.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def environment_ms(steps: int = 2000) -> float:
    from terl import make_config
    from terl.engine.plants import make_metaworld_env

    env = make_metaworld_env(make_config("metaworld"))[0]
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    env.reset(options={"task": "A"})
    start = time.perf_counter()
    for t in range(1, steps + 1):
        _, _, terminated, truncated, _ = env.step(rng.uniform(low, high))
        if terminated or truncated or t % 200 == 0:
            env.reset(options={"task": "A"})
    return 1e3 * (time.perf_counter() - start) / steps


def lane_ms(model: str, trials: int, warmup: int) -> float:
    from terl import make_config
    from terl.experiments.lane import make_lane

    lane = make_lane(make_config("metaworld", seeds=[0], models=[model]), model, 0)
    lane.trials(np.zeros(warmup, np.int64), True)
    start = time.perf_counter()
    out = lane.trials(np.zeros(trials, np.int64), True)
    return 1e3 * (time.perf_counter() - start) / int(out["steps"].sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="TERL,EXP,SIM,SAC-FT,SAC-ST")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {"environment_ms_per_step": environment_ms()}
    for model in args.models.split(","):
        try:
            results[f"{model}_ms_per_step"] = lane_ms(model, args.trials, args.warmup)
        except Exception as err:  # a missing extra: name it, measure the rest
            results[f"{model}_ms_per_step"] = f"not measured: {err}"
    if args.json:
        print(json.dumps(results))
        return
    for key, value in results.items():
        print(f"{key:28s} {value:.3f}" if isinstance(value, float) else f"{key:28s} {value}")


if __name__ == "__main__":
    main()

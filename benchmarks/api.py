"""Per-step cost of the public agent (terl.TERL) against the compiled planar loop.

    python benchmarks/api.py            # a table
    python benchmarks/api.py --json     # one JSON object

Same seed, model (TERL, E = 10) and trials of task C of the `similar` test:

* ``compiled_us``: the compiled trial loop (arm + agent, no Python between steps);
* ``api_total_us``: ``terl.train`` driving ``gym.make("terl/PlanarArmReach-v0")`` (env step,
  Gymnasium wrappers, agent step, the per-trial record);
* ``api_agent_us``: of that, the time inside ``TERL.start`` / ``TERL.step``;

all in microseconds per control step (warm, compilation cached).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

TRIALS = 60


def compiled_us(config) -> float:
    from terl.experiments.lane import Lane

    lane = Lane(config, "TERL", 0)
    lane.trials(np.zeros(3, np.int64), True)
    start = time.perf_counter()
    steps = lane.trials(np.zeros(TRIALS, np.int64), True)["steps"].sum()
    return (time.perf_counter() - start) / steps * 1e6


class Timed:
    """Wraps an agent's start/step to accumulate the time spent inside them."""

    def __init__(self, agent):
        self.agent, self.seconds = agent, 0.0

    def __getattr__(self, name):
        return getattr(self.agent, name)

    def start(self, *args, **kwargs):
        t = time.perf_counter()
        out = self.agent.start(*args, **kwargs)
        self.seconds += time.perf_counter() - t
        return out

    def step(self, *args):
        t = time.perf_counter()
        out = self.agent.step(*args)
        self.seconds += time.perf_counter() - t
        return out


def api_us(config) -> tuple[float, float]:
    from terl import TERL, train

    env = gym.make("terl/PlanarArmReach-v0", config=config)
    agent = Timed(TERL(env.observation_space, env.action_space, n_tasks=2, seed=0))
    train(agent, env, tasks=["C"], trials=3, progress=False)
    agent.seconds = 0.0
    start = time.perf_counter()
    steps = train(agent, env, tasks=["C"], trials=TRIALS, progress=False).column("steps")
    total = time.perf_counter() - start
    n = int(np.sum(steps.to_numpy()))
    return total / n * 1e6, agent.seconds / n * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    from terl import make_config

    config = make_config("similar", seeds=[0], models=["TERL"])
    total, agent = api_us(config)
    result = {
        "compiled_us": round(compiled_us(config), 2),
        "api_total_us": round(total, 2),
        "api_agent_us": round(agent, 2),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>14}: {value:8.2f} us per step")


if __name__ == "__main__":
    main()

"""Compile (or load from the cache) what the tests run, one part per process:
``python tests/warmup.py planar|icub|agent``.

Numba compiles each trial loop once per machine and source (:mod:`terl._jit`); a loop
that inlines the whole agent takes a minute or more.  Under ``pytest -n 2`` both workers
would otherwise compile the same loop at once; ``conftest.py`` runs the parts side by side
before the workers start.  Each part runs a few trials of the path it compiles."""

import sys

import numpy as np


def short_lane(experiment: str):
    """A TERL lane of ``experiment``: 2 + 2 learning trials, 1 forgetting trial."""
    from terl import make_config
    from terl.experiments.lane import run_lane

    config = make_config(
        experiment,
        seeds=[1],
        models=["TERL"],
        overrides=["experiment.trials_per_task=[2, 2]", "experiment.forgetting_trials=1"],
    )
    run_lane(config, "TERL", 1)


def planar():
    short_lane("same")


def icub():
    import gymnasium as gym

    short_lane("icub")
    env = gym.make("terl/ICubReach-v0")
    env.reset(seed=0, options={"task": "B"})
    env.step(np.full(4, 0.5))


def agent():
    import gymnasium as gym

    from terl import TERL, train

    env = gym.make("terl/PlanarArmReach-v0")
    train(
        TERL(env.observation_space, env.action_space, n_tasks=2, seed=0),
        env,
        tasks=["C"],
        trials=1,
        progress=False,
    )


PARTS = {"planar": planar, "icub": icub, "agent": agent}

if __name__ == "__main__":
    PARTS[sys.argv[1]]()

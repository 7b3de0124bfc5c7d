"""Compile (or load from the cache) what the tests run, one part per process:
``python tests/warmup.py start|step|planar|icub|agent``; ``python tests/warmup.py done``
exits 0 once the cache holds every part (.ci/run waits for it, D90).

Numba compiles each function once per machine and source (:mod:`terl._jit`).  The
agent's two per-step functions take most of it (``agent_step`` ~24 s, ``agent_start``
~15 s on one core here, D91, D92) and every trial loop calls them (D86), so
``conftest.py`` compiles them first, side by side (parts ``start`` and ``step``), then the
loops that load them from the cache (``planar``, ``icub``, ``agent``), so that no two
pytest workers compile the same function at once.  The loops' parts run a few trials of
the path they compile."""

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


def public_agent():
    import gymnasium as gym

    from terl import TERL

    env = gym.make("terl/PlanarArmReach-v0")
    return TERL(env.observation_space, env.action_space, n_tasks=2, seed=0)


def agent_step_part(name: str):
    """``agent_start`` or ``agent_step`` through its compiled entry point ``name``
    (:func:`terl.engine.steps.compile_agent_step`)."""
    from terl.engine.steps import compile_agent_step

    a = public_agent()
    compile_agent_step(name, a.state, a.hp, a.grid, a.buf, a.rng)


#: the compiled entry points the parts compile (Numba's cache index names)
WARMED = (
    "equations.agent_start-",
    "equations.agent_step-",
    "planar.run_trials-",
    "icub.run_trials-",
    "steps.start-",
    "steps.step-",
)


def done():
    from terl._jit import cached

    sys.exit(0 if cached(*WARMED) else 1)


PARTS = {
    "start": lambda: agent_step_part("start"),
    "step": lambda: agent_step_part("step"),
    "planar": planar,
    "icub": icub,
    "agent": agent,
    "done": done,
}
#: the order of compilation: the parts of a stage side by side, a stage after the one before
STAGES = (("step", "start"), ("icub", "planar", "agent"))

if __name__ == "__main__":
    PARTS[sys.argv[1]]()

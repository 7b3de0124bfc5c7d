"""terl: reference implementation of TERL (Transfer Expert Reinforcement Learning).

Quick start, the paper's experiments::

    from terl import make_config, run_experiment, summary_table
    config = make_config("similar", seeds=range(3))
    results = run_experiment(config, out_dir="runs/similar")
    print(summary_table(results))

The agent on any multi-task Gymnasium environment::

    import gymnasium as gym
    from terl import TERL, train
    env = gym.make("terl/PlanarArmReach-v0")
    agent = TERL(env.observation_space, env.action_space, n_tasks=2, seed=0)
    table = train(agent, env, tasks=["C", "D"], trials=[400, 400])
"""

from ._version import __version__

from .config import Config, ConfigError  # noqa: E402
from .experiments.protocols import PROTOCOLS, make_config  # noqa: E402
from .experiments.runner import run_experiment  # noqa: E402
from .experiments.store import load_results  # noqa: E402
from .analysis.summary import summary_table  # noqa: E402
from . import envs  # noqa: E402,F401  (registers the Gymnasium environments)
from .agent import TERL  # noqa: E402
from .train import Callback, train  # noqa: E402

__all__ = ["Config", "ConfigError", "PROTOCOLS", "make_config", "run_experiment", "load_results",
           "summary_table", "TERL", "train", "Callback", "__version__"]

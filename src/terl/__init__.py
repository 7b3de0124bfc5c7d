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

from . import envs  # noqa: F401  (registers the Gymnasium environments)
from ._version import __version__
from .agent import TERL
from .analysis.summary import summary_table
from .config import Config, ConfigError
from .experiments.protocols import PROTOCOLS, make_config
from .experiments.runner import run_experiment
from .experiments.store import load_results
from .train import Callback, train

__all__ = [
    "PROTOCOLS",
    "TERL",
    "Callback",
    "Config",
    "ConfigError",
    "__version__",
    "load_results",
    "make_config",
    "run_experiment",
    "summary_table",
    "train",
]

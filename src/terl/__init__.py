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

import importlib
from typing import TYPE_CHECKING

from . import envs  # noqa: F401  (registers the Gymnasium environments)
from ._version import __version__
from .train import Callback, train  # eager: the submodule terl.train would shadow the function

#: the public names and the modules that define them, imported on first use (PEP 562): a
#: process that needs only part of the package (a lane's worker, ``terl config``) does not
#: pay for the rest (scipy.stats and matplotlib alone take ~1.5 s to import here)
_PUBLIC = {
    "PROTOCOLS": ".experiments.protocols",
    "TERL": ".agent",
    "Config": ".config",
    "ConfigError": ".config",
    "load_results": ".experiments.store",
    "make_config": ".experiments.protocols",
    "run_experiment": ".experiments.runner",
    "summary_table": ".analysis.summary",
}

if TYPE_CHECKING:  # the same names, for type checkers and readers
    from .agent import TERL
    from .analysis.summary import summary_table
    from .config import Config, ConfigError
    from .experiments.protocols import PROTOCOLS, make_config
    from .experiments.runner import run_experiment
    from .experiments.store import load_results


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'terl' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name], __name__), name)
    globals()[name] = value  # once
    return value


def __dir__():
    return sorted([*globals(), *_PUBLIC])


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

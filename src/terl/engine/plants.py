"""The plants a lane can drive: one interface for the planar arm, the iCub arm and any
Gymnasium environment.

A plant knows its number of actions (``n_joints``), the range of its own units that each
[0, 1] action entry spans (``action_span``: radians of desired joint angle on the arms,
the Box's units of a Gymnasium environment), the box its features span
(``low``, ``high``: joint angles [rad] for the arms, the observation entries for a
Gymnasium environment), how to check a config before any work (``validate``) and how
to run a block of trials of a lane's agent, filling the same per-trial records
(:class:`terl.engine.records.TrialRecords`) through the same compiled agent functions
(``run``).
"""

from __future__ import annotations

import numpy as np

from ..adapters import (
    MAX_FEATURES,
    action_bounds,
    inputs_from_spec,
    observation_inputs,
    to_action_space,
)
from ..config import Config, ConfigError
from ..envs.planar_arm import arm_params
from .planar import run_trials


class PlanarPlant:
    """The planar arm behind the plant interface; its trials run in the compiled loop."""

    n_joints = 2

    def __init__(self, config: Config, task_names):
        a = config.arm
        self.arm = arm_params(config)
        self.targets = np.array([config.targets[name] for name in task_names])
        self.radius, self.timeout = a.reach_radius, a.timeout
        self.low = np.radians([a.shoulder_range_deg[0], a.elbow_range_deg[0]])
        self.high = np.radians([a.shoulder_range_deg[1], a.elbow_range_deg[1]])
        self.action_span = self.high - self.low  # actions map onto the joint box

    @staticmethod
    def validate(config: Config) -> None:
        """Nothing beyond the config's own checks (targets within reach)."""

    @classmethod
    def sizes(cls, config: Config) -> tuple[int, int]:
        """(inputs of eq. 1's grid, actions): the joints."""
        return cls.n_joints, cls.n_joints

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        if hand is not None:
            raise ValueError("hand trajectories are recorded for the iCub plant only")
        return run_trials(
            lane.agent,
            lane.hp,
            self.arm,
            lane.grid,
            self.targets,
            self.radius,
            self.timeout,
            tasks,
            learning,
            rng_env,
            rng_agent,
            lane.buf,
            out,
            trace,
        )


class ICubPlant:
    """The iCub arm in MuJoCo behind the plant interface; its trials run in the compiled
    loop of :mod:`terl.engine.icub` (MuJoCo's C library called from compiled code)."""

    n_joints = 4

    def __init__(self, config: Config, task_names):
        from ..envs.icub import SPHERES, ICubScene

        self.scene = ICubScene(config.icub)
        self.timeout, self.obstacle_reward = config.icub.timeout, config.icub.obstacle_reward
        self.targets = np.array([SPHERES.index(name) for name in task_names], np.int64)
        self.low, self.high = self.scene.low, self.scene.high  # features span the action box
        self.action_span = self.high - self.low

    @staticmethod
    def validate(config: Config) -> None:
        """Build the model (variant, joint ranges) and check every sphere can be touched."""
        from ..envs.icub import ICubScene, check_spheres_reachable

        check_spheres_reachable(ICubScene(config.icub))

    sizes = PlanarPlant.sizes

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        from .icub import run_trials as run_icub_trials

        return run_icub_trials(
            self.scene.api,
            self.scene.plant,
            lane.agent,
            lane.hp,
            lane.grid,
            self.targets,
            self.timeout,
            self.obstacle_reward,
            tasks,
            learning,
            rng_agent,
            lane.buf,
            out,
            trace,
            np.zeros((0, 3)) if hand is None else hand,
        )


class GymPlant:
    """Any Gymnasium environment (the ``[gym]`` section) behind the plant interface: the
    loop of :mod:`terl.engine.gym_loop`, with the public agent's inputs and action map."""

    def __init__(self, config: Config, task_names):
        self.env, spec, self.low, self.high = self.make_env(config)
        self.inputs = inputs_from_spec(spec, None)
        self.action_low, self.action_high = action_bounds(self.env.action_space)
        self.n_joints = len(self.action_low)
        self.action_span = self.action_high - self.action_low
        self.action_shape = self.env.action_space.shape
        self.task_names, self.timeout = task_names, config.timeout
        self.task_option = self.task_option_of(config)

    @staticmethod
    def make_env(config: Config):
        return make_gym_env(config)

    @staticmethod
    def task_option_of(config: Config) -> str:
        return config.gym.task_option

    def action(self, a):
        """TERL's [0, 1] action mapped onto the env's Box (as :class:`terl.TERL` does)."""
        return to_action_space(a, self.action_low, self.action_high, self.action_shape)

    @classmethod
    def validate(cls, config: Config) -> None:
        """Make the env once: its id, spaces, feature box and feature count."""
        env, _, low, _ = cls.make_env(config)
        try:
            action_bounds(env.action_space)
        finally:
            env.close()
        n = config.features.grid_size ** len(low)
        if n > MAX_FEATURES:
            raise ConfigError(
                f"features.grid_size = {config.features.grid_size} over {len(low)} "
                f"observation entries gives {n} features, more than "
                f"{MAX_FEATURES}: lower features.grid_size or use fewer entries"
            )

    @classmethod
    def sizes(cls, config: Config) -> tuple[int, int]:
        """(observation entries of eq. 1's grid, action entries) of the env."""
        env, _, low, _ = cls.make_env(config)
        try:
            return len(low), len(action_bounds(env.action_space)[0])
        finally:
            env.close()

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        if hand is not None:
            raise ValueError("hand trajectories are recorded for the iCub plant only")
        from .gym_loop import run_trials as run_gym_trials

        return run_gym_trials(lane, tasks, learning, rng_env, rng_agent, out, trace)


def make_gym_env(config: Config):
    """(env, input spec, low, high): ``gym.make(gym.env_id, max_episode_steps=gym.timeout)``
    and eq. 1's box over its observation (``gym.feature_low/high`` or the space's bounds),
    with the public agent's checks and messages."""
    import gymnasium as gym

    g = config.gym
    try:
        env = gym.make(g.env_id, max_episode_steps=g.timeout)
    except (gym.error.Error, ImportError, ModuleNotFoundError, AttributeError) as err:
        raise ConfigError(f"gym.env_id = {g.env_id!r} cannot be made: {err}") from None
    feature_range = (g.feature_low, g.feature_high) if g.feature_low else None
    try:
        spec, low, high = observation_inputs(env.observation_space, feature_range)
    except ConfigError as err:
        env.close()
        raise ConfigError(
            f"gym.env_id = {g.env_id!r}: {err} (gym.feature_low / gym.feature_high set the range)"
        ) from None
    return env, spec, low, high


class MetaWorldPlant(GymPlant):
    """Meta-World's reaching goals as tasks (the ``[metaworld]`` section,
    :class:`terl.envs.metaworld_reach.MetaWorldReachEnv`): the gym plant's loop on that env,
    eq. 1's grid over the hand box ``metaworld.feature_low`` ... ``feature_high``."""

    @staticmethod
    def make_env(config: Config):
        return make_metaworld_env(config)

    @staticmethod
    def task_option_of(config: Config) -> str:
        return "task"


#: the Gymnasium id of :class:`terl.envs.metaworld_reach.MetaWorldReachEnv`
METAWORLD_ENV_ID = "terl/MetaWorldReach-v0"


def metaworld_env_kwargs(config: Config) -> dict:
    """The environment's arguments from the ``[metaworld]`` section; the shaping's discount is
    the agent's (D81: potential-based shaping keeps the optimal policy only then)."""
    m = config.metaworld
    return {
        "goals": dict(zip(config.tasks, m.goals)),
        "task": m.task,
        "mt1_seed": m.seed,
        "timeout": m.timeout,
        "reward": m.reward,
        "shaping_scale": m.shaping_scale,
        "gamma": config.agent.gamma,
        "action_map": m.action_map,
    }


def make_metaworld_env(config: Config):
    """(env, input spec, low, high) of the ``[metaworld]`` section, with clear errors when
    Meta-World is missing or a field names no MT1 task or goal."""
    import gymnasium as gym

    from .. import envs  # noqa: F401  (registers the environment)

    m = config.metaworld
    try:
        env = gym.make(METAWORLD_ENV_ID, **metaworld_env_kwargs(config))
    except ImportError as err:
        raise ConfigError(f"experiment.plant = 'metaworld': {err}") from None
    except ValueError as err:
        raise ConfigError(str(err)) from None
    spec, low, high = observation_inputs(env.observation_space, (m.feature_low, m.feature_high))
    return env, spec, low, high


PLANTS = {
    "planar": PlanarPlant,
    "icub": ICubPlant,
    "gym": GymPlant,
    "metaworld": MetaWorldPlant,
}

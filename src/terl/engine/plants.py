"""The plants a lane can drive: one interface for the planar arm and the iCub arm.

A plant knows its number of joints (``n_joints``: the actions), the joint box its
features span (``low``, ``high`` [rad]), how to check a config before any work
(``validate``) and how to run a block of trials of a lane's agent, filling the same
per-trial records (:class:`terl.engine.planar.TrialRecords`) through the same compiled
agent functions (``run``).  Any other Gymnasium environment runs through the public
agent, :class:`terl.TERL` (and :func:`terl.train`), on the same functions.
"""

from __future__ import annotations

import numpy as np

from ..config import Config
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

    @staticmethod
    def validate(config: Config) -> None:
        """Nothing beyond the config's own checks (targets within reach)."""

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        if hand is not None:
            raise ValueError("hand trajectories are recorded for the iCub plant only")
        return run_trials(lane.agent, lane.hp, self.arm, lane.grid, self.targets, self.radius,
                          self.timeout, tasks, learning, rng_env, rng_agent, lane.buf, out,
                          trace)


class ICubPlant:
    """The iCub arm in MuJoCo behind the plant interface (Python loop, compiled agent)."""

    n_joints = 4

    def __init__(self, config: Config, task_names):
        from ..envs.icub import ICubScene

        self.scene = ICubScene(config.icub)
        self.timeout = config.icub.timeout
        self.low, self.high = self.scene.low, self.scene.high  # features span the action box

    @staticmethod
    def validate(config: Config) -> None:
        """Build the model (variant, joint ranges) and check every sphere can be touched."""
        from ..envs.icub import ICubScene, check_spheres_reachable
        check_spheres_reachable(ICubScene(config.icub))

    def run(self, lane, tasks, learning, rng_env, rng_agent, out, trace, hand=None):
        from ..engine import icub
        return icub.run_trials(lane, tasks, learning, rng_agent, out, trace, hand)


PLANTS = {"planar": PlanarPlant, "icub": ICubPlant}

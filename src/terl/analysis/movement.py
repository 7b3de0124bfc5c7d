"""How long the arms take to move, and the exploitation phase M that follows from it
(D72).

Sec. 2.3.8: "M should be set to a value equal or higher than the time assumed to be
sufficient to solve the task".  Table 2 sets M = 100 for the planar arm, whose typical move
(:func:`planar_movement_steps`) settles in about 58 steps.  Our iCub arm moves like the
iCub's position control (D67) and a typical move from its start posture
(:func:`terl.analysis.icub_scene.icub_movement_steps`) takes about 125 steps, so M = 100 would end the exploitation
phase before the arm can get anywhere.  The 3D protocol keeps Table 2's ratio of M to the
typical movement time (:func:`scaled_exploitation_steps`).

A movement's time is the number of control steps after which the hand stays within
``tolerance`` of where it is at the trial's timeout, for a constant action drawn uniformly
from [0, 1]^J: from a uniform random posture on the planar arm (its trials start there,
docs/spec.md §1), from the start posture on the iCub (Sec. 3.5)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..config import Config
from ..envs.planar_arm import arm_params, arm_step, hand_position

#: the hand is "there" within this distance [m] (also property 4's settling time,
#: :func:`terl.analysis.icub_scene.move_dynamics`)
TOLERANCE = 0.01


def settle_steps(path, tolerance: float = TOLERANCE) -> int:
    """Steps after which the hand path (n + 1, dims) stays within ``tolerance`` of its end."""
    off = np.flatnonzero(np.linalg.norm(path - path[-1], axis=1) > tolerance)
    return int(off[-1] + 1) if len(off) else 0


def planar_movement_steps(config: Config, moves: int = 200, seed: int = 0) -> float:
    """Median movement time [steps] of the planar arm of ``config`` (``arm.timeout`` steps
    per move)."""
    return _planar_movement_steps(config.arm, moves, seed)


@lru_cache(maxsize=8)
def _planar_movement_steps(arm_section, moves: int, seed: int) -> float:
    arm = arm_params(Config(arm=arm_section))
    rng = np.random.default_rng(seed)
    times = []
    for _ in range(moves):
        theta_s = arm.shoulder_min + rng.random() * (arm.shoulder_max - arm.shoulder_min)
        theta_e = arm.elbow_min + rng.random() * (arm.elbow_max - arm.elbow_min)
        action, dtheta_s, dtheta_e = rng.random(2), 0.0, 0.0
        path = [hand_position(arm, theta_s, theta_e)]
        for _ in range(arm_section.timeout):
            theta_s, theta_e, dtheta_s, dtheta_e = arm_step(
                arm, theta_s, theta_e, dtheta_s, dtheta_e, action[0], action[1]
            )
            path.append(hand_position(arm, theta_s, theta_e))
        times.append(settle_steps(np.array(path)))
    return float(np.median(times))


def scaled_exploitation_steps(m_planar: int, planar_steps: float, icub_steps: float) -> int:
    """The iCub's M: Table 2's planar M scaled by the ratio of the arms' movement times,
    rounded to 10 steps (D72)."""
    return int(10 * round(m_planar * icub_steps / planar_steps / 10))

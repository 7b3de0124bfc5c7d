"""Gymnasium environment: the iCub right arm reaching B or C around obstacle A."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import Config
from .icub import NO_TOUCH, SPHERES, ICubScene, touch_outcome, touch_reward

TASKS = ("B", "C")  #: task k reaches sphere TASKS[k]


class ICubReachEnv(gym.Env):
    """Reach sphere B or C with the iCub's right arm without touching sphere A (Sec. 3.5).

    ## Description
    The official iCub URDF (``icub-models``) in MuJoCo, with the right arm's
    shoulder pitch, roll, yaw and elbow (J0-J3) driven by critically damped PD
    position actuators under gravity compensation; every other joint is fixed
    at the paper's values (see :mod:`terl.envs.icub`). One step is 10 ms
    (5 MuJoCo steps of 2 ms). Three spheres of 3.5 cm diameter float in front of
    the robot; A lies on the straight path from the start hand position to B and C.

    ## Action Space
    ``Box(0, 1, (4,), float32)``: desired J0-J3, mapped linearly onto
    [-80, -15], [10, 110], [-10, 75], [20, 85] deg (``icub.action_*_deg``);
    clipped to [0, 1].

    ## Observation Space
    ``Dict``: ``angles`` J0-J3 [rad] within the joint limits, ``velocities``
    [rad/s], ``task`` (0 = reach B, 1 = reach C).

    ## Rewards
    +1 for touching the task's target, ``icub.obstacle_reward`` (-0.5) for
    touching A, 0 for the other target and at every other step. ``info``
    holds ``hand`` (x, y, z) [m, robot root frame], ``touched`` (sphere name or
    None) and ``outcome`` (``target``, ``obstacle``, ``other`` or None).

    ## Starting State
    J = (-90, 100, 90, 6) deg at rest (outside the action ranges: the first
    steps pull the arm into range), or ``options={"posture": (j0, j1, j2, j3)}``
    in degrees; the task is ``options={"task": k}`` (0/1 or "B"/"C").

    ## Episode End
    Terminated on touching any sphere; truncated after ``config.icub.timeout``
    steps (800 = 8 s, the paper's 3D T'), counted by the environment itself.

    ## Arguments
    ``config`` (a :class:`terl.config.Config`; its ``icub`` section),
    ``task``, ``render_mode`` (``"rgb_array"`` or None).

    ## Version History
    * v0: first version (docs/spec.md §7).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 100,
        "paper_name": "A Reinforcement Learning Architecture that Transfers Knowledge "
        "between Skills when Solving Multiple Tasks (TERL), Sec. 3.5",
        "tags": ["reaching", "iCub", "obstacle avoidance", "mujoco"],
    }

    def __init__(
        self, config: Config | None = None, task: int | str = 0, render_mode: str | None = None
    ):
        self.config = config if config is not None else Config()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not allowed: use 'rgb_array' or None"
            )
        self.render_mode = render_mode
        self.scene = ICubScene(self.config.icub, visual=render_mode is not None)
        limits = self.scene.model.jnt_range[
            [
                self.scene.model.joint(j).id
                for j in ("r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow")
            ]
        ]
        self.limits_deg = np.degrees(limits)
        self.action_space = spaces.Box(0.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Dict(
            {
                "angles": spaces.Box(limits[:, 0], limits[:, 1], (4,), np.float64),
                "velocities": spaces.Box(-np.inf, np.inf, (4,), np.float64),
                "task": spaces.Discrete(len(TASKS)),
            }
        )
        self.default_task = self._task_index(task)
        self.task = self.default_task
        self._angles = self.scene.reset()
        self._velocities = np.zeros(4)
        self._steps = 0

    def _task_index(self, task) -> int:
        if isinstance(task, str):
            if task not in TASKS:
                raise ValueError(f"task {task!r} is not allowed: use 'B' or 'C'")
            return TASKS.index(task)
        if int(task) not in (0, 1):
            raise ValueError(f"task {task!r} is not allowed: use 0 (B), 1 (C), 'B' or 'C'")
        return int(task)

    def _observation(self):
        return {
            "angles": np.clip(
                self._angles,
                self.observation_space["angles"].low,
                self.observation_space["angles"].high,
            ),
            "velocities": self._velocities.copy(),
            "task": self.task,
        }

    def _info(self, touched):
        outcome = touch_outcome(touched, TASKS[self.task])
        return {
            "hand": tuple(map(float, self.scene.hand())),
            "touched": touched,
            "outcome": outcome,
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.task = self._task_index(options.get("task", self.default_task))
        posture = options.get("posture")
        if posture is not None:
            posture = np.asarray(posture, dtype=float)
            if (
                posture.shape != (4,)
                or np.any(posture < self.limits_deg[:, 0])
                or np.any(posture > self.limits_deg[:, 1])
            ):
                raise ValueError(
                    f"posture {posture.tolist()} deg is not allowed: J0-J3 within "
                    f"{np.round(self.limits_deg, 1).tolist()} deg"
                )
        self._angles = self.scene.reset(posture)
        self._velocities = np.zeros(4)
        self._steps = 0
        return self._observation(), self._info(None)

    def step(self, action):
        self._angles, self._velocities, touched = self.scene.step(np.asarray(action, np.float64))
        info = self._info(touched)
        reward = float(
            touch_reward(
                NO_TOUCH if touched is None else SPHERES.index(touched),
                SPHERES.index(TASKS[self.task]),
                self.config.icub.obstacle_reward,
            )
        )
        self._steps += 1
        truncated = touched is None and self._steps >= self.config.icub.timeout
        return self._observation(), reward, touched is not None, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.scene.render()

"""Gymnasium environment: the planar arm reaching task of the TERL paper."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import Config
from .planar_arm import (
    arm_params,
    arm_step,
    hand_position,
    reach_reward,
    sample_start_posture,
    target_reached,
)


class PlanarArmReachEnv(gym.Env):
    """Reach one of several targets with a planar 2-DoF dynamic arm (TERL paper, Sec. 3.2).

    ## Description
    A two-link arm (upper arm 0.25 m, forearm 0.35 m) moves on a horizontal plane
    under the dynamics of eq. 24, integrated with RK4 at dt = 0.01 s.  The agent
    sets a *desired posture*; a PD controller (eq. 25, K_p = 25, K_d = 4,
    evaluated in every RK4 sub-stage) produces the joint torques.  Each task
    ``k`` asks the hand to touch target ``k`` (a 3 cm radius around its centre).

    ## Action Space
    ``Box(0, 1, (2,), float32)``: desired shoulder and elbow angles, mapped
    linearly onto the joint ranges; values outside [0, 1] are clipped.

    | index | action            | 0 maps to | 1 maps to |
    |-------|-------------------|-----------|-----------|
    | 0     | desired shoulder  | -100 deg  | +30 deg   |
    | 1     | desired elbow     | 0 deg     | 160 deg   |

    ## Observation Space
    ``Dict``: ``angles`` (shoulder, elbow) [rad] within the joint ranges,
    ``velocities`` [rad/s], and ``task``, the task index (``Discrete(K)``).
    0 rad shoulder = upper arm pointing forward (+x); angles are anticlockwise.

    ## Rewards
    1 on the step the hand comes within ``reach_radius`` (3 cm) of the task's
    target, 0 otherwise.  ``info`` holds ``hand`` (x, y) [m], ``distance`` [m]
    and ``outcome`` (``"target"`` or ``None``).

    ## Starting State
    Uniform over the joint box with zero velocity, resampled while the hand
    starts on the target; or ``options={"posture": (shoulder_deg, elbow_deg)}``.
    The task is ``options={"task": k}`` (index or target name), else the
    constructor's ``task``.

    ## Episode End
    Terminated when the target is reached; truncated after ``config.arm.timeout``
    steps (600 = 6 s, the paper's T'), counted by the environment itself, so the
    config's timeout is the one limit (no ``TimeLimit`` wrapper is registered).

    ## Arguments
    ``config``: a :class:`terl.config.Config` (arm constants, targets; default
    the four targets of docs/spec.md §1); ``task``: default task; ``render_mode``:
    ``"rgb_array"`` or ``None``.

    ## Version History
    * v0: first version (docs/spec.md §1).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 100,
        "paper_name": "A Reinforcement Learning Architecture that Transfers Knowledge "
        "between Skills when Solving Multiple Tasks (TERL), Sec. 3.2",
        "tags": ["reaching", "planar arm", "multi-task"],
    }

    def __init__(
        self, config: Config | None = None, task: int | str = 0, render_mode: str | None = None
    ):
        self.config = config if config is not None else Config()
        self.arm = arm_params(self.config)
        self.target_names = tuple(self.config.targets)
        self.targets = np.array([self.config.targets[n] for n in self.target_names])
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not allowed: use 'rgb_array' or None"
            )
        self.render_mode = render_mode
        self.default_task = self._task_index(task)
        low = np.array([self.arm.shoulder_min, self.arm.elbow_min])
        high = np.array([self.arm.shoulder_max, self.arm.elbow_max])
        self.action_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict(
            {
                "angles": spaces.Box(low, high, (2,), np.float64),
                "velocities": spaces.Box(-np.inf, np.inf, (2,), np.float64),
                "task": spaces.Discrete(len(self.target_names)),
            }
        )
        self._state = (0.0, 0.0, 0.0, 0.0)
        self._steps = 0
        self.task = self.default_task

    def _task_index(self, task) -> int:
        if isinstance(task, str):
            if task not in self.target_names:
                raise ValueError(
                    f"task {task!r} is not allowed: targets are {', '.join(self.target_names)}"
                )
            return self.target_names.index(task)
        if not 0 <= int(task) < len(self.target_names):
            raise ValueError(
                f"task {task!r} is not allowed: use 0..{len(self.target_names) - 1} "
                f"or a target name"
            )
        return int(task)

    def _observation(self):
        ths, the, dths, dthe = self._state
        return {
            "angles": np.array([ths, the]),
            "velocities": np.array([dths, dthe]),
            "task": self.task,
        }

    def _info(self, reached: bool):
        x, y = hand_position(self.arm, self._state[0], self._state[1])
        tx, ty = self.targets[self.task]
        return {
            "hand": (x, y),
            "distance": math.hypot(x - tx, y - ty),
            "outcome": "target" if reached else None,
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.task = self._task_index(options.get("task", self.default_task))
        tx, ty = self.targets[self.task]
        if "posture" in options:
            shoulder, elbow = (math.radians(float(a)) for a in options["posture"])
            if not (
                self.arm.shoulder_min <= shoulder <= self.arm.shoulder_max
                and self.arm.elbow_min <= elbow <= self.arm.elbow_max
            ):
                raise ValueError(
                    f"posture {tuple(options['posture'])} deg is not allowed: shoulder "
                    f"in {list(self.config.arm.shoulder_range_deg)}, elbow in "
                    f"{list(self.config.arm.elbow_range_deg)}"
                )
        else:
            shoulder, elbow = sample_start_posture(
                self.arm, self.np_random, tx, ty, self.config.arm.reach_radius
            )
        self._state = (shoulder, elbow, 0.0, 0.0)
        self._steps = 0
        return self._observation(), self._info(False)

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        self._state = arm_step(self.arm, *self._state, action[0], action[1])
        tx, ty = self.targets[self.task]
        reached = bool(
            target_reached(
                self.arm, self._state[0], self._state[1], tx, ty, self.config.arm.reach_radius
            )
        )
        self._steps += 1
        truncated = not reached and self._steps >= self.config.arm.timeout
        return self._observation(), reach_reward(reached), reached, truncated, self._info(reached)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        fig = Figure(figsize=(4, 4), dpi=80)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ths, the = self._state[:2]
        elbow = (self.arm.L_s * math.cos(ths), self.arm.L_s * math.sin(ths))
        hand = hand_position(self.arm, ths, the)
        for k, (name, (x, y)) in enumerate(zip(self.target_names, self.targets)):
            ax.add_patch(
                Circle(
                    (x, y),
                    self.config.arm.reach_radius,
                    color="tab:red" if k == self.task else "0.7",
                )
            )
            ax.annotate(name, (x, y), ha="center", va="center", fontsize=8)
        ax.plot([0, elbow[0], hand[0]], [0, elbow[1], hand[1]], "-o", color="k", lw=3)
        reach = self.arm.L_s + self.arm.L_e
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.set_title(f"task {self.target_names[self.task]}")
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

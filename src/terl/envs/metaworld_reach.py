"""Meta-World's reaching task as a Gymnasium environment of the paper's kind: one goal per task,
reward 1 and the trial's end at success, the hand's position as TERL's input.

``MetaWorldReachEnv`` wraps one Meta-World env (``metaworld.MT1(task, seed=mt1_seed)``, default
``reach-v3``) and its 50 goal variants; ``reset(options={"task": name})`` selects the goal of
that task name (``goals = {name: index into train_tasks}``).  What the wrapper adds, each a
decision of ``docs/decisions.md``:

* **the action (D80).**  ``action_map = "equilibrium_point"`` (default): the action is the
  desired position of Meta-World's mocap (the point the hand is pulled to, an equilibrium point
  as the paper's desired postures are, Sec. 2.2 and 3.2), in Meta-World's mocap box; each step
  moves the mocap towards it by at most Meta-World's largest move (1 cm per axis):
  ``move = clip((target - mocap) / action_scale, -1, 1)``.  ``"move"``: the action is
  Meta-World's own move in [-1, 1]^3 (a velocity).  The gripper is held open (-1).
* **the reward (D81).**  At Meta-World's success (tcp within 5 cm of the goal) the reward is 1
  and the trial ends (``terminated``, outcome ``target``), as the paper's reward.  With
  ``reward = "shaped"`` (default) every step also gets the potential-based term
  ``F = gamma * Phi(s') - Phi(s)``, ``Phi(s) = -shaping_scale * |tcp - goal|`` and ``Phi = 0``
  at the absorbing success state (Ng, Harada and Russell 1999: it keeps the optimal policy
  when ``gamma`` is the agent's discount).
* **the observation.**  The hand's position, Meta-World's ``obs[:3]``; the goal is not in it
  (the task's identity reaches TERL through the gating, as the paper's experts see only the
  posture).
* **the timeout.**  ``timeout`` steps (truncation), at most 200 (Continual World's episode).

``metaworld`` is imported when the environment is made, so this module imports without it.
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import METAWORLD_ACTION_MAPS as ACTION_MAPS
from ..config import METAWORLD_MAX_TIMEOUT as MAX_TIMEOUT
from ..config import METAWORLD_REWARDS as REWARDS

#: Meta-World's gripper entry, held open
GRIPPER_HELD = -1.0
#: Meta-World's success radius [m]: the tcp within it of the goal (reach-v3's evaluate_state)
SUCCESS_RADIUS = 0.05


def make_mt1(task: str, mt1_seed: int):
    """(MT1 benchmark, its env class's instance) with a clear error when Meta-World is missing
    or the task is not one of MT1's."""
    try:
        import metaworld
    except ImportError:
        raise ImportError(
            "the Meta-World environment needs Meta-World: pip install 'terl[metaworld]'"
        ) from None
    if task not in metaworld.MT1.ENV_NAMES:
        raise ValueError(
            f"metaworld.task = {task!r} is not allowed: choose one of Meta-World's MT1 tasks "
            f"({', '.join(sorted(metaworld.MT1.ENV_NAMES)[:5])}, ...)"
        )
    benchmark = _mt1(task, mt1_seed)
    return benchmark, benchmark.train_classes[task]()


@functools.cache
def _mt1(task: str, mt1_seed: int):
    """``metaworld.MT1(task, seed=mt1_seed)``, built once per process: building it resets a
    Meta-World env 50 times (~1.5 s here), and every lane, and the check before a run, makes
    an env.  Its tasks are immutable and its seeded build restores NumPy's global state, so
    one build serves every env."""
    import metaworld

    return metaworld.MT1(task, seed=mt1_seed)


def goal_positions(env, tasks) -> np.ndarray:
    """The goal (``env._target_pos``) of each MT1 train task, (n, 3) [m]."""
    goals = []
    for task in tasks:
        env.set_task(task)
        env.reset()
        goals.append(np.array(env._target_pos, float))
    return np.array(goals)


class MetaWorldReachEnv(gym.Env):
    """One Meta-World MT1 task whose goals are the tasks (see the module's docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        goals: dict | None = None,
        task: str = "reach-v3",
        mt1_seed: int = 0,
        timeout: int = MAX_TIMEOUT,
        reward: str = "shaped",
        shaping_scale: float = 10.0,
        gamma: float = 0.99,
        action_map: str = "equilibrium_point",
    ):
        if action_map not in ACTION_MAPS:
            raise ValueError(f"action_map = {action_map!r} is not allowed: one of {ACTION_MAPS}")
        if reward not in REWARDS:
            raise ValueError(f"reward = {reward!r} is not allowed: one of {REWARDS}")
        if not 1 <= timeout <= MAX_TIMEOUT:
            raise ValueError(f"timeout = {timeout} is not allowed: 1 ... {MAX_TIMEOUT} steps")
        self.benchmark, self.inner = make_mt1(task, mt1_seed)
        self.train_tasks = self.benchmark.train_tasks
        goals = {"0": 0} if goals is None else dict(goals)
        for name, index in goals.items():
            if not 0 <= int(index) < len(self.train_tasks):
                raise ValueError(
                    f"goal {name} = {index} is not allowed: MT1({task!r}, seed={mt1_seed}) has "
                    f"goals 0 ... {len(self.train_tasks) - 1}"
                )
        self.goals = {str(name): int(index) for name, index in goals.items()}
        self.timeout, self.reward_rule, self.action_map = timeout, reward, action_map
        self.shaping_scale, self.gamma = float(shaping_scale), float(gamma)
        inner = self.inner
        self.move_unit = float(inner.action_scale)  # metres of mocap travel per unit move
        if action_map == "equilibrium_point":
            self.action_space = spaces.Box(
                np.asarray(inner.mocap_low, float), np.asarray(inner.mocap_high, float), dtype=float
            )
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float64)
        hand = inner.observation_space
        self.observation_space = spaces.Box(
            np.asarray(hand.low[:3], float), np.asarray(hand.high[:3], float), dtype=float
        )
        self.current, self.goal, self.t, self.distance = None, None, 0, 0.0

    def _select(self, name) -> None:
        if name not in self.goals:
            raise ValueError(
                f"task {name!r} is not one of this environment's goals: "
                f"{', '.join(self.goals)} (reset(options={{'task': name}}))"
            )
        if name != self.current:
            self.inner.set_task(self.train_tasks[self.goals[name]])
            self.current = name

    def tcp_distance(self) -> float:
        """|tcp - goal| [m]: the distance Meta-World's success is judged on (the tcp, between
        the fingers, is 4.5 cm below the hand body of ``obs[:3]``)."""
        return float(np.linalg.norm(self.inner.tcp_center - self.goal))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        name = (options or {}).get("task", self.current or next(iter(self.goals)))
        self._select(name)
        obs, _ = self.inner.reset()
        self.goal = np.array(self.inner._target_pos, float)
        self.t, self.distance = 0, self.tcp_distance()
        return obs[:3].astype(float), {"task": name, "tcp_distance": self.distance}

    def move(self, action) -> np.ndarray:
        """Meta-World's xyz move for ``action`` (D80)."""
        action = np.clip(np.asarray(action, float), self.action_space.low, self.action_space.high)
        if self.action_map == "move":
            return action
        return np.clip((action - self.inner.data.mocap_pos[0]) / self.move_unit, -1.0, 1.0)

    def potential(self, distance: float) -> float:
        """Phi(s) = -shaping_scale * |tcp - goal| (D81)."""
        return -self.shaping_scale * distance

    def step(self, action):
        move = self.move(action)
        obs, _, _, _, info = self.inner.step(np.append(move, GRIPPER_HELD).astype(np.float32))
        self.t += 1
        before, self.distance = self.distance, self.tcp_distance()
        success = bool(info["success"])
        shaped = self.reward_rule == "shaped"
        if success:  # Phi(absorbing) = 0, so F = -Phi(s)
            reward = 1.0 - (self.potential(before) if shaped else 0.0)
        else:
            reward = (
                self.gamma * self.potential(self.distance) - self.potential(before)
                if shaped
                else 0.0
            )
        out = {"success": success, "tcp_distance": self.distance}
        if success:
            out["outcome"] = "target"
        return obs[:3].astype(float), reward, success, self.t >= self.timeout and not success, out

    def close(self):
        self.inner.close()

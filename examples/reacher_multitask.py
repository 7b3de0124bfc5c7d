"""TERL, SIM and EXP on Gymnasium's Reacher-v5 (MuJoCo), made multi-task by fixing the goal.

Reacher-v5 is an environment nobody here wrote: a two-link arm driven by joint *torques*
(not desired postures, as in the paper's arms), with a goal somewhere within 0.2 m.  The
wrapper below only fixes the goal per task (``reset(options={"task": k})``) and turns the
dense distance reward into the paper's reaching reward: 1 and the episode ends when the
fingertip is within ``RADIUS`` of the goal, 0 otherwise; episodes are truncated after
``HORIZON`` steps (0.02 s each).

The agents see the two joint angles and velocities (eq. 1's grid over them, 7 centres per
input), output the two torques, and learn goal A then the nearby goal B (similar tasks);
after each block every learned goal is tested with learning off (the forgetting test).
The script writes a learning-curve PNG and prints the forgetting numbers.

    python examples/reacher_multitask.py --trials 300 --seeds 3 --out runs/reacher

Importing this module also registers ``TaskReacher-v0``: the same task, with eq. 1's
inputs as its (bounded) observation, so that the lanes of ``terl run`` / ``terl sweep``
can drive it as a ``gym`` plant (``examples/reacher_gym.toml``)::

    PYTHONPATH=examples terl run --config examples/reacher_gym.toml
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import terl

GOALS = {"A": (0.12, 0.10), "B": (0.15, 0.04), "C": (-0.10, 0.12), "D": (-0.12, -0.10)}
RADIUS, HORIZON = 0.03, 100
ANGLE_RANGE, SPEED_RANGE = np.pi, 15.0


class FixedGoalReacher(gym.Wrapper):
    """Reacher-v5 with the goal of task k (``GOALS``) and a reaching reward."""

    def reset(self, *, seed=None, options=None):
        task = (options or {}).get("task", "A")
        self.env.reset(seed=seed)
        u = self.env.unwrapped
        qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
        qpos[-2:], qvel[-2:] = GOALS[task], 0.0
        u.set_state(qpos, qvel)
        return u._get_obs(), {"task": task}

    def step(self, action):
        obs, _, _terminated, truncated, info = self.env.step(action)
        reached = bool(np.linalg.norm(obs[-2:]) < RADIUS)
        info["outcome"] = "target" if reached else None
        return obs, float(reached), reached, truncated and not reached, info


def inputs(obs):
    """Eq. 1's inputs: the joint angles (from their cosines and sines) and velocities."""
    return np.concatenate(
        [np.arctan2(obs[2:4], obs[0:2]), np.clip(obs[6:8], -SPEED_RANGE, SPEED_RANGE)]
    )


FEATURE_RANGE = ([-ANGLE_RANGE] * 2 + [-SPEED_RANGE] * 2, [ANGLE_RANGE] * 2 + [SPEED_RANGE] * 2)


def make_env():
    return FixedGoalReacher(gym.make("Reacher-v5", max_episode_steps=HORIZON))


class ReacherInputs(gym.ObservationWrapper):
    """Observations = :func:`inputs`, in the box ``FEATURE_RANGE``."""

    def __init__(self, env):
        super().__init__(env)
        low, high = (np.array(b, float) for b in FEATURE_RANGE)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)

    def observation(self, observation):
        return inputs(observation)


def make_task_env():
    """The entry point of ``TaskReacher-v0`` (``gym.make`` adds the lane's timeout)."""
    return ReacherInputs(make_env())


gym.register("TaskReacher-v0", entry_point=make_task_env)


def run(model: str, seed: int, tasks, trials: int, test_trials: int):
    env = make_env()
    env.reset(seed=seed)
    agent = terl.TERL(
        env.observation_space,
        env.action_space,
        n_tasks=len(tasks),
        model=model,
        seed=seed,
        inputs=inputs,
        feature_range=FEATURE_RANGE,
        features={"grid_size": 7},
        exploitation_steps=10,
    )
    curves, tests = [], {}
    for block, task in enumerate(tasks):
        table = terl.train(agent, env, tasks=[task], trials=trials, progress=False)
        curves.append(table.column("steps").to_numpy())
        agent.learning = False
        for earlier in tasks[: block + 1]:
            test = terl.train(agent, env, tasks=[earlier], trials=test_trials, progress=False)
            tests[(block, earlier)] = test.column("steps").to_numpy().mean()
        agent.learning = True
    return np.concatenate(curves), tests


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=300, help="learning trials per task")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--test-trials", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("runs/reacher"))
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = ["A", "B"]
    args.out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for model, colour in (("SIM", "tab:orange"), ("EXP", "tab:blue"), ("TERL", "tab:green")):
        results = [
            run(model, seed, tasks, args.trials, args.test_trials) for seed in range(args.seeds)
        ]
        steps = np.stack([r[0] for r in results])
        window = min(20, steps.shape[1])
        smooth = np.array([np.convolve(s, np.ones(window) / window, mode="valid") for s in steps])
        ax.plot(
            np.arange(smooth.shape[1]) + window - 1, smooth.mean(axis=0), color=colour, label=model
        )
        before = np.mean([r[1][(0, "A")] for r in results])
        after = np.mean([r[1][(1, "A")] for r in results])
        first_b = steps[:, args.trials : args.trials + 50].mean()
        print(
            f"{model}: task B first 50 trials {first_b:.1f} steps; task A frozen test "
            f"before B {before:.1f}, after B {after:.1f} steps (forgetting {after - before:+.1f})"
        )
    ax.axvline(args.trials, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel(f"trial (goal A, then goal B from trial {args.trials})")
    ax.set_ylabel(f"steps to reach (timeout {HORIZON})")
    ax.set_title(f"Reacher-v5, two fixed goals, {args.seeds} seeds (20-trial mean)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "reacher_curves.png", dpi=120)
    print(f"figure: {args.out / 'reacher_curves.png'}")


if __name__ == "__main__":
    main()

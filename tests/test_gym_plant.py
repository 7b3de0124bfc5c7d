"""The `gym` plant: any Gymnasium environment behind the lanes of `terl run` / `terl sweep`."""

import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import terl
from terl import TERL, make_config
from terl.config import ConfigError
from terl.engine.gym_loop import SEED_BOUND
from terl.experiments.lane import run_lane
from terl.experiments.runner import run_experiment
from terl.seeding import env_generator
from terl.train import agent_record

EXAMPLES = Path(__file__).parents[1] / "examples"
PLANAR_AS_GYM = ['experiment.plant="gym"', 'gym.env_id="terl/PlanarArmReach-v0"', "gym.timeout=600"]


def gym_config(seed, model, trials=(4, 4), forgetting=0, extra=()):
    return make_config(
        "similar",
        seeds=[seed],
        models=[model],
        overrides=[
            *PLANAR_AS_GYM,
            f"experiment.trials_per_task={list(trials)}",
            f"experiment.forgetting_trials={forgetting}",
            *extra,
        ],
    )


@pytest.mark.parametrize("model", ["TERL", "SIM"])
def test_a_gym_lane_is_the_public_agent_driven_by_hand(model):
    """Bit-identical: the lane of plant `gym` and terl.TERL stepped by hand on the same env,
    with the resets seeded from the lane's environment stream."""
    seed = 3
    config = gym_config(seed, model)
    lane = run_lane(config, model, seed)
    env = gym.make("terl/PlanarArmReach-v0", max_episode_steps=600)
    agent = TERL(
        env.observation_space,
        env.action_space,
        n_tasks=2,
        model=model,
        seed=seed,
        features=asdict(config.features),
        **asdict(config.agent),
    )
    rng_env, rows = env_generator(seed), []
    for k, task in enumerate(("C", "D")):
        for _ in range(4):
            obs, _ = env.reset(seed=int(rng_env.integers(SEED_BOUND)), options={"task": task})
            action, steps, total = agent.start(obs, task=k), 0, 0.0
            while action is not None:
                obs, reward, terminated, truncated, info = env.step(action)
                steps, total = steps + 1, total + reward
                action = agent.step(obs, reward, terminated, truncated)
            rows.append(
                {
                    "steps": steps,
                    "reward": total,
                    "outcome": info.get("outcome") or "timeout",
                    **agent_record(agent, k),
                }
            )
    ours = lane.select(
        ["steps", "reward", "outcome", "actor_prior", "critic_prior", "actor_learning", "copied"]
    ).to_pylist()
    assert {r["outcome"] for r in ours} == {"target", "timeout"}  # both kinds of trial end
    for mine, theirs in zip(ours, rows, strict=True):
        assert mine == {k: theirs[k] for k in mine}


def test_a_gym_lane_is_deterministic_and_runs_the_forgetting_test(tmp_path):
    config = gym_config(1, "TERL", trials=(3, 3), forgetting=2)
    a = run_experiment(config, tmp_path / "a", workers=1, progress=False)
    b = run_experiment(config, tmp_path / "b", workers=2, progress=False)
    assert a.equals(b)
    assert set(a.column("phase").to_pylist()) == {"learn", "before", "after"}


@pytest.mark.parametrize(
    "setting,message",
    [
        ('gym.env_id="NoSuchEnv-v0"', "gym.env_id = 'NoSuchEnv-v0' cannot be made"),
        ('gym.env_id="CartPole-v1"', r"observation entries \[1, 3\] have no finite bounds"),
        ('gym.env_id="MountainCar-v0"', "TERL's actions are continuous"),  # Discrete(3)
        ("gym.feature_low=[0.0]", "the same length"),
    ],
)
def test_bad_gym_settings_are_refused_before_any_work(setting, message, tmp_path):
    from terl.engine.plants import GymPlant

    overrides = [*PLANAR_AS_GYM, setting]
    with pytest.raises(ConfigError, match=message):
        GymPlant.validate(make_config("similar", overrides=overrides))
    with pytest.raises(ConfigError, match="needs gym.env_id"):
        make_config("similar", overrides=['experiment.plant="gym"'])


@pytest.mark.slow
def test_terl_run_drives_reacher_an_env_we_did_not_write(tmp_path):
    """`terl run --config examples/reacher_gym.toml` on Gymnasium's Reacher-v5 (MuJoCo), a few
    trials, in its own process (Gymnasium's MuJoCo renderer must not share ours)."""
    import os

    env = {**os.environ, "PYTHONPATH": str(EXAMPLES)}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "terl.cli",
            "run",
            "--config",
            str(EXAMPLES / "reacher_gym.toml"),
            "--seeds",
            "1",
            "--trials-per-task",
            "3",
            "--set",
            "experiment.forgetting_trials=1",
            "--out",
            str(tmp_path),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    from terl.experiments.store import load_results

    table = load_results(tmp_path)
    assert set(table.column("model").to_pylist()) == {"SIM", "EXP", "TERL"}
    assert set(table.column("task").to_pylist()) == {"A", "B"}
    steps = np.array(table.column("steps").to_pylist())
    assert 1 <= steps.min() and steps.max() <= 100  # the config's timeout
    assert (tmp_path / "curves.png").exists()


@pytest.mark.slow
def test_a_sweep_around_a_config_file_of_the_gym_plant(tmp_path):
    from terl.experiments.store import load_results
    from terl.studies.sweep import Sweep, make_sweep, run_sweeps, variant_dir

    config = gym_config(0, "EXP", trials=(2, 2), extra=["agent.epsilon=20.0"])  # preset custom
    path = tmp_path / "gym.toml"
    path.write_text(config.to_toml())
    sweep = make_sweep(None, grid=["agent.zeta=3,6"], config_file=path, seeds=(0, 1))
    configs = sweep.configs()
    assert all(c.experiment.plant == "gym" and c.agent.epsilon == 20.0 for c in configs.values())
    assert configs["zeta=6"].agent.zeta == 6
    run_sweeps([(sweep, tmp_path / "sweep")], workers=2, progress=False, summary=False)
    assert Sweep.from_toml(tmp_path / "sweep" / "sweep.toml") == sweep
    assert load_results(variant_dir(tmp_path / "sweep", "zeta=6")).num_rows == 2 * 4
    with pytest.raises(ConfigError, match="disagrees with the --config file"):
        make_sweep("same", grid=["agent.zeta=3"], config_file=path)


class _EndsWithoutAName(gym.Env):
    """Task C ends (terminated) at step 3 without naming an outcome; task D never ends, so
    the timeout truncates it."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,))
    action_space = gym.spaces.Box(-1.0, 1.0, (1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.task, self.t = (options or {})["task"], 0
        return np.array([0.5], np.float32), {}

    def step(self, action):
        self.t += 1
        return (np.array([0.5], np.float32), 0.0, self.task == "C" and self.t == 3, False, {})


gym.register("terl-test/EndsWithoutAName-v0", entry_point=_EndsWithoutAName)


def test_train_and_the_gym_lanes_label_trial_ends_alike():
    """One trial loop, one outcome vocabulary: an unnamed termination is `other` and a
    truncation `timeout`, in terl.train's rows and in a gym lane's records alike."""
    config = make_config(
        "similar",
        seeds=[0],
        models=["TERL"],
        overrides=[
            'experiment.plant="gym"',
            'gym.env_id="terl-test/EndsWithoutAName-v0"',
            "gym.timeout=5",
            "experiment.trials_per_task=[2, 2]",
            "experiment.forgetting_trials=0",
        ],
    )
    lane = run_lane(config, "TERL", 0).column("outcome").to_pylist()
    env = gym.make("terl-test/EndsWithoutAName-v0", max_episode_steps=5)
    agent = TERL(env.observation_space, env.action_space, n_tasks=2, seed=0)
    table = terl.train(agent, env, tasks=["C", "D"], trials=[2, 2], progress=False)
    assert lane == table.column("outcome").to_pylist() == ["other"] * 2 + ["timeout"] * 2

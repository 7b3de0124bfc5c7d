"""The Gymnasium environment terl/PlanarArmReach-v0."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import terl  # noqa: F401  (registers the environment)
from terl import make_config
from terl.kinematics import inverse_kinematics


def test_check_env_passes():
    env = gym.make("terl/PlanarArmReach-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.max_episode_steps is None  # the env truncates at its config's timeout


def test_the_config_timeout_truncates():
    config = make_config("similar", overrides=["arm.timeout=25"])
    env = gym.make("terl/PlanarArmReach-v0", config=config)
    env.reset(seed=0, options={"task": "C", "posture": (-100.0, 0.0)})
    ends = [env.step(np.array([0.0, 0.0], np.float32))[2:4] for _ in range(25)]
    assert ends[-1] == (False, True) and not any(any(e) for e in ends[:-1])


def test_reset_with_task_and_posture():
    env = gym.make("terl/PlanarArmReach-v0")
    obs, _info = env.reset(seed=0, options={"task": "D", "posture": (-30.0, 90.0)})
    np.testing.assert_allclose(obs["angles"], np.radians([-30.0, 90.0]))
    assert obs["task"] == 3 and not obs["velocities"].any()
    with pytest.raises(ValueError, match="posture"):
        env.reset(options={"posture": (50.0, 90.0)})
    with pytest.raises(ValueError, match="task 'Z'"):
        env.reset(options={"task": "Z"})


def test_random_start_is_seeded_and_inside_the_box():
    env = gym.make("terl/PlanarArmReach-v0")
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    np.testing.assert_array_equal(a["angles"], b["angles"])
    assert env.observation_space.contains(a)


def test_commanding_the_target_posture_reaches_it_with_reward_one():
    env = gym.make("terl/PlanarArmReach-v0")
    env.reset(seed=0, options={"task": "C", "posture": (-90.0, 20.0)})
    base = env.unwrapped
    shoulder, elbow = inverse_kinematics(0.25, 0.35, *base.targets[2])
    action = np.array([(np.degrees(shoulder) + 100) / 130, np.degrees(elbow) / 160], np.float32)
    total, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
    assert terminated and total == 1.0 and info["outcome"] == "target"
    assert info["distance"] <= 0.03


def test_render_gives_an_image():
    env = gym.make("terl/PlanarArmReach-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0

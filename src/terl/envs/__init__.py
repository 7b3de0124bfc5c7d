"""Environments: the planar arm (Sec. 3.2) behind the Gymnasium API."""

from gymnasium.envs.registration import register, registry

if "terl/PlanarArmReach-v0" not in registry:
    register(id="terl/PlanarArmReach-v0", entry_point="terl.envs.planar_arm_env:PlanarArmReachEnv",
             max_episode_steps=600)

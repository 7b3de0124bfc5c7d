"""Environments behind the Gymnasium API: the planar arm (Sec. 3.2) and the iCub arm (Sec. 3.5)."""

from gymnasium.envs.registration import register, registry

if "terl/PlanarArmReach-v0" not in registry:
    register(id="terl/PlanarArmReach-v0", entry_point="terl.envs.planar_arm_env:PlanarArmReachEnv",
             max_episode_steps=600)

if "terl/ICubReach-v0" not in registry:
    register(id="terl/ICubReach-v0", entry_point="terl.envs.icub_env:ICubReachEnv",
             max_episode_steps=800)

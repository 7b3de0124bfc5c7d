"""Environments behind the Gymnasium API: the planar arm (Sec. 3.2), the iCub arm (Sec. 3.5)
and Meta-World's reaching task with its goals as tasks (:mod:`terl.envs.metaworld_reach`).

Each environment truncates its own episodes at its config's timeout (``arm.timeout``,
``icub.timeout``), so no ``TimeLimit`` is registered: the config is the one place of T'.
"""

from gymnasium.envs.registration import register, registry

if "terl/PlanarArmReach-v0" not in registry:
    register(id="terl/PlanarArmReach-v0", entry_point="terl.envs.planar_arm_env:PlanarArmReachEnv")

if "terl/ICubReach-v0" not in registry:
    register(id="terl/ICubReach-v0", entry_point="terl.envs.icub_env:ICubReachEnv")

if "terl/MetaWorldReach-v0" not in registry:  # Meta-World is imported when it is made
    register(id="terl/MetaWorldReach-v0", entry_point="terl.envs.metaworld_reach:MetaWorldReachEnv")

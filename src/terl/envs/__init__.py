"""Environments behind the Gymnasium API: the planar arm (Sec. 3.2) and the iCub arm (Sec. 3.5).

Each environment truncates its own episodes at its config's timeout (``arm.timeout``,
``icub.timeout``), so no ``TimeLimit`` is registered: the config is the one place of T'.
"""

from gymnasium.envs.registration import register, registry

if "terl/PlanarArmReach-v0" not in registry:
    register(id="terl/PlanarArmReach-v0", entry_point="terl.envs.planar_arm_env:PlanarArmReachEnv")

if "terl/ICubReach-v0" not in registry:
    register(id="terl/ICubReach-v0", entry_point="terl.envs.icub_env:ICubReachEnv")

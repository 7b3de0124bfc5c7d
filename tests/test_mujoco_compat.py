"""Both ends of terl's MuJoCo range (D77): MuJoCo 4.0 (constraints.txt, the main venv) and
MuJoCo 3.3 with Meta-World 3.1.1 beside terl (constraints-mujoco33.txt, the ``[metaworld]``
extra).  `.ci/run` runs this file and tests/test_icub.py in both environments.
"""

import json
from importlib.metadata import version

import gymnasium as gym
import numpy as np
import pytest

import terl  # noqa: F401  (registers the environments)
from terl import Config, make_config, run_experiment
from terl.envs import icub as icub_env
from terl.envs.icub import ICubScene, arm_addresses, build_model

#: through terl, which sets MUJOCO_GL=egl first: a plain `import mujoco` here, at collection,
#: picks another GL backend for the whole session and a later render aborts the process
mujoco = icub_env._mujoco()

#: M(q) of the lean model at the centre of the action ranges, recorded with MuJoCo 4.0.0 and
#: icub-models 3.2.0 (iCubGenova04). MuJoCo 3.3's URDF import drops the inertial rpy of
#: r_upper_arm: M[2, 2] was then 0.0122795 instead of 0.0122017, off by 8e-5 (D77).
CENTRE_M = [
    [0.035801471171, -0.019359058994, 0.013562069973, -0.013955365354],
    [-0.019359058994, 0.074995735226, -0.023705950866, -0.008244100503],
    [0.013562069973, -0.023705950866, 0.012201698763, 0.000795016768],
    [-0.013955365354, -0.008244100503, 0.000795016768, 0.016654226814],
]
CENTRE_BIAS = [-2.131032068604, 2.049584780401, -0.748913826765, 0.655048118088]


def full_inertia(model, data):
    mass = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, mass)  # MuJoCo 4.0
    except TypeError:
        mujoco.mj_fullM(model, mass, data.qM)  # MuJoCo 3.3
    return mass


def test_the_icub_scene_builds_and_steps():
    scene = ICubScene(Config().icub)
    assert scene.model.nq == scene.model.nv == scene.model.nu == 4
    np.testing.assert_allclose(np.degrees(scene.reset()), [-90.0, 100.0, 90.0, 6.0])
    action = np.array([0.3, 0.6, 0.4, 0.7])
    for _ in range(150):
        angles, velocities, _touched = scene.step(action)
    assert np.all(np.isfinite(angles)) and np.all(np.isfinite(velocities))
    assert np.abs(np.degrees(angles - scene.desired_angles(action))).max() < 5.0
    env = gym.make("terl/ICubReach-v0", config=make_config("icub", overrides=["icub.timeout=5"]))
    env.reset(seed=0)
    ends = [env.step(np.full(4, 0.5, np.float32))[2:4] for _ in range(5)]
    assert ends[-1] == (False, True)


@pytest.mark.skipif(
    version("icub-models") != "3.2.0", reason="CENTRE_M was recorded from icub-models 3.2.0's URDF"
)
def test_the_arms_inertia_is_the_urdfs_on_every_mujoco():
    """Mass matrix and gravity at one posture as on MuJoCo 4.0.0, within 1e-8 (MuJoCo 3.3's
    eigen-decomposition of the URDF tensors and unfused static bodies leave ~2e-10)."""
    icub = Config().icub
    model = build_model(icub, cache=False)
    data = mujoco.MjData(model)
    qadr, _ = arm_addresses(model)
    data.qpos[qadr] = np.radians(0.5 * (np.array(icub.action_low_deg) + icub.action_high_deg))
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(full_inertia(model, data), CENTRE_M, rtol=0, atol=1e-8)
    np.testing.assert_allclose(data.qfrc_bias, CENTRE_BIAS, rtol=0, atol=1e-8)


def test_an_inertial_origins_rpy_turns_the_tensor():
    """The probe URDF through the builder's path: diag(1, 2, 2.5) pitched 90 deg is
    diag(2.5, 2, 1) in the body frame, whether MuJoCo's URDF import turns it or terl does."""
    spec = mujoco.MjSpec.from_string(icub_env._RPY_PROBE)
    if not icub_env.urdf_turns_inertials():
        icub_env._turn_inertials(mujoco, spec, icub_env._RPY_PROBE)
    model = spec.compile()
    body = model.body("l").id
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.body_iquat[body])
    rotation = rotation.reshape(3, 3)
    tensor = rotation @ np.diag(model.body_inertia[body]) @ rotation.T
    np.testing.assert_allclose(tensor, np.diag([2.5, 2.0, 1.0]), rtol=0, atol=1e-9)


class WithoutSetToPosition:
    """An actuator as MuJoCo 3.3's bindings show it: no ``set_to_position``."""

    def __init__(self, actuator):
        object.__setattr__(self, "actuator", actuator)

    def __getattr__(self, name):
        if name == "set_to_position":
            raise AttributeError(name)
        return getattr(self.actuator, name)

    def __setattr__(self, name, value):
        setattr(self.actuator, name, value)


def test_position_gains_set_by_hand_compile_as_set_to_position():
    spec = mujoco.MjSpec()
    for joint in ("a", "b"):
        body = spec.worldbody.add_body()
        body.add_geom(size=[0.1, 0, 0])
        body.add_joint(name=joint)
    bindings = spec.add_actuator(target="a", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    by_hand = spec.add_actuator(target="b", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    icub_env._set_position_gains(mujoco, bindings, 1.25, 0.42)
    icub_env._set_position_gains(mujoco, WithoutSetToPosition(by_hand), 1.25, 0.42)
    model = spec.compile()
    for field in ("gaintype", "gainprm", "biastype", "biasprm", "dyntype", "dynprm"):
        values = getattr(model, f"actuator_{field}")
        np.testing.assert_array_equal(values[0], values[1], err_msg=field)
    np.testing.assert_array_equal(model.actuator_biasprm[0, :3], [0.0, -1.25, -0.42])


def test_the_model_cache_is_keyed_by_the_mujoco_and_icub_models_versions(monkeypatch):
    import importlib.metadata

    icub = Config().icub
    here = icub_env._cache_path(icub, False)
    monkeypatch.setattr(mujoco, "__version__", "0.0.0")
    other_mujoco = icub_env._cache_path(icub, False)
    monkeypatch.undo()
    real = importlib.metadata.version
    monkeypatch.setattr(
        importlib.metadata, "version", lambda name: "0.0.0" if name == "icub-models" else real(name)
    )
    other_icub_models = icub_env._cache_path(icub, False)
    assert len({here, other_mujoco, other_icub_models}) == 3


def test_a_short_icub_run_records_the_dependency_versions(tmp_path):
    """The compiled iCub plant (`terl run icub`) runs, and run.json names what it ran on."""
    config = make_config(
        "icub",
        seeds=[0],
        models=["EXP"],
        overrides=[
            "experiment.trials_per_task=[2, 2]",
            "experiment.forgetting_trials=1",
            "icub.timeout=60",
        ],
    )
    table = run_experiment(config, tmp_path, workers=1, progress=False)
    assert set(table.column("outcome").to_pylist()) <= {"target", "obstacle", "other", "timeout"}
    meta = json.loads((tmp_path / "run.json").read_text())
    for name in ("numpy", "numba", "mujoco", "icub-models", "gymnasium"):
        assert meta[name] == version(name), name


def test_metaworld_reach_runs_beside_the_icub_plant():
    """`pip install -e '.[metaworld]'`: Meta-World 3.1.1 (MuJoCo 3.3.0) and terl in one
    environment: reach-v3 resets and steps, and so does the iCub plant."""
    metaworld = pytest.importorskip(
        "metaworld",
        reason="Meta-World is the optional [metaworld] extra, not installed here "
        "(CI's MuJoCo 3.3 venv has it: constraints-mujoco33.txt)",
    )
    mt1 = metaworld.MT1("reach-v3", seed=0)
    env = mt1.train_classes["reach-v3"]()
    env.set_task(mt1.train_tasks[0])
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    assert obs.shape == env.observation_space.shape
    for _ in range(10):
        obs, reward, _terminated, _truncated, info = env.step(env.action_space.sample())
    assert np.all(np.isfinite(obs)) and np.isfinite(reward) and "success" in info
    scene = ICubScene(Config().icub)
    scene.reset()
    angles, _, _ = scene.step(np.full(4, 0.5))
    assert np.all(np.isfinite(angles))

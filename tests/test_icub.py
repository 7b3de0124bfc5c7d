"""The iCub 3D arm: model built from the installed packages, PD holding, touches, env API."""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import terl  # noqa: F401  (registers the environments)
from terl import Config
from terl.config import apply_overrides
from terl.envs.icub import ARM_JOINTS, ICubModelError, ICubScene, build_model, \
    check_spheres_reachable, closest_posture


@pytest.fixture(scope="module")
def scene():
    return ICubScene(Config().icub)


def test_model_builds_from_the_installed_packages_with_four_joints(scene):
    model = build_model(Config().icub, cache=False)
    assert model.nu == 4 and model.nq == 4 and model.nv == 4
    ranges = {name: np.degrees(model.jnt_range[model.joint(name).id]) for name in ARM_JOINTS}
    np.testing.assert_allclose(ranges["r_shoulder_yaw"], [-37.0, 100.0])  # widened to iKin's
    np.testing.assert_allclose(ranges["r_elbow"], [5.5, 106.0])
    ctrl = np.degrees(model.actuator_ctrlrange)
    np.testing.assert_allclose(ctrl, [[-80, -15], [10, 110], [-10, 75], [20, 85]], atol=1e-9)
    assert model.opt.timestep == 0.002 and (model.actuator_gainprm[:, 0] == [20, 20, 10, 8]).all()


def test_start_posture_is_the_papers(scene):
    angles = scene.reset()
    np.testing.assert_allclose(np.degrees(angles), [-90.0, 100.0, 90.0, 6.0])
    assert scene.touched() is None


def test_holding_a_posture_settles_within_one_degree_under_gravity(scene):
    scene.reset()
    action = np.array([0.3, 0.6, 0.4, 0.7])
    for _ in range(300):  # 3 s
        angles, velocities, _ = scene.step(action)
    desired = scene.desired_angles(action)
    assert np.abs(np.degrees(angles - desired)).max() < 1.0 and np.abs(velocities).max() < 0.05


def run_to(env, start_deg, target_deg):
    env.reset(options={"task": "B", "posture": start_deg})
    scene = env.unwrapped.scene
    action = (np.radians(target_deg) - scene.low) / (scene.high - scene.low)
    total, terminated, truncated, info = 0.0, False, False, {}
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        total += reward
    return total, terminated, info


@pytest.mark.parametrize("sphere,reward,outcome", [("B", 1.0, "target"), ("A", -0.5, "obstacle")])
def test_commanding_a_sphere_posture_touches_it(scene, sphere, reward, outcome):
    posture, gap = closest_posture(scene, scene.centres["ABC".index(sphere)])
    start = posture + np.array([0.0, 0.0, 0.0, -25.0])  # elbow bent back: away from the spheres
    env = gym.make("terl/ICubReach-v0")
    env.reset(options={"posture": start})
    assert env.unwrapped.scene.touched() is None
    total, terminated, info = run_to(env, start, posture)
    assert terminated and info["outcome"] == outcome and info["touched"] == sphere
    assert total == reward


def test_check_env_and_reset_options():
    env = gym.make("terl/ICubReach-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.max_episode_steps is None  # the env truncates at icub.timeout itself
    obs, _ = env.reset(options={"task": "C", "posture": (-50.0, 60.0, 30.0, 50.0)})
    assert obs["task"] == 1
    np.testing.assert_allclose(np.degrees(obs["angles"]), [-50, 60, 30, 50])
    with pytest.raises(ValueError, match="posture"):
        env.reset(options={"posture": (0.0, 0.0, 0.0, 200.0)})


def test_bad_icub_config_is_rejected():
    with pytest.raises(ICubModelError, match="icub.variant = 'iCubMars01' is not allowed"):
        build_model(apply_overrides(Config(), ["icub.variant='iCubMars01'"]).icub, cache=False)
    with pytest.raises(ICubModelError, match=r"icub.action_high_deg\[3\] = 120.0 deg is not allowed"):
        build_model(apply_overrides(Config(), ["icub.action_high_deg=[-15, 110, 75, 120]"]).icub,
                    cache=False)
    far = ICubScene(apply_overrides(Config(), ["icub.sphere_C=[0.5, 0.0, 0.2]"]).icub)
    with pytest.raises(ICubModelError, match="icub.sphere_C = .* outside the reachable workspace"):
        check_spheres_reachable(far)


def test_default_spheres_are_reachable(scene):
    check_spheres_reachable(scene)


RENDER = ("from terl import Config; from terl.envs.icub import ICubScene; "
          "s = ICubScene(Config().icub); s.reset(); f = s.render(160, 120); "
          "print(f.shape, f.std() > 0)")


def render_in_subprocess(gl=None):
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    if gl is not None:
        env["MUJOCO_GL"] = gl
    return subprocess.run([sys.executable, "-c", RENDER], capture_output=True, text=True, env=env)


def test_rendering_gives_a_frame_headless():  # MUJOCO_GL unset: terl picks EGL
    result = render_in_subprocess()
    assert result.returncode == 0 and "(120, 160, 3) True" in result.stdout, result.stderr


@pytest.mark.parametrize("gl", ["osmesa", "no-such-backend"])
def test_a_broken_gl_backend_names_the_fix(gl):
    import ctypes.util
    if gl == "osmesa" and ctypes.util.find_library("OSMesa"):
        pytest.skip("libOSMesa is installed here: osmesa is not a broken backend")
    result = render_in_subprocess(gl=gl)
    assert result.returncode != 0 and "set MUJOCO_GL=egl" in result.stderr, result.stderr


def test_a_short_icub_run_executes_end_to_end(tmp_path):
    from terl import make_config, run_experiment
    from terl.analysis.report import report

    config = make_config("icub", seeds=[0], overrides=["experiment.trials_per_task=[4, 4]",
                                                       "experiment.forgetting_trials=2",
                                                       "icub.timeout=120"])
    assert config.agent.eta_actor == 2.0 and config.agent.sigma2_actor_gating == 0.3  # Table 2, 3D
    assert config.features.grid_size == 8 and config.experiment.models == ("TERL", "EXP")
    table = run_experiment(config, tmp_path, workers=1, progress=False)
    assert set(table.column("outcome").to_pylist()) <= {"target", "obstacle", "other", "timeout"}
    assert set(table.column("task").to_pylist()) == {"B", "C"}
    reward_of = {"target": 1.0, "obstacle": -0.5, "other": 0.0, "timeout": 0.0}  # Sec. 3.5
    outcomes, rewards = table.column("outcome").to_pylist(), table.column("reward").to_pylist()
    assert all(reward == reward_of[o] for o, reward in zip(outcomes, rewards))
    paths = report(tmp_path)
    for name in ("fig12", "fig13", "fig14"):
        assert paths[name].stat().st_size > 10_000


def test_an_icub_run_of_one_model_and_other_seeds_is_reported(tmp_path):
    """`terl run icub --models EXP` once crashed in the report (Fig. 14 wanted TERL seed 0)."""
    from terl import make_config, run_experiment
    from terl.analysis.paper_figures import fig14_lane
    from terl.analysis.report import report

    config = make_config("icub", seeds=[3], models=["EXP"],
                         overrides=["experiment.trials_per_task=[2, 2]",
                                    "experiment.forgetting_trials=1", "icub.timeout=60"])
    run_experiment(config, tmp_path, workers=1, progress=False)
    assert fig14_lane(config, tmp_path) == ("EXP", 3)
    paths = report(tmp_path)
    for name in ("fig12", "fig13", "fig14"):
        assert paths[name].stat().st_size > 10_000


@pytest.mark.parametrize("setting,message", [
    ("icub.sphere_B=[0.4, 0.4, 0.9]", "icub.sphere_B = [0.4, 0.4, 0.9] is not allowed: outside the "
                                      "reachable workspace"),
    ("icub.variant='iCubMars01'", "icub.variant = 'iCubMars01' is not allowed"),
    ("icub.action_low_deg=[-100, 10, -10, 20]", "icub.action_low_deg[0] = -100.0 deg is not allowed"),
])
def test_cli_rejects_bad_icub_settings_before_running(setting, message, tmp_path):
    result = subprocess.run([sys.executable, "-m", "terl.cli", "run", "icub", "--seeds", "1",
                             "--set", setting, "--out", str(tmp_path), "--no-progress"],
                            capture_output=True, text=True)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert not (tmp_path / "lanes").exists()


def test_the_config_timeout_truncates_the_icub_env():
    from terl import make_config

    env = gym.make("terl/ICubReach-v0", config=make_config("icub", overrides=["icub.timeout=5"]))
    env.reset()
    ends = [env.step(np.full(4, 0.5, np.float32))[2:4] for _ in range(5)]
    assert ends[-1] == (False, True) and not any(any(e) for e in ends[:-1])

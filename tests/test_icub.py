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
from terl.envs.icub import (
    ARM_JOINTS,
    ICubModelError,
    ICubScene,
    build_model,
    check_spheres_reachable,
    closest_posture,
)

from conftest import cli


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
    assert model.opt.timestep == 0.002  # D67: docs/spec.md §7's gains / 16
    np.testing.assert_array_equal(model.actuator_gainprm[:, 0], [1.25, 1.25, 0.625, 0.5])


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
    """From a posture 25 deg away (one joint at a time, within the limits; the first whose
    move meets no other sphere on its way), the PD move to the sphere's touch posture ends on it, with its
    reward and outcome."""
    posture, _gap = closest_posture(scene, scene.centres["ABC".index(sphere)])
    for joint in (3, 1, 2, 0):
        for turn in (-25.0, 25.0):
            env = gym.make("terl/ICubReach-v0")
            start = posture.copy()
            start[joint] += turn
            try:
                env.reset(options={"posture": start})
            except ValueError:  # outside the joint limits
                continue
            if env.unwrapped.scene.touched() is not None:
                continue
            total, terminated, info = run_to(env, start, posture)
            if info.get("touched") in (None, sphere):
                assert terminated and info["outcome"] == outcome and info["touched"] == sphere
                assert total == reward
                return
    pytest.fail(f"every move to {sphere}'s touch posture met another sphere first")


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
    with pytest.raises(
        ICubModelError, match=r"icub.action_high_deg\[3\] = 120.0 deg is not allowed"
    ):
        build_model(
            apply_overrides(Config(), ["icub.action_high_deg=[-15, 110, 75, 120]"]).icub,
            cache=False,
        )
    far = ICubScene(apply_overrides(Config(), ["icub.sphere_C=[0.5, 0.0, 0.2]"]).icub)
    with pytest.raises(ICubModelError, match="icub.sphere_C = .* outside the reachable workspace"):
        check_spheres_reachable(far)


@pytest.mark.slow
def test_default_spheres_are_reachable(scene):
    check_spheres_reachable(scene)


def test_a_repeated_posture_search_returns_the_first_ones_results(scene):
    """posture_searches keeps a process's results per (config, point, starts), for scenes built
    from their config only; a kept result is the search's own and a copy."""
    from terl.envs import icub

    point = scene.centres[1] + 0.01
    first = icub.posture_searches(scene, point, 2)
    kept = icub.posture_searches(scene, point, 2)
    fresh = icub._search_postures(scene, point, 2)
    for a, b, c in zip(first, kept, fresh):
        assert a.fun == b.fun == c.fun and np.array_equal(a.x, b.x) and np.array_equal(a.x, c.x)
    kept[0].x[:] = 0.0
    assert np.array_equal(icub.posture_searches(scene, point, 2)[0].x, first[0].x)
    own = ICubScene(scene.icub, model=scene.model)  # a model its config did not build here
    before = len(icub._SEARCHES)
    icub.posture_searches(own, point + 0.01, 2)
    assert len(icub._SEARCHES) == before


RENDER = (
    "from terl import Config; from terl.envs.icub import ICubScene; "
    "s = ICubScene(Config().icub, visual=True); s.reset(); f = s.render(160, 120); "
    "print(f.shape, f.std() > 0)"
)


def render_in_subprocess(gl=None, first=""):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    if gl is not None:
        env["MUJOCO_GL"] = gl
    return subprocess.run(
        [sys.executable, "-c", first + RENDER], capture_output=True, text=True, env=env
    )


@pytest.mark.slow
def test_rendering_gives_a_frame_headless():  # MUJOCO_GL unset: terl picks EGL
    result = render_in_subprocess()
    assert result.returncode == 0 and "(120, 160, 3) True" in result.stdout, result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("gl", ["osmesa", "no-such-backend"])
def test_a_broken_gl_backend_names_the_fix(gl):
    import ctypes.util

    if gl == "osmesa" and ctypes.util.find_library("OSMesa"):
        pytest.skip("libOSMesa is installed here: osmesa is not a broken backend")
    result = render_in_subprocess(gl=gl)
    assert result.returncode != 0 and "set MUJOCO_GL=egl" in result.stderr, result.stderr


@pytest.mark.slow
def test_mujoco_imported_before_terl_headless_names_the_fix():
    # mujoco picks GLFW on import without MUJOCO_GL; terl's own headless rule then comes
    # too late, and the message must say so (it used to say "set MUJOCO_GL=egl" with it set)
    result = render_in_subprocess(first="import mujoco; ")
    assert result.returncode != 0, result.stdout
    assert "set MUJOCO_GL=egl before mujoco is first imported" in result.stderr, result.stderr
    assert "import terl before mujoco" in result.stderr


@pytest.mark.slow
# beside the tiny reproduction, whose iCub config it shares (icub.timeout = 150): its scene's
# measurements (postures, geometry, movement time) are then those of the process's caches
@pytest.mark.xdist_group("tiny-reproduction")
def test_a_short_icub_run_executes_end_to_end(tmp_path):
    from terl import make_config, run_experiment
    from terl.analysis.report import report

    config = make_config(
        "icub",
        seeds=[0],
        overrides=[
            "experiment.trials_per_task=[4, 4]",
            "experiment.forgetting_trials=2",
            "icub.timeout=150",
        ],
    )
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
    from terl.analysis.reproduction import icub_scene_markdown

    scene = icub_scene_markdown(table, config)
    for row in (
        "1. obstacle in the way (B)",
        "1. obstacle in the way (C)",
        "2. distinct targets",
        "3. difficulty (EXP, B)",
        "3. difficulty (TERL, C)",
        "4. dynamics",
        "TERL vs EXP, mean reward over the first 500 trials of C",
        "| 0 |",
    ):
        assert row in scene, row


def test_solved_at_is_the_first_window_above_the_level():
    from terl.analysis.claims import solved_at

    rewards = np.zeros((2, 400))
    rewards[0, 150:] = 1.0  # the first window above 0.8: trials 131-230 (81 ones), ending at 231
    assert solved_at(rewards) == [231, None]


@pytest.mark.slow
def test_an_icub_run_of_one_model_and_other_seeds_is_reported(tmp_path):
    """`terl run icub --models EXP` once crashed in the report (Fig. 14 wanted TERL seed 0)."""
    from terl import make_config, run_experiment
    from terl.analysis.paper_figures import fig14_lanes
    from terl.analysis.report import report

    config = make_config(
        "icub",
        seeds=[3],
        models=["EXP"],
        overrides=[
            "experiment.trials_per_task=[2, 2]",
            "experiment.forgetting_trials=1",
            "icub.timeout=60",
        ],
    )
    run_experiment(config, tmp_path, workers=1, progress=False)
    assert fig14_lanes(config, tmp_path) == [("EXP", 3)]
    paths = report(tmp_path)
    for name in ("fig12", "fig13", "fig14"):
        assert paths[name].stat().st_size > 10_000


@pytest.mark.parametrize(
    "setting,message",
    [
        (
            "icub.sphere_B=[0.4, 0.4, 0.9]",
            "icub.sphere_B = [0.4, 0.4, 0.9] is not allowed: outside the reachable workspace",
        ),
        ("icub.variant='iCubMars01'", "icub.variant = 'iCubMars01' is not allowed"),
        (
            "icub.action_low_deg=[-100, 10, -10, 20]",
            "icub.action_low_deg[0] = -100.0 deg is not allowed",
        ),
    ],
)
def test_cli_rejects_bad_icub_settings_before_running(setting, message, tmp_path):
    result = cli(
        "run", "icub", "--seeds", "1", "--set", setting, "--out", tmp_path, "--no-progress"
    )
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert not (tmp_path / "lanes").exists()


def test_the_config_timeout_truncates_the_icub_env():
    from terl import make_config

    env = gym.make("terl/ICubReach-v0", config=make_config("icub", overrides=["icub.timeout=5"]))
    env.reset()
    ends = [env.step(np.full(4, 0.5, np.float32))[2:4] for _ in range(5)]
    assert ends[-1] == (False, True) and not any(any(e) for e in ends[:-1])


def test_the_lean_learning_model_moves_as_the_full_model():  # D64
    import mujoco

    icub = Config().icub
    lean, full = build_model(icub, cache=False), build_model(icub, cache=False, visual=True)
    assert lean.ngeom < full.ngeom and lean.nmesh < full.nmesh
    paths = []
    for model in (lean, full):
        scene = ICubScene(icub, model=model)
        scene.reset()
        paths.append([scene.step(np.array([0.2, 0.7, 0.4, 0.9]))[0] for _ in range(60)])
        assert isinstance(scene.data, mujoco.MjData)
    np.testing.assert_array_equal(paths[0], paths[1])


def test_the_compiled_loop_steps_the_plant_as_the_env_does():
    """The compiled iCub loop executes a_{t-1} to reach s_t: replaying a trial's executed
    actions through the Gymnasium env gives the trial's postures, step for step."""
    from terl import make_config
    from terl.engine.records import trace_width
    from terl.experiments.lane import Lane

    config = make_config("icub", seeds=[0], models=["EXP"], overrides=["icub.timeout=60"])
    lane = Lane(config, "EXP", 0)
    trace = np.full((61, trace_width(4, lane.n_experts)), np.nan)
    out = lane.trials(np.array([1]), True, trace=trace)
    steps = int(out["steps"][0])
    env = gym.make("terl/ICubReach-v0", config=config, task="C")
    obs, _ = env.reset()
    np.testing.assert_array_equal(
        obs["angles"],
        np.clip(
            trace[0, :4], env.observation_space["angles"].low, env.observation_space["angles"].high
        ),
    )
    for t in range(1, steps):
        obs, *_ = env.step(trace[t - 1, 4:8])
        np.testing.assert_array_equal(
            env.unwrapped.scene.plant.qpos[env.unwrapped.scene.qadr], trace[t, :4]
        )


@pytest.mark.slow
def test_the_default_scene_puts_the_obstacle_in_the_way_of_two_distinct_targets():
    """Issue 9's property 1 and D76's rule 1, geometrically: the straight PD move to
    each target's touch posture (the one nearest the start posture, as
    :func:`terl.analysis.icub_scene.scene_geometry` picks it) hits A; no posture touches
    both targets, nor C and A."""
    from terl.analysis.icub_scene import pd_move, touch_posture

    icub = Config().icub
    scene = ICubScene(icub)
    for target in ("B", "C"):
        posture = touch_posture(
            scene, np.array(getattr(icub, f"sphere_{target}")), np.array(icub.start_posture_deg)
        )
        assert pd_move(scene, posture)[0] == "A", target
    reach = icub.sphere_radius + icub.palm_radius
    assert np.linalg.norm(np.subtract(icub.sphere_B, icub.sphere_C)) > 2 * reach
    assert np.linalg.norm(np.subtract(icub.sphere_A, icub.sphere_C)) > 2 * reach


def test_a_pd_move_can_ignore_the_spheres_on_its_way(scene):
    """The scene search places A on the hand path of a PD move (D63, round 2): that
    path must not end where some other scene's sphere happens to be touched."""
    from terl.analysis.icub_scene import pd_move

    posture, _ = closest_posture(scene, scene.centres[0])  # a move that touches A
    touched, stopped = pd_move(scene, posture, steps=300)
    elsewhere = ICubScene(apply_overrides(Config(), ["icub.sphere_A=[-0.25, -0.25, 0.35]"]).icub)
    _, full = pd_move(scene, posture, steps=300, stop_on_touch=False)
    _, full_elsewhere = pd_move(elsewhere, posture, steps=300, stop_on_touch=False)
    assert touched is not None and len(stopped) < len(full) == 301
    np.testing.assert_array_equal(full, full_elsewhere)
    np.testing.assert_array_equal(full[: len(stopped)], stopped)


def test_the_default_gains_move_the_hand_at_a_plausible_speed():  # D67
    from terl.analysis.icub_scene import move_dynamics

    d = move_dynamics(Config())
    assert 0.2 < d["peak_hand_speed_m_s"] < 1.0 and 0.5 < d["settle_1cm_s"] < 2.0


@pytest.mark.slow
def test_the_icub_protocols_M_follows_its_movement_time():  # D72, Sec. 2.3.8
    from terl import make_config
    from terl.analysis.icub_scene import icub_movement_steps
    from terl.analysis.movement import planar_movement_steps, scaled_exploitation_steps

    planar, icub = make_config("similar"), make_config("icub")
    planar_steps, icub_steps = planar_movement_steps(planar), icub_movement_steps(icub)
    assert 40 < planar_steps < planar.agent.exploitation_steps == 100 < icub_steps  # Table 2's M
    assert icub.agent.exploitation_steps == scaled_exploitation_steps(100, planar_steps, icub_steps)
    assert make_config("icub", preset="paper").agent.exploitation_steps == 220  # a protocol value


def test_a_trace_of_the_wrong_width_is_refused():
    from terl import make_config
    from terl.experiments.lane import Lane

    lane = Lane(make_config("icub", seeds=[0], models=["EXP"]), "EXP", 0)
    with pytest.raises(
        ValueError,
        match=r"trace of shape \(5, 16\) is not allowed: it needs "
        r"trace_width\(4, 2\) = 20 columns",
    ):
        lane.trials(np.array([0]), True, trace=np.zeros((5, 16)))


def test_the_3d_protocol_keeps_its_preset_label_with_its_agent_fields():  # D66
    from terl import make_config

    assert make_config("icub").agent.learn_actor_bias is False
    assert make_config("icub").preset == "reproduce"
    assert make_config("icub", preset="paper").preset == "paper"
    assert make_config("icub", overrides=["agent.learn_actor_bias=true"]).preset == "custom"
    assert make_config("similar").agent.learn_actor_bias is True


def test_the_compiled_plant_turns_mujocos_profiling_clock_off():  # D69
    """c_api() clears mjcb_time (the bindings' clock, read at every timer of mj_step); a
    step then measures no duration (the dynamics are the other tests' business)."""
    import ctypes

    import mujoco

    from terl.envs.icub import c_api, mujoco_library

    c_api()
    assert ctypes.c_void_p.in_dll(mujoco_library(), "mjcb_time").value is None
    scene = ICubScene(Config().icub)
    model, data = scene.model, scene.data
    mujoco.mj_resetData(model, data)
    data.ctrl[:] = 0.3
    mujoco.mj_step(model, data)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0.0  # no clock was read


def _scene_search():
    """tools/icub_scene_search.py as a module (the tools are scripts, not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "icub_scene_search.py"
    spec = importlib.util.spec_from_file_location("icub_scene_search", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_default_scene_is_the_first_candidate_that_passes_d95():  # D95
    """Of the scored rows of docs/icub_scene_d95.json, in D76's order (clearance, joint
    distance, index), the first that passes rule 3 with D95's difficulty band is the
    `[icub]` default; D76's choice (candidate 16) passes without the band and fails with
    it: the band is what moved C."""
    import json
    from pathlib import Path

    search = _scene_search()
    rows = json.loads(
        (Path(__file__).resolve().parents[1] / "docs" / "icub_scene_d95.json").read_text()
    )
    confirmed = sorted(
        (r for r in rows if "confirm" in r),
        key=lambda r: (r["clearance"], r["geometry"]["joint_distance_deg"], r["candidate"]),
    )
    first = {
        band: next(r for r in confirmed if search.transfer_pass(r["confirm"], band))
        for band in (False, True)
    }
    assert first[False]["candidate"] == 16 and first[True]["candidate"] == 23
    assert tuple(first[True]["spheres"]["C"]) == tuple(Config().icub.sphere_C)
    assert search.difficulty_ratio(first[False]["confirm"]) > search.DIFFICULTY_BAND[1]
    low, high = search.DIFFICULTY_BAND
    assert low <= search.difficulty_ratio(first[True]["confirm"]) <= high
    assert search.difficulty_ratio({"solved_B": [900, None], "solved_C": [800, 900]}) == np.inf

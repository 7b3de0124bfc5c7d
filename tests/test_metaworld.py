"""Meta-World's reaching goals as tasks (D80-D82), Continual World's metrics and the SAC
baselines (D83).

The config, goal-rule and metric tests need neither Meta-World nor Stable-Baselines3; the
environment and protocol tests need Meta-World (``terl[metaworld]``), the SAC tests also
Stable-Baselines3 (``terl[baselines]``): CI runs them in its MuJoCo 3.3 venv, which has both.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pytest

from terl.analysis.continual import (
    CRITERION_WINDOW,
    continual_rows,
    continual_values,
    trials_to_criterion,
)
from terl.analysis.transfer_geometry import derive_reach_goals
from terl.config import ConfigError
from terl.experiments.protocols import make_config

from conftest import synthetic_table

S, F = 10, 600  # synthetic_table: steps < 600 is a success ('target')

EXTRAS = {"metaworld": "terl[metaworld]", "stable_baselines3": "terl[baselines]"}


def needs(module: str) -> None:
    pytest.importorskip(
        module, reason=f"needs {EXTRAS[module]}: .ci/run runs it in its MuJoCo 3.3 venv"
    )


# --- config -------------------------------------------------------------------------------


def test_metaworld_needs_one_goal_per_task():
    with pytest.raises(ConfigError, match=r"metaworld.goals = \[12, 42\] .* one goal per task"):
        make_config("metaworld", overrides=["metaworld.goals=[12, 42]"])


@pytest.mark.parametrize(
    "override, message",
    [
        ("metaworld.timeout=201", r"metaworld.timeout = 201 is not allowed: must be 1 ... 200"),
        ("metaworld.goals=[1, 2, 3, 4, 5, 50]", r"distinct whole numbers in 0 ... 49"),
        ("metaworld.action_map='velocity'", r"choose one of 'equilibrium_point', 'move'"),
        ("metaworld.reward='dense'", r"choose one of 'success', 'shaped'"),
        ("metaworld.feature_low=[0.3, 0.45, 0.0]", r"must lie below metaworld.feature_high"),
    ],
)
def test_metaworld_fields_are_checked(override, message):
    with pytest.raises(ConfigError, match=message):
        make_config("metaworld", overrides=[override])


def test_sac_baselines_run_on_the_gym_plants_only():
    with pytest.raises(ConfigError, match=r"SAC-FT, which run on the gym and metaworld plants"):
        make_config("similar", models=["TERL", "SAC-FT"])
    assert make_config("metaworld", models=["SAC-FT", "SAC-ST"]).experiment.models == (
        "SAC-FT",
        "SAC-ST",
    )


def test_metaworld_protocols():
    seq, inter = make_config("metaworld"), make_config("metaworld-interleaved")
    assert seq.experiment.plant == inter.experiment.plant == "metaworld"
    assert seq.experiment.trials_per_task == (250,) * 6 and inter.experiment.trials_per_task == (
        1500,
    )
    assert seq.agent.n_experts == inter.agent.n_experts == 30
    assert (seq.features.grid_size, seq.features.units, seq.features.distance) == (
        7,
        "unit",
        "squared",
    )
    assert math.isclose(seq.features.sigma2, (1 / 6) ** 2)
    assert seq.timeout == 200 and seq.preset == "reproduce"


# --- D82's goal rule, on made-up geometry -----------------------------------------------------


def test_the_goal_rule_picks_the_farthest_pair_and_ring_goals():
    rho = 0.05
    goals = np.array(
        [
            [0.0, 0.0, 0.0],  # 0: A, with 1 the farthest pair (0.6 m)
            [0.6, 0.0, 0.0],  # 1: B
            [0.075, 0.0, 0.0],  # 2: 1.5 rho from A -> C
            [0.035, 0.062, 0.0],  # 3: 1.42 rho from A, > rho from 2 -> E
            [0.02, 0.02, 0.0],  # 4: inside A's radius: A's skill already reaches it
            [0.52, 0.0, 0.0],  # 5: 1.6 rho from B, 5 mm from 8
            [0.56, 0.08, 0.0],  # 6: 1.79 rho from B -> F
            [0.49, 0.0, 0.0],  # 7: 2.2 rho from B: too far
            [0.525, 0.0, 0.0],  # 8: 1.5 rho from B -> D
            [0.3, 0.0, 0.0],  # 9: between the clusters
        ]
    )
    untrained = np.array([0.3, 0.5, 0.0])
    chosen = derive_reach_goals(goals, untrained, range(10), rho)
    assert chosen == {"A": 0, "B": 1, "C": 2, "D": 8, "E": 3, "F": 6}
    # a goal the scripted controller cannot reach is never chosen
    assert derive_reach_goals(goals, untrained, [0, 1, 2, 3, 5, 6, 7, 9], rho)["D"] == 5
    # a later goal must lie nearer its source than the untrained skill's end
    with pytest.raises(ValueError, match="no two-cluster structure"):
        derive_reach_goals(goals, goals[0] + [0.06, 0, 0], range(10), rho)


# --- Continual World's metrics against a hand computation ------------------------------------


def _two_task_run():
    """TERL and EXP, two seeds, tasks A then B (4 learning trials each), 2 frozen trials."""
    blocks = {
        ("TERL", "learn", 0, "A"): [[F, F, S, S], [F, S, S, S]],
        ("TERL", "before", 0, "A"): [[S, S], [S, S]],
        ("TERL", "learn", 1, "B"): [[S, S, S, S], [F, S, S, S]],
        ("TERL", "after", 1, "A"): [[S, F], [S, S]],
        ("TERL", "before", 1, "B"): [[S, S], [S, F]],
        ("EXP", "learn", 0, "A"): [[F, F, F, S], [F, F, S, S]],
        ("EXP", "before", 0, "A"): [[S, F], [S, S]],
        ("EXP", "learn", 1, "B"): [[F, F, S, S], [F, S, S, S]],
        ("EXP", "after", 1, "A"): [[S, F], [S, S]],
        ("EXP", "before", 1, "B"): [[S, S], [S, S]],
    }
    return synthetic_table("metaworld", blocks)


def test_continual_values_per_lane():
    models, tasks, values = continual_values(_two_task_run())
    assert models == ["TERL", "EXP"] and tasks == ["A", "B"]
    a, b = values[("TERL", 0)]["A"], values[("TERL", 0)]["B"]
    assert (a["auc"], a["own_end"], a["final"]) == (0.5, 1.0, 0.5)
    assert (b["auc"], b["own_end"], b["final"]) == (1.0, 1.0, 1.0)
    assert values[("TERL", 1)]["B"]["final"] == 0.5


def test_continual_rows_follow_continual_worlds_definitions():
    rows = {r["model"]: r for r in continual_rows(_two_task_run())}
    terl, exp = rows["TERL"], rows["EXP"]
    # performance: mean over tasks of the final frozen success, then over seeds
    assert math.isclose(terl["performance"][0], np.mean([(0.5 + 1.0) / 2, (1.0 + 0.5) / 2]))
    # forgetting: p_A(end of A) - p_A(end), every task but the last
    assert math.isclose(terl["forgetting"][0], np.mean([1.0 - 0.5, 1.0 - 1.0]))
    assert math.isclose(exp["forgetting"][0], np.mean([0.5 - 0.5, 1.0 - 1.0]))
    # forward transfer against EXP's mean AUC per task: (AUC - ref) / (1 - ref)
    ref_a, ref_b = np.mean([0.25, 0.5]), np.mean([0.5, 0.75])
    ft = [
        ((0.5 - ref_a) / (1 - ref_a) + (1.0 - ref_b) / (1 - ref_b)) / 2,
        ((0.75 - ref_a) / (1 - ref_a) + (0.75 - ref_b) / (1 - ref_b)) / 2,
    ]
    assert math.isclose(terl["ft"][0], np.mean(ft)) and terl["ft_reference"] == "EXP"
    low, high = terl["ft"][1:]
    assert low <= np.mean(ft) <= high
    assert "ft" not in exp  # EXP is its own reference
    # no block of 4 trials has the criterion's window
    assert terl["reached"] == 0 and terl["blocks"] == 4


def _both_families_run():
    """:func:`_two_task_run` with SAC-FT and SAC-ST beside it (their own success curves)."""
    table = _two_task_run().to_pylist()
    sac = {
        ("SAC-ST", "learn", 0, "A"): [[F, F, F, F], [F, F, F, S]],
        ("SAC-ST", "before", 0, "A"): [[F, F], [S, F]],
        ("SAC-ST", "learn", 1, "B"): [[F, F, F, S], [F, F, S, S]],
        ("SAC-ST", "before", 1, "B"): [[S, F], [S, S]],
        ("SAC-FT", "learn", 0, "A"): [[F, F, S, F], [F, F, F, F]],
        ("SAC-FT", "before", 0, "A"): [[F, F], [F, F]],
        ("SAC-FT", "learn", 1, "B"): [[F, S, S, S], [F, F, S, F]],
        ("SAC-FT", "after", 1, "A"): [[F, F], [F, F]],
        ("SAC-FT", "before", 1, "B"): [[S, S], [F, S]],
    }
    return pa.Table.from_pylist(table + synthetic_table("metaworld", sac).to_pylist())


def test_both_families_are_compared_with_each_others_learner_from_scratch():
    rows = {r["model"]: r for r in continual_rows(_both_families_run())}
    # AUC per seed and task, by hand from the curves above
    auc = {
        "TERL": {"A": [0.5, 0.75], "B": [1.0, 0.75]},
        "EXP": {"A": [0.25, 0.5], "B": [0.5, 0.75]},
        "SAC-FT": {"A": [0.25, 0.0], "B": [0.75, 0.25]},
        "SAC-ST": {"A": [0.0, 0.25], "B": [0.25, 0.5]},
    }

    def ft(model, reference):  # FT_i against the reference's mean AUC_i, mean over tasks
        ref = {t: np.mean(auc[reference][t]) for t in "AB"}
        per_seed = [
            np.mean([(auc[model][t][s] - ref[t]) / (1 - ref[t]) for t in "AB"]) for s in (0, 1)
        ]
        return np.mean(per_seed)

    assert rows["SAC-FT"]["ft_reference"] == "SAC-ST"
    assert math.isclose(rows["SAC-FT"]["ft"][0], ft("SAC-FT", "SAC-ST"))
    assert math.isclose(rows["SAC-FT"]["ft_vs"]["EXP"][0], ft("SAC-FT", "EXP"))
    assert math.isclose(rows["TERL"]["ft_vs"]["SAC-ST"][0], ft("TERL", "SAC-ST"))
    assert math.isclose(rows["TERL"]["ft_vs"]["EXP"][0], rows["TERL"]["ft"][0])
    # each learner from scratch against the other family's, not against itself
    assert set(rows["EXP"]["ft_vs"]) == {"SAC-ST"} and set(rows["SAC-ST"]["ft_vs"]) == {"EXP"}
    assert math.isclose(rows["EXP"]["ft_vs"]["SAC-ST"][0], ft("EXP", "SAC-ST"))
    # one family alone: no comparison across families
    assert all(r["ft_vs"] == {} for r in continual_rows(_two_task_run()))


def test_a_criterion_no_block_reached_reads_as_a_dash_not_nan():
    from terl.analysis.report import _model_cells

    terl = next(r for r in continual_rows(_two_task_run()) if r["model"] == "TERL")
    cells = _model_cells(terl, {}, [])
    assert cells[-3:] == ["— (0/4)", "—", "—"]  # trials and steps to 0.9, ms / step


def test_every_lane_model_has_a_colour_of_its_own():
    from terl.analysis.figures import COLOURS
    from terl.config import LANE_MODELS

    assert set(COLOURS) == set(LANE_MODELS)  # SAC-FT and SAC-ST were both black
    assert len(set(COLOURS.values())) == len(COLOURS)


def test_trials_to_criterion():
    success = np.array([0.0] * 10 + [1.0] * 30)
    steps = np.arange(1, 41)
    # the 25-trial window first holds 23 successes (0.92 >= 0.9) at trial 33
    assert trials_to_criterion(success, steps) == (33.0, float(steps[:33].sum()))
    assert all(math.isnan(x) for x in trials_to_criterion(np.ones(CRITERION_WINDOW - 1), steps))
    assert all(math.isnan(x) for x in trials_to_criterion(np.r_[np.ones(22), np.zeros(30)], steps))


# --- the environment (Meta-World) -------------------------------------------------------------


@pytest.fixture(scope="module")
def reach_env():
    needs("metaworld")
    from terl.envs.metaworld_reach import MetaWorldReachEnv

    env = MetaWorldReachEnv(goals={"A": 12, "B": 42}, timeout=60, gamma=0.9)
    yield env
    env.close()


def test_every_reset_starts_the_hand_at_the_same_place(reach_env):
    first, info = reach_env.reset(seed=1, options={"task": "A"})
    again, _ = reach_env.reset(seed=2, options={"task": "B"})
    assert np.array_equal(first, again) and first.shape == (3,)
    assert info["task"] == "A" and reach_env.goal is not None
    with pytest.raises(ValueError, match="task 'C' is not one of this environment's goals: A, B"):
        reach_env.reset(options={"task": "C"})


def test_the_equilibrium_point_moves_the_mocap_to_the_target_at_1_cm_per_step(reach_env):
    reach_env.reset(options={"task": "A"})
    inner = reach_env.inner
    start = inner.data.mocap_pos[0].copy()
    target = start + np.array([0.035, -0.02, 0.004])
    path = [start]
    for _ in range(6):
        reach_env.step(target)
        path.append(inner.data.mocap_pos[0].copy())
    moves = np.diff(np.array(path), axis=0)
    # D80: clip((target - mocap) / 1 cm, -1, 1): 1 cm a step per axis, then the rest, then 0
    assert np.allclose(moves[:, 0], [0.01, 0.01, 0.01, 0.005, 0, 0], atol=1e-6)
    assert np.allclose(moves[:, 1], [-0.01, -0.01, 0, 0, 0, 0], atol=1e-6)
    assert np.allclose(moves[:, 2], [0.004, 0, 0, 0, 0, 0], atol=1e-6)


def test_the_move_map_passes_the_move_through():
    needs("metaworld")
    from terl.envs.metaworld_reach import MetaWorldReachEnv

    env = MetaWorldReachEnv(goals={"A": 12}, action_map="move")
    env.reset(options={"task": "A"})
    before = env.inner.data.mocap_pos[0].copy()
    env.step(np.array([0.5, 0.0, -1.0]))
    assert np.allclose(env.inner.data.mocap_pos[0] - before, [0.005, 0.0, -0.01], atol=1e-6)
    env.close()


def _scripted_trial(env, task):
    """A proportional controller to the goal: the rewards and tcp distances of the trial."""
    _, info = env.reset(options={"task": task})
    distances, rewards, ends = [info["tcp_distance"]], [], []
    for _ in range(env.timeout):
        move = np.clip((env.goal - env.inner.tcp_center) / 0.01, -1, 1)
        _, r, terminated, truncated, info = env.step(env.inner.data.mocap_pos[0] + 0.01 * move)
        distances.append(info["tcp_distance"])
        rewards.append(r)
        ends.append((terminated, truncated, info.get("outcome")))
        if terminated or truncated:
            break
    return np.array(distances), np.array(rewards), ends


def test_the_shaped_reward_is_potential_based_on_the_tcp(reach_env):
    d, r, ends = _scripted_trial(reach_env, "A")
    k, gamma = reach_env.shaping_scale, reach_env.gamma
    assert ends[-1] == (True, False, "target") and d[-1] <= 0.05 < d[-2]
    # F = gamma Phi(s') - Phi(s), Phi = -k d; Phi(absorbing) = 0 and 1 at success (D81)
    assert np.allclose(r[:-1], -k * gamma * d[1:-1] + k * d[:-2])
    assert math.isclose(r[-1], 1.0 + k * d[-2])
    # the distance is the tcp's, not the hand body's obs[:3]
    assert math.isclose(d[-1], float(np.linalg.norm(reach_env.inner.tcp_center - reach_env.goal)))


def test_the_success_reward_alone():
    needs("metaworld")
    from terl.envs.metaworld_reach import MetaWorldReachEnv

    env = MetaWorldReachEnv(goals={"B": 42}, reward="success", timeout=60)
    _, r, ends = _scripted_trial(env, "B")
    assert ends[-1][0] and np.all(r[:-1] == 0.0) and r[-1] == 1.0
    env.close()


# --- the protocol through the lanes (Meta-World) ----------------------------------------------


def _tiny(models, **extra):
    overrides = [
        'experiment.tasks=["A", "B"]',
        "experiment.trials_per_task=[3, 3]",
        "metaworld.goals=[12, 42]",
        "metaworld.timeout=25",
        "experiment.forgetting_trials=2",
        *(f"{k}={v}" for k, v in extra.items()),
    ]
    return make_config("metaworld", seeds=[0], models=models, overrides=overrides)


def test_a_metaworld_lane_is_deterministic_and_records_every_trial():
    needs("metaworld")
    from terl.experiments.lane import run_lane

    config = _tiny(["TERL"])
    table = run_lane(config, "TERL", 0)
    assert table.equals(run_lane(config, "TERL", 0))
    phases = table.column("phase").to_pylist()
    assert phases.count("learn") == 6 and phases.count("before") == 4
    assert phases.count("after") == 2
    assert set(table.column("outcome").to_pylist()) <= {"target", "timeout"}
    assert max(table.column("steps").to_pylist()) <= 25


#: the CLI options of a tiny two-goal Meta-World run on one worker (3 trials per goal)
TINY_CLI = (
    "--set",
    "experiment.trials_per_task=[3, 3]",
    "--set",
    'experiment.tasks=["A", "B"]',
    "--set",
    "metaworld.goals=[12, 42]",
    "--set",
    "metaworld.timeout=25",
    "--set",
    "experiment.forgetting_trials=2",
    "--workers",
    "1",
    "--no-progress",
)


@pytest.mark.slow
def test_terl_run_metaworld_writes_continual_worlds_report(tmp_path):
    needs("metaworld")
    from conftest import cli

    out = tmp_path / "run"
    result = cli(
        "run",
        "metaworld",
        "--seeds",
        "2",
        "--models",
        "TERL,EXP",
        *TINY_CLI,
        "--out",
        out,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Continual World metrics" in result.stdout
    for name in ("continual.csv", "continual_tasks.csv", "success.png"):
        assert (out / name).stat().st_size > 0
    meta = json.loads((out / "run.json").read_text())
    markdown = (out / "continual.md").read_text()  # the table with the run's own record
    assert "| TERL | 2 |" in markdown and f"source_hash {meta['source_hash']}" in markdown
    assert f"started {meta['started']}, finished {meta['finished']}" in markdown
    assert sorted(p.name for p in (out / "lanes").glob("*.parquet")) == [
        "EXP__seed0.parquet",
        "EXP__seed1.parquet",
        "TERL__seed0.parquet",
        "TERL__seed1.parquet",
    ]


@pytest.mark.slow
def test_terl_report_of_a_metaworld_sweep_writes_every_variants_continual_tables(tmp_path):
    needs("metaworld")
    from conftest import cli

    out, markdown = tmp_path / "sweep", tmp_path / "ablation.md"
    result = cli(
        "sweep",
        "metaworld",
        "--grid",
        "metaworld.reward=shaped,success",
        "--seeds",
        "1",
        "--models",
        "TERL,EXP",
        *TINY_CLI,
        "--out",
        out,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    result = cli("report", out, "--results-md", markdown)
    assert result.returncode == 0, result.stdout + result.stderr
    text = markdown.read_text()
    for variant in ("reward=shaped", "reward=success"):
        meta = json.loads((out / "variants" / variant / "run.json").read_text())
        assert f"- `{variant}`: `metaworld.reward=" in text  # the legend names its field
        assert f"| {variant} | TERL | 1 | " in text and f"| {variant} | EXP | 1 | " in text
        for task in ("A", "B"):  # per task, TERL's against EXP's
            assert f"| {variant} | TERL | {task} |" in text
        assert f"Run of `{variant}` (preset `reproduce`):" in text
        assert f"started {meta['started']}, finished {meta['finished']}" in text
    # each variant's own numbers: its run's report gives the same row
    assert cli("report", out / "variants" / "reward=success").returncode == 0
    own = (out / "variants" / "reward=success" / "continual.md").read_text()
    row = next(line for line in own.splitlines() if line.startswith("| TERL | 1 |"))
    assert f"| reward=success {row}" in text
    empty = tmp_path / "empty"  # a sweep with no finished lane: a clear error, no file
    empty.mkdir()
    (empty / "sweep.toml").write_text((out / "sweep.toml").read_text())
    result = cli("report", empty, "--results-md", tmp_path / "none.md")
    assert result.returncode == 2 and "has no finished lane" in result.stderr, result.stderr
    assert not (tmp_path / "none.md").exists()


# --- the SAC baselines (Meta-World, Stable-Baselines3) ----------------------------------------


@pytest.fixture(scope="module")
def sac_ready():
    needs("metaworld")
    needs("stable_baselines3")


def _sac_lane(model, config=None):
    from terl.experiments.lane import make_lane

    config = config or _tiny([model])
    lane = make_lane(config, model, 0)
    learn_a = lane.trials(np.zeros(3, np.int64), True)
    learn_b = lane.trials(np.ones(3, np.int64), True)
    frozen = lane.trials(np.zeros(2, np.int64), False)
    return lane, learn_a, learn_b, frozen


def test_sac_ft_learns_through_one_network_and_empties_its_buffer_per_task(sac_ready):
    lane, learn_a, learn_b, frozen = _sac_lane("SAC-FT")
    assert list(lane.models) == ["all"]
    sac = lane.models["all"]
    steps = learn_a["steps"].sum() + learn_b["steps"].sum()
    # every environment step of a learning trial reached SAC (plus one placeholder per call)
    assert sac.num_timesteps == steps + 2
    # Continual World's fine-tuning: the buffer holds task B's transitions only
    assert sac.replay_buffer.pos == learn_b["steps"].sum()
    assert np.all((learn_a["steps"] <= 25) & (learn_a["steps"] >= 1))
    assert frozen["actor_prior"].shape == (2, 0)  # no experts
    assert np.all(learn_a["copied"] == -1)
    # the one-hot of the trial's task rides on the observation
    assert lane.env.observation_space.shape == (3 + 2,)


def test_sac_st_keeps_one_sac_per_task(sac_ready, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3's own logger writes
    lane, learn_a, learn_b, _ = _sac_lane("SAC-ST")
    assert list(tmp_path.iterdir()) == []  # nothing written outside the run directory
    assert sorted(lane.models) == ["task0", "task1"]
    assert lane.models["task0"].replay_buffer.pos == learn_a["steps"].sum()
    assert lane.models["task1"].replay_buffer.pos == learn_b["steps"].sum()


def test_a_sac_lane_is_deterministic(sac_ready):
    from terl.experiments.lane import run_lane

    config = _tiny(["SAC-FT"])
    assert run_lane(config, "SAC-FT", 0).equals(run_lane(config, "SAC-FT", 0))


@pytest.mark.parametrize("model, stops", [("SAC-FT", [2, 7]), ("SAC-ST", [7])])
def test_a_sac_lane_stopped_mid_block_resumes_its_checkpoint_bit_for_bit(
    model, stops, sac_ready, tmp_path, monkeypatch
):
    from conftest import assert_checkpoints_resume

    # chunks of one trial: A's 3 learning trials (inside SB3's random first 100 steps), its
    # test (2), B's 3 (gradient steps from the 100th step on), the tests (2 + 2); stopped
    # inside the first block, and inside the second (SAC-ST: its second SAC)
    config = _tiny([model], **{"metaworld.timeout": 30})
    assert_checkpoints_resume(config, model, stops, tmp_path, monkeypatch)


@pytest.mark.slow
def test_terl_run_resumes_sac_lanes(sac_ready, tmp_path):
    from terl.experiments.store import load_results

    from conftest import cli

    out = tmp_path / "run"
    args = [
        "run",
        "metaworld",
        "--seeds",
        "1",
        "--models",
        "SAC-FT,SAC-ST",
        "--set",
        "experiment.trials_per_task=[2, 2]",
        "--set",
        'experiment.tasks=["A", "B"]',
        "--set",
        "metaworld.goals=[12, 42]",
        "--set",
        "metaworld.timeout=20",
        "--set",
        "experiment.forgetting_trials=1",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        out,
    ]
    assert cli(*args).returncode == 0
    first = load_results(out)
    kept = out / "lanes" / "SAC-FT__seed0.parquet"
    stamp = kept.stat().st_mtime_ns
    (out / "lanes" / "SAC-ST__seed0.parquet").unlink()
    again = cli(*args)
    assert again.returncode == 0, again.stdout + again.stderr
    assert kept.stat().st_mtime_ns == stamp  # the finished lane is not run again
    assert load_results(out).equals(first)  # the lost one comes back bit for bit

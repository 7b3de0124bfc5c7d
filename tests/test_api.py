"""The public agent (terl.TERL, terl.train): the contract, bit-identity with the compiled
lanes, save/load, refused spaces, callbacks."""

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import terl
from terl import TERL, Callback, ConfigError, make_config, train
from terl.experiments.lane import Lane
from terl.experiments.store import SCHEMA
from terl.seeding import env_generator

SHORT = ["arm.timeout=150"]


def planar(config):
    env = gym.make("terl/PlanarArmReach-v0", config=config)
    return env


def test_the_contract_runs_a_trial_and_freezes():
    env = gym.make("terl/PlanarArmReach-v0")
    agent = TERL(env.observation_space, env.action_space, n_tasks=4, model="TERL", seed=0)
    obs, _ = env.reset(options={"task": "C"})
    action = agent.start(obs, task=2)
    assert env.action_space.contains(action.astype(np.float32))
    before = agent.state.W_A.copy()
    steps = 0
    while True:
        obs, reward, terminated, truncated, _info = env.step(action)
        action = agent.step(obs, reward, terminated, truncated)
        steps += 1
        if terminated or truncated:
            break
    assert action is None and 1 <= steps <= 600
    assert not np.array_equal(before, agent.state.W_A)  # it learned
    agent.learning = False
    frozen = agent.state.W_A.copy()
    train(agent, env, tasks=["C"], trials=2, progress=False)
    np.testing.assert_array_equal(frozen, agent.state.W_A)  # frozen trials change nothing
    actor, critic = agent.priors(task=2)
    assert actor.shape == critic.shape == (10,) and actor.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("model", ["TERL", "TERLs", "SIM", "EXP"])
def test_train_reproduces_the_compiled_lane_bit_for_bit(model):
    """ "Same" = every per-trial record (steps, reward, outcome, priors, frozen masks,
    learning shares, copies) and every final weight identical: the env draws its start
    postures from the lane's stream and the agent is built from the lane's seed."""
    config = make_config("similar", seeds=[3], models=[model], overrides=SHORT)
    lane = Lane(config, model, 3)
    schedule = [0] * 12 + [1] * 12
    ours = lane.trials(np.array(schedule), learning=True)
    env = planar(config)
    env.unwrapped.np_random = env_generator(3)  # the lane's start-posture stream
    agent = TERL(env.observation_space, env.action_space, n_tasks=2, model=model, seed=3)
    table = train(agent, env, tasks=["C", "D"], trials=[12, 12], progress=False)
    assert table.schema == SCHEMA
    np.testing.assert_array_equal(table.column("steps").to_numpy(), ours["steps"])
    np.testing.assert_array_equal(table.column("reward").to_numpy(), ours["reward"])
    for key in ("actor_prior", "critic_prior", "actor_learning", "copied", "actor_frozen"):
        np.testing.assert_array_equal(np.array(table.column(key).to_pylist()), ours[key], key)
    for name in ("W_A", "b_A", "W_C", "b_C", "W_AG", "W_CG", "failure_rate"):
        np.testing.assert_array_equal(getattr(agent.state, name), getattr(lane.agent, name))
    assert set(table.column("outcome").to_pylist()) <= {"target", "timeout"}


def test_save_and_load_continue_bit_identically(tmp_path):
    config = make_config("similar", overrides=SHORT)
    env_a = planar(config)
    agent = TERL(env_a.observation_space, env_a.action_space, n_tasks=2, seed=5, n_experts=6)
    env_a.reset(seed=11)
    train(agent, env_a, tasks=["C"], trials=4, progress=False)
    obs, _ = env_a.reset(options={"task": "D"})  # save in the middle of a trial
    action = agent.start(obs, task=1)
    for _ in range(7):
        obs, reward, terminated, truncated, _ = env_a.step(action)
        action = agent.step(obs, reward, terminated, truncated)
    path = agent.save(tmp_path / "terl-agent")
    assert path.name == "terl-agent.npz"
    loaded = TERL.load(TERL.load(path).save(tmp_path / "again"))  # a loaded agent saves whole
    env_b = copy.deepcopy(env_a)  # the same arm state and start-posture stream
    results = []
    for agent_x, env_x in ((agent, env_a), (loaded, env_b)):
        act = action
        while act is not None:
            obs, reward, terminated, truncated, _ = env_x.step(act)
            act = agent_x.step(obs, reward, terminated, truncated)
        results.append(train(agent_x, env_x, tasks=["D", "C"], trials=3, progress=False))
    assert results[0].equals(results[1])
    for name in agent.state._fields:
        np.testing.assert_array_equal(getattr(agent.state, name), getattr(loaded.state, name))
    assert loaded.agent_config == agent.agent_config and loaded.model == agent.model
    with pytest.raises(ValueError, match="pass it to TERL.load"):
        space = spaces.Box(0, 1, (2,))
        TERL(space, space, n_tasks=1, feature_map=lambda o: np.ones(3), n_features=3).save(
            tmp_path / "mapped"
        )
        TERL.load(tmp_path / "mapped.npz")


def test_an_agent_file_written_before_d96_and_d71_loads(tmp_path):
    """Such a file holds ``state.trained`` (bool) instead of ``state.learning_trials`` and no
    ``state.failure_steps``: a trained task counts one learning trial, the run is zero."""
    config = make_config("similar", overrides=SHORT)
    env = planar(config)
    agent = TERL(env.observation_space, env.action_space, n_tasks=2, seed=5, n_experts=6)
    env.reset(seed=11)
    train(agent, env, tasks=["C"], trials=3, progress=False)
    path = agent.save(tmp_path / "new")
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    trials = arrays.pop("state.learning_trials")
    assert list(trials) == [3, 0]
    del arrays["state.failure_steps"]
    arrays["state.trained"] = trials > 0
    np.savez(tmp_path / "old.npz", **arrays)
    old = TERL.load(tmp_path / "old.npz")
    assert list(old.state.learning_trials) == [1, 0]
    np.testing.assert_array_equal(old.state.failure_steps, 0.0)
    np.testing.assert_array_equal(old.state.W_A, agent.state.W_A)


@pytest.mark.parametrize(
    "obs_space, act_space, message",
    [
        (spaces.Box(-np.inf, np.inf, (3,)), spaces.Box(0, 1, (2,)), "have no finite bounds"),
        (spaces.Box(0, 1, (2,)), spaces.Discrete(3), "TERL's actions are continuous"),
        (spaces.Box(0, 1, (2,)), spaces.Box(-np.inf, np.inf, (2,)), "infinite bounds"),
        (spaces.Box(0, 1, (6,)), spaces.Box(0, 1, (2,)), "too many"),
        (spaces.Discrete(4), spaces.Box(0, 1, (2,)), "is not supported"),
        (
            spaces.Dict({"v": spaces.Box(-np.inf, np.inf, (2,))}),
            spaces.Box(0, 1, (2,)),
            "no Box entry with finite bounds",
        ),
    ],
)
def test_refused_spaces(obs_space, act_space, message):
    with pytest.raises(ConfigError, match=message):
        TERL(obs_space, act_space, n_tasks=2)


def test_bad_fields_get_the_config_messages():
    space = spaces.Box(0, 1, (2,))
    with pytest.raises(ConfigError, match="agent.kappa = 0.0 is not allowed"):
        TERL(space, space, n_tasks=2, kappa=0.0)
    with pytest.raises(ConfigError, match="unknown config key 'agent.kapa'"):
        TERL(space, space, n_tasks=2, kapa=0.1)
    with pytest.raises(ConfigError, match="model 'DQN' is not allowed"):
        TERL(space, space, n_tasks=2, model="DQN")
    with pytest.raises(ConfigError, match="preset = 'fast' is not allowed"):
        TERL(space, space, n_tasks=2, preset="fast")
    agent = TERL(space, space, n_tasks=2, preset="paper")
    assert agent.preset == "paper" and agent.agent_config.noise == "eq7"
    assert TERL(space, space, n_tasks=2, epsilon=20.0).preset == "custom"


def test_unbounded_observations_with_a_range_inputs_or_a_feature_map():
    obs_space, act_space = spaces.Box(-np.inf, np.inf, (4,)), spaces.Box(-1, 1, (2,))
    by_range = TERL(
        obs_space,
        act_space,
        n_tasks=1,
        feature_range=([-1] * 4, [1] * 4),
        features={"grid_size": 5},
    )
    assert by_range.grid.n_features == 5**4
    by_inputs = TERL(
        obs_space, act_space, n_tasks=1, inputs=lambda o: o[:2], feature_range=([-1, -1], [1, 1])
    )
    assert by_inputs.grid.n_features == 21**2

    def one_hot(obs):
        f = np.zeros(8)
        f[int(abs(obs[0]) * 7) % 8] = 1.0
        return f

    mapped = TERL(obs_space, act_space, n_tasks=1, feature_map=one_hot, n_features=8)
    obs = np.array([0.5, 0, 0, 0])
    action = mapped.start(obs, task=0)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)
    assert mapped.buf.nnz[0] == 1 and mapped.buf.index[0, 0] == 3
    assert mapped.step(obs, 1.0, True, False) is None


def test_callbacks_see_every_trial_and_can_stop():
    config = make_config("similar", overrides=SHORT)
    env = planar(config)
    agent = TERL(env.observation_space, env.action_space, n_tasks=2, seed=1)
    seen, ended = [], []

    class Stop(Callback):
        def on_trial_end(self, record):
            seen.append(record["trial"])
            return len(seen) < 5

        def on_task_end(self, task, records):
            ended.append((task, len(records)))

    table = train(agent, env, tasks=["C", "D"], trials=[3, 10], callback=Stop(), progress=False)
    assert len(table) == 5 and seen == [0, 1, 2, 0, 1] and ended == [("C", 3)]
    counted = []
    train(
        agent,
        env,
        tasks=["C"],
        trials=2,
        callback=lambda r: counted.append(r["steps"]),
        progress=False,
    )
    assert len(counted) == 2
    with pytest.raises(ValueError, match="one whole number >= 1 per task"):
        train(agent, env, tasks=["C", "D"], trials=[3], progress=False)


def test_the_package_exports_the_api():
    assert terl.TERL is TERL and terl.train is train


@pytest.mark.slow
def test_the_reacher_example_runs_through_the_public_api(tmp_path):
    """examples/reacher_multitask.py on Gymnasium's Reacher-v5, a few trials per model (in its
    own process: Gymnasium's MuJoCo rendering module must not share one with our EGL one)."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "examples" / "reacher_multitask.py"
    result = subprocess.run(
        [
            sys.executable,
            str(script),
            "--trials",
            "3",
            "--seeds",
            "1",
            "--test-trials",
            "1",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    for model in ("SIM", "EXP", "TERL"):
        assert f"{model}: task B first 50 trials" in result.stdout
    assert (tmp_path / "reacher_curves.png").stat().st_size > 10_000


def test_from_run_loads_a_lanes_final_agent(tiny_config, tmp_path):
    from terl import load_results, run_experiment

    run_experiment(tiny_config, tmp_path, workers=1, progress=False)
    agent = TERL.from_run(tmp_path, "TERL", 1)
    table = load_results(tmp_path).to_pylist()
    last = [
        r
        for r in table
        if r["model"] == "TERL" and r["seed"] == 1 and r["phase"] == "learn" and r["task"] == "D"
    ][-1]
    np.testing.assert_array_equal(agent.priors(1)[0], last["actor_prior"])
    env = gym.make("terl/PlanarArmReach-v0", config=tiny_config)
    agent.learning = False
    out = train(agent, env, tasks=["C", "D"], trials=1, progress=False)
    assert len(out) == 2 and set(out.column("phase").to_pylist()) == {"test"}


def test_a_non_finite_value_stops_the_agent_with_its_name():
    from terl.kernel.equations import NumericalError

    env = gym.make("terl/PlanarArmReach-v0")
    agent = TERL(env.observation_space, env.action_space, n_tasks=4, seed=0, eta_critic=1e308)
    with pytest.raises(NumericalError, match=r"became NaN or inf at step \d+ of a trial of task 2"):
        train(agent, env, tasks=["C"], trials=5, progress=False, task_index={"C": 2})

"""Agent behaviour: freezing (Sec. 2.3.7), EXP's separate copies, learning."""

import numpy as np
import pytest

from terl import make_config
from terl.experiments.lane import Lane
from terl.kernel.equations import expert_weights


def short(models, preset="reproduce", **extra):
    overrides = ["arm.timeout=300", *[f"{k}={v}" for k, v in extra.items()]]
    return make_config("similar", preset=preset, seeds=[0], models=models, overrides=overrides)


def snapshot(agent, e):
    W_A, W_C = expert_weights(agent)  # (E, J, D), (E, D)
    return W_A[e].copy(), agent.b_A[e].copy(), W_C[e].copy(), agent.b_C[e].copy()


def test_frozen_expert_weights_do_not_change():  # docs/spec.md §3.4
    lane = Lane(short(["TERL"]), "TERL", 0)
    lane.agent.W_AG[0, 3] = lane.agent.W_CG[0, 3] = 1.0  # prior of expert 3 for task 0 ~ 1
    lane.agent.learning_trials[0] = 1
    before = snapshot(lane.agent, 3)
    others = lane.agent.W_A.copy()
    lane.trials(np.full(10, 1), learning=True)  # learn task 1
    for old, new in zip(before, snapshot(lane.agent, 3)):
        np.testing.assert_array_equal(old, new)
    assert not np.array_equal(others, lane.agent.W_A)  # the other experts did learn


def test_literal_freezing_stops_the_current_tasks_main_expert():  # Sec. 2.3.7 as printed
    lane = Lane(short(["TERL"], preset="paper"), "TERL", 0)
    lane.agent.W_AG[0, 5] = lane.agent.W_CG[0, 5] = 1.0  # current task's prior of expert 5 ~ 1
    before = snapshot(lane.agent, 5)
    lane.trials(np.full(5, 0), learning=True)
    for old, new in zip(before, snapshot(lane.agent, 5)):
        np.testing.assert_array_equal(old, new)


def test_exp_task_copies_do_not_interfere():  # docs/spec.md §4
    lane = Lane(short(["EXP"]), "EXP", 0)
    copy_d = snapshot(lane.agent, 1)
    lane.trials(np.full(10, 0), learning=True)
    for old, new in zip(copy_d, snapshot(lane.agent, 1)):
        np.testing.assert_array_equal(old, new)
    copy_c = snapshot(lane.agent, 0)
    lane.trials(np.full(10, 1), learning=True)
    for old, new in zip(copy_c, snapshot(lane.agent, 0)):
        np.testing.assert_array_equal(old, new)
    assert not np.array_equal(copy_d[0], expert_weights(lane.agent)[0][1])


def test_frozen_trials_change_nothing():  # forgetting test: all learning rates 0
    lane = Lane(short(["TERL"]), "TERL", 0)
    lane.trials(np.full(5, 0), learning=True)
    state = [a.copy() for a in lane.agent]
    lane.trials(np.full(5, 0), learning=False)
    for old, new in zip(state, lane.agent):
        np.testing.assert_array_equal(old, new)


def forced_expert_reaching_time(lane, task, expert):
    """Mean reaching time of 20 frozen trials with the gating forced onto one expert."""
    saved = lane.agent.W_AG[task].copy(), lane.agent.W_CG[task].copy()
    for W in (lane.agent.W_AG, lane.agent.W_CG):
        W[task] = -1.0  # with kappa = 0.01: prior 1 - 1e-42 for `expert`
        W[task, expert] = 0.0
    generators = (np.random.default_rng(5), np.random.default_rng(6))
    steps = lane.trials(np.full(20, task), learning=False, generators=generators)["steps"]
    lane.agent.W_AG[task], lane.agent.W_CG[task] = saved
    return steps.mean()


def test_the_gating_concentrates_on_an_expert_that_learned_the_task():
    picked, unpicked = [], []
    for seed in (0, 1, 2):
        lane = Lane(make_config("similar", seeds=[seed], models=["TERL"]), "TERL", seed)
        out = lane.trials(np.full(60, 0), learning=True)
        np.testing.assert_allclose(out["actor_prior"].sum(axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(out["critic_prior"].sum(axis=1), 1.0, atol=1e-12)
        g = out["actor_prior"][-1]
        picked.append(forced_expert_reaching_time(lane, 0, int(np.argmax(g))))
        unpicked.append(forced_expert_reaching_time(lane, 0, int(np.argmin(g))))
    # the expert the gating selects acts far better than one it passed over (~230 vs ~525)
    assert np.mean(picked) < 0.6 * np.mean(unpicked), (picked, unpicked)


@pytest.mark.parametrize("model", ["SIM", "TERL"])
def test_reaching_time_falls_with_learning(model):
    cfg = make_config("same", seeds=[0], models=[model])
    first, last = [], []
    for seed in (0, 1, 2):
        out = Lane(cfg, model, seed).trials(np.zeros(150, np.int64), learning=True)
        first.append(out["steps"][:30].mean())
        last.append(out["steps"][-30:].mean())
    assert np.mean(last) < 0.5 * np.mean(first), (first, last)


def test_forgetting_test_replays_the_same_trials_so_exp_is_unchanged_exactly():
    from terl.experiments.lane import run_lane

    cfg = make_config(
        "similar",
        seeds=[0],
        models=["EXP", "SIM"],
        overrides=["experiment.trials_per_task=[40, 40]", "experiment.forgetting_trials=10"],
    )
    for model, identical in (("EXP", True), ("SIM", False)):
        table = run_lane(cfg, model, 0)
        phase = np.asarray(table.column("phase").to_pylist())
        steps = table.column("steps").to_numpy()
        before, after = steps[phase == "before"][:10], steps[phase == "after"]
        assert np.array_equal(before, after) == identical, (model, before, after)


def _settled(gating_row_best, E=6):
    """Gating weights (2 tasks, E experts): task 0 on expert 1; task 1 on ``gating_row_best``."""
    gating = np.zeros((2, E))
    gating[0, 1] = 0.1  # prior ~1 (kappa = 0.01)
    gating[1, gating_row_best] = 0.1
    gating[1, 4] = 0.02  # task 1's second choice
    return gating


@pytest.mark.parametrize("critic", [False, True])
def test_recruit_copy_copies_the_frozen_expert_into_the_least_used_free_one(critic):  # D37
    from terl.kernel.equations import frozen_by_other_tasks, recruit_copy

    E, J, D = 6, 2, 5
    rng = np.random.default_rng(0)
    W = rng.normal(size=(D, E) if critic else (D, E, J))  # feature-major, as stored
    b = rng.normal(size=E if critic else (E, J))
    gating = _settled(1, E)
    gating[0, 3] = 0.07  # task 0 also uses expert 3 a little (prior 0.05)
    trained = np.array([5, 5])  # learning trials of each task
    frozen, tmp, g, usage = np.zeros(E, bool), np.zeros(E), np.zeros(E), np.zeros(E)
    frozen_by_other_tasks(gating, trained, np.zeros(2), 1.0, 0, 1, 0.01, 0.9, tmp, frozen)
    assert list(np.flatnonzero(frozen)) == [1]
    before_W, before_b, before_gating = W.copy(), b.copy(), gating.copy()
    source, copy = recruit_copy(W, b, gating, trained, 1, 0.01, 0.9, frozen, g, usage, tmp)
    # the free expert least used by task 0: not 1 (frozen), not 3 (used a little), lowest index
    assert (source, copy) == (1, 0)
    np.testing.assert_array_equal(W[:, 0], before_W[:, 1])
    np.testing.assert_array_equal(b[0], before_b[1])
    np.testing.assert_array_equal(W[:, 1:], before_W[:, 1:])  # the frozen expert is untouched
    assert gating[1, 0] == before_gating[1, 1] and gating[1, 1] == before_gating[1, 0]
    np.testing.assert_array_equal(gating[0], before_gating[0])  # other tasks' gating untouched


@pytest.mark.parametrize(
    ("phi", "freezes"), [(0.0, True), (0.2, True), (0.21, False), (1.0, False)]
)
def test_only_a_learned_task_freezes_its_experts_for_others(phi, freezes):  # D85
    from terl.kernel.equations import frozen_by_other_tasks

    E = 6
    frozen, tmp = np.zeros(E, bool), np.zeros(E)
    failure_rate = np.array([phi, 0.9])  # task 1's own rate plays no part
    frozen_by_other_tasks(
        _settled(1, E), np.array([5, 5]), failure_rate, 0.2, 0, 1, 0.01, 0.9, tmp, frozen
    )
    assert list(np.flatnonzero(frozen)) == ([1] if freezes else [])


@pytest.mark.parametrize(
    ("trials", "after", "freezes"),
    [(0, 1, False), (1, 1, True), (49, 50, False), (50, 50, True), (500, 0, False)],
)
def test_a_failing_task_freezes_its_experts_after_enough_trials(trials, after, freezes):  # D96
    """Task 0 fails (phi 0.9 > 0.2, not learned by D85): it freezes its settled expert
    for task 1 once it has had ``after`` > 0 learning trials; never with ``after`` = 0,
    and an untrained task (0 trials) never."""
    from terl.kernel.equations import frozen_by_other_tasks

    E = 6
    frozen, tmp = np.zeros(E, bool), np.zeros(E)
    frozen_by_other_tasks(
        _settled(1, E),
        np.array([trials, 5]),
        np.array([0.9, 0.9]),
        0.2,
        after,
        1,
        0.01,
        0.9,
        tmp,
        frozen,
    )
    assert list(np.flatnonzero(frozen)) == ([1] if freezes else [])


def test_recruit_copy_needs_a_frozen_settled_expert():  # D37
    from terl.kernel.equations import recruit_copy

    E = 6
    W, b = np.ones((3, E)), np.ones(E)  # feature-major critic weights
    trained = np.array([5, 5])  # learning trials of each task
    g, usage, tmp = np.zeros(E), np.zeros(E), np.zeros(E)
    not_frozen = np.zeros(E, bool)
    assert recruit_copy(W, b, _settled(1), trained, 1, 0.01, 0.9, not_frozen, g, usage, tmp) == (
        -1,
        -1,
    )
    frozen = np.zeros(E, bool)
    frozen[1] = True
    unsettled = _settled(1)
    unsettled[1, 1] = 0.01  # task 1's prior on expert 1 below the threshold
    assert recruit_copy(W, b, unsettled, trained, 1, 0.01, 0.9, frozen, g, usage, tmp) == (-1, -1)


def test_recruit_copy_only_after_failed_trials_of_a_failing_task():  # D37, D39b
    """B (the same target as A) re-uses A's frozen expert. With a memory of one trial its
    timeouts copy that expert, its successes never do; with D39b's gate (copies only while
    more than half the trials fail; B succeeds in most) it keeps using A's expert itself
    (Fig. 5a); with the default gate (D75) copies still follow failed trials only."""

    def task_b(*overrides):
        config = make_config("same", seeds=[1], models=["TERL"], overrides=list(overrides))
        lane = Lane(config, "TERL", 1)
        lane.trials(np.full(200, 0), learning=True)
        out = lane.trials(np.full(60, 1), learning=True)
        return out["steps"] == config.arm.timeout, out["copied"][:, 0] >= 0, lane

    failed, copied, _ = task_b("agent.failure_memory=1.0")
    assert copied.any() and failed.any() and (~failed).any()
    assert not (copied & ~failed).any()
    failed, copied, lane = task_b("agent.recruit_failure_rate=0.5")
    assert failed.any() and not copied.any()
    assert 0 < lane.agent.failure_rate[1] < lane.config.agent.recruit_failure_rate
    failed, copied, _ = task_b()
    assert not (copied & ~failed).any()

"""The compiled agent and trial loop against an independent oracle (tests/oracle.py).

``oracle.py`` is a plain, dense NumPy transcription of eqs. 1-25, Sec. 2.3.7-2.3.8,
docs/spec.md §1-§4 and docs/decisions.md, written from those texts without reading the
package's code; it imports nothing from ``terl``.  Its parameters come straight
from the config fields (not from the package's kernel parameters), so a switch
that the package maps wrongly (e.g. ``reproduce`` running eq. 16 with h_{t-1})
shows up as a disagreement.

Two comparisons, for every model, both presets and every documented switch (and
non-default values where a default of 1 or 0 would hide a misplaced parameter):

* step by step: the compiled ``agent_start``/``agent_step`` and the oracle agent
  receive the same postures (the compiled arm drives both) and must agree to
  1e-10 on features, priors, expert and executed actions, values, TD errors,
  posteriors, learning responsibilities, freezing masks and every weight, over
  trials that end on the target and by timeout, learning and frozen;
* whole trials: the compiled planar loop (``Lane.trials``) against the oracle's own
  trial loop and its own eq. 24 arm, on the same generator streams: the same
  reaching times and outcomes, priors and final weights.
"""

import math

import numpy as np
import pytest

from terl import make_config
from terl.engine.steps import start as compiled_start
from terl.engine.steps import step as compiled_step
from terl.envs.planar_arm import arm_step, sample_start_posture, target_reached
from terl.experiments.lane import Lane

import oracle as O
from conftest import paper_layout

MODELS = ("SIM", "EXP", "TERL", "TERLs")
#: (preset, overrides): both presets, then each documented switch flipped from `reproduce`
VARIANTS = [
    ("reproduce", ()),
    ("paper", ()),
    ("reproduce", ("agent.noise='eq7'",)),
    ("reproduce", ("agent.epsilon=20.0",)),
    ("reproduce", ("agent.learn_actor_bias=false",)),
    ("reproduce", ("agent.learn_critic_bias=true",)),
    ("reproduce", ("agent.eq16_posterior='h_t-1'",)),
    ("reproduce", ("agent.freeze_scope='current_task'", "agent.recruit_copy=false")),
    ("reproduce", ("agent.bootstrap_timeout=true",)),
    ("reproduce", ("agent.noise_reset=false",)),
    ("reproduce", ("agent.recruit_copy=false",)),
    ("reproduce", ("agent.baseline_rate='one'",)),
    ("reproduce", ("agent.failure_exploration=true",)),
    ("reproduce", ("agent.failure_clock=false",)),  # no event ends here: the same as reproduce
    ("reproduce", ("agent.gating_distance='plant'",)),
    # non-default values of fields whose default (1.0, 0.0) would hide a misplaced one
    ("reproduce", ("features.sigma2=2.0", "arm.B_s=0.3")),
]
#: short trials with a large target so that learning trials end both ways; u decays early
#: (freezing acts within these few trials only under D8's reading, any task with a learning
#: trial: the first task fails most of its short trials, so D85's default would not count it
#: learned; test_only_a_learned_task_freezes_as_in_the_oracle tests D85)
HARNESS = (
    "arm.timeout=60",
    "arm.reach_radius=0.06",
    "agent.exploitation_steps=20",
    "agent.freeze_failure_rate=1.0",
)
#: (task, learning) per trial: a second task (freezing by the first), a frozen trial
SCHEDULE = [(0, True)] * 3 + [(1, True)] * 3 + [(0, False), (1, True)]
WEIGHTS = ("W_A", "b_A", "W_C", "b_C", "W_AG", "W_CG")
TOL = 1e-10


def variant_id(variant):
    preset, overrides = variant
    return ",".join(o.removeprefix("agent.") for o in overrides) if overrides else preset


def matrix(variants):
    """(model, variant) for every model and variant: the fast tier runs TERL on every
    variant and every model on the two presets; the other pairs are marked slow (the full
    suite runs them all)."""
    return [
        pytest.param(
            model,
            variant,
            id=f"{model}-{variant_id(variant)}",
            marks=() if model == "TERL" or not variant[1] else pytest.mark.slow,
        )
        for model in MODELS
        for variant in variants
    ]


def oracle_inputs(config):
    """The oracle's arm, grid and agent dicts, read from the config fields."""
    a = config.arm
    arm = {
        k: getattr(a, k)
        for k in ("L_s", "L_e", "S_e", "M_e", "I_s", "I_e", "B_s", "B_e", "K_p", "K_d", "dt")
    }
    arm.update(
        shoulder_min=math.radians(a.shoulder_range_deg[0]),
        shoulder_max=math.radians(a.shoulder_range_deg[1]),
        elbow_min=math.radians(a.elbow_range_deg[0]),
        elbow_max=math.radians(a.elbow_range_deg[1]),
    )
    f = config.features
    grid = dict(
        low=np.array([arm["shoulder_min"], arm["elbow_min"]]),
        high=np.array([arm["shoulder_max"], arm["elbow_max"]]),
        n_per_dim=f.grid_size,
        sigma2=f.sigma2,
        tolerance=f.tolerance,
    )
    return arm, grid, dict(vars(config.agent))


#: D37's harness: task 1 starts settled (prior ~0.98) on expert 2, which task 0
#: freezes, so that a failed trial of task 1 makes a copy (with recruit_copy on)
#: (D39b: a failure rate with memory 0.4 passes 0.5 at the second failure, 0.7 at
#: the third)
#: (the last one adds D62, whose M shrinks with the same failure rate)
SETTLED_VARIANTS = [
    ("reproduce", ("agent.failure_memory=1.0",)),
    ("reproduce", ("agent.failure_memory=0.4", "agent.recruit_failure_rate=0.5")),
    ("reproduce", ("agent.failure_memory=0.4", "agent.recruit_failure_rate=0.7")),
    ("reproduce", ("agent.recruit_copy=false",)),
    ("reproduce", ("agent.recruit_copy=false", "agent.failure_exploration=true")),
]


def setup(model, variant, seed=0, settled=False):
    """A compiled lane and an oracle agent with identical parameters and noise streams.

    The gating weights start away from 0 (expert 2 dominant for task 0 and ahead for
    task 1) so that freezing, which needs a prior above 0.9, acts within a few trials
    and changes which experts learn task 1; ``settled``: see SETTLED_VARIANTS.
    """
    preset, overrides = variant
    config = make_config(
        "similar", preset=preset, seeds=[seed], models=[model], overrides=[*HARNESS, *overrides]
    )
    lane = Lane(config, model, seed)
    rng = np.random.default_rng(100 + seed)
    for W in (lane.agent.W_AG, lane.agent.W_CG):
        W[:] = rng.normal(0.0, 0.01, W.shape)
        W[:, min(2, W.shape[1] - 1)] += (0.05, 0.06 if settled else 0.03)
    arm, grid, agent = oracle_inputs(config)
    params = {k: paper_layout(lane.agent, k).copy() for k in (*WEIGHTS, "tie_rank")}
    oracle = O.OracleAgent(
        model, agent, len(config.tasks), grid, params, np.random.default_rng(seed)
    )
    return config, lane, oracle, arm


def dense_features(buf, row, n_features):
    f = np.zeros(n_features)
    nnz = buf.nnz[row]
    f[buf.index[row, :nnz]] = buf.value[row, :nnz]
    return f


def close(ours, theirs, what, t):
    """``assert_allclose(ours, theirs, rtol=0, atol=TOL)``; checked first without it (~9000
    comparisons per test, and its bookkeeping was most of the tests' time): anything that
    is not plainly within TOL, same shape (nan, inf, a shape mismatch), goes to it."""
    a, b = np.asarray(ours, dtype=float), np.asarray(theirs, dtype=float)
    if a.shape == b.shape and bool(np.all(np.abs(a - b) <= TOL)):
        return
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=TOL, err_msg=f"{what} at step {t}")


def same(ours, theirs, what):
    """``assert_array_equal``, checked first without it (as :func:`close`)."""
    if np.shape(ours) == np.shape(theirs) and np.array_equal(ours, theirs):
        return
    np.testing.assert_array_equal(ours, theirs, err_msg=what)


def compare_step(lane, oracle, t, row, ended, learning, gated):
    """Every quantity of step t: compiled (row ``row`` of the buffers) vs the oracle's record."""
    buf, rec = lane.buf, oracle.record
    if not ended:  # on a target step neither side runs a forward pass
        close(dense_features(buf, row, lane.grid.n_features), rec["f"], "features (eq. 1)", t)
        close(buf.g_A[row], rec["g_A"], "actor priors (eq. 3)", t)
        close(buf.g_C[row], rec["g_C"], "critic priors (eq. 9)", t)
        close(buf.a_E[row], rec["a_E"], "expert actions (eq. 5)", t)
        close(buf.a_A, rec["a_A"], "actor action (eq. 6)", t)
        close(buf.v_E[row], rec["v_E"], "expert values (eq. 10)", t)
        close(buf.v_global[row], rec["v"], "value (eq. 11)", t)
    close(buf.delta[0], rec["delta"], "TD error (eq. 12)", t)
    close(buf.td_E, rec["td_E"], "expert TD errors (eq. 13)", t)
    if rec["a"] is not None:
        close(buf.a[row], rec["a"], "executed action (eqs. 7, 23)", t)
    if t > 0 and learning:
        if gated:
            close(buf.h_A[row], rec["h_A"], "actor posterior (eq. 15)", t)
            close(buf.h_C, rec["h_C"], "critic posterior (eq. 20)", t)
            same(buf.frozen_A, oracle.frozen_A, f"frozen, {t}")
            same(buf.frozen_C, oracle.frozen_C, f"frozen, {t}")
        close(buf.g_LA, rec["g_LA"], "actor learning responsibility (eq. 17)", t)
        close(buf.g_LC, rec["g_LC"], "critic learning responsibility (eq. 17)", t)
    for name in WEIGHTS:
        close(paper_layout(lane.agent, name), getattr(oracle, name), name, t)


def lockstep_trial(config, lane, oracle, task, learning, rng_env, rng_agent, obstacle_at=None):
    """One trial of the compiled agent and the oracle on the same (compiled) arm; with
    ``obstacle_at`` the trial ends at that step by an event without reward (r = -0.5, as
    the iCub's obstacle), unless the target was reached first.

    Returns the outcome, whether any expert was frozen (Sec. 2.3.7) in the trial and
    whether a copy was made at its end (D37).
    """
    arm, buf = lane.plant.arm, lane.buf
    tx, ty = config.targets[config.tasks[task]]
    radius, timeout = config.arm.reach_radius, config.arm.timeout
    gated = lane.model in ("TERL", "TERLs")
    theta = sample_start_posture(arm, rng_env, tx, ty, radius)
    state = (*theta, 0.0, 0.0)
    buf.theta[:] = theta
    args = (lane.agent, lane.hp, lane.grid, task, learning, buf, rng_agent)
    u = compiled_start(*args)
    oracle.start(np.array(theta), task, learning)
    compare_step(lane, oracle, 0, 0, False, learning, gated)
    np.testing.assert_array_equal(lane.agent.learning_trials, oracle.learning_trials)
    froze = buf.frozen_A.any()
    cur = 0
    for t in range(1, timeout + 1):
        prev, cur = cur, 1 - cur
        state = arm_step(arm, *state, buf.a[prev, 0], buf.a[prev, 1])
        reached = target_reached(arm, state[0], state[1], tx, ty, radius)
        hit = t == obstacle_at and not reached
        r = 1.0 if reached else -0.5 if hit else 0.0
        buf.theta[:] = state[:2]
        _, u = compiled_step(*args, t, cur, r, reached or hit, t == timeout, u, np.zeros((0, 0)))
        oracle.step(np.array(state[:2]), r, reached or hit, t == timeout)
        compare_step(lane, oracle, t, cur, reached or hit, learning, gated)
        close(u, oracle.u, "exploitation level u (Sec. 2.3.8)", t)
        froze = froze or buf.frozen_A.any()
        if reached or hit:
            return "target" if reached else "obstacle", froze, same_copies(lane, oracle)
    return "timeout", froze, same_copies(lane, oracle)


def same_copies(lane, oracle) -> bool:
    """The trial's failure rates (D39b) and copies (D37) agree; True if a copy
    was made."""
    buf = lane.buf
    close(lane.agent.failure_rate, oracle.failure_rate, "failure rates (D39b)", "end")
    close(lane.agent.failure_steps, oracle.failure_run, "failure runs (D71)", "end")
    ours = [(int(buf.copied[i]), int(buf.copied[i + 1])) for i in (0, 2) if buf.copied[i] >= 0]
    assert sorted(ours) == sorted(oracle.copied), (ours, oracle.copied)
    return bool(ours)


def lockstep_schedule(config, lane, oracle):
    rng_env, rng_agent = np.random.default_rng(1), np.random.default_rng(0)
    return zip(
        *[
            lockstep_trial(config, lane, oracle, task, learning, rng_env, rng_agent)
            for task, learning in SCHEDULE
        ]
    )


@pytest.mark.parametrize(("model", "variant"), matrix(SETTLED_VARIANTS))
def test_recruited_copies_match_the_oracle(model, variant):  # D37
    config, lane, oracle, _ = setup(model, variant, settled=True)
    outcomes, _froze, copied = lockstep_schedule(config, lane, oracle)
    assert any(copied) == (config.agent.recruit_copy and model in ("TERL", "TERLs")), outcomes


@pytest.mark.parametrize(("learned_rate", "freezes"), [(1.0, True), (0.3, False)])
def test_only_a_learned_task_freezes_as_in_the_oracle(learned_rate, freezes):  # D85
    """On D37's harness task 0 fails most of its trials (phi > 0.3): at
    freeze_failure_rate 0.3 it freezes nothing for task 1, so no copy is made either."""
    overrides = ("agent.failure_memory=0.4", f"agent.freeze_failure_rate={learned_rate}")
    config, lane, oracle, _ = setup("TERL", ("reproduce", overrides), settled=True)
    outcomes, froze, copied = lockstep_schedule(config, lane, oracle)
    assert any(froze) == freezes and any(copied) == freezes, outcomes


@pytest.mark.parametrize(("after_trials", "freezes"), [(0, False), (3, True), (4, False)])
def test_a_task_freezes_after_enough_trials_as_in_the_oracle(after_trials, freezes):  # D96
    """Task 0 fails most of its trials (as above, not learned at freeze_failure_rate 0.3)
    and has 3 learning trials when task 1 starts: freeze_after_trials 3 freezes its experts
    for task 1 (and so lets task 1 copy one), 4 does not yet, 0 never."""
    overrides = (
        "agent.failure_memory=0.4",
        "agent.freeze_failure_rate=0.3",
        f"agent.freeze_after_trials={after_trials}",
    )
    config, lane, oracle, _ = setup("TERL", ("reproduce", overrides), settled=True)
    outcomes, froze, copied = lockstep_schedule(config, lane, oracle)
    assert any(froze) == freezes and any(copied) == freezes, outcomes


@pytest.mark.slow
def test_the_failure_rate_delays_the_copy():  # D39b
    first_copy = []
    for variant in SETTLED_VARIANTS[:3]:
        config, lane, oracle, _ = setup("TERL", variant, settled=True)
        _, _, copied = lockstep_schedule(config, lane, oracle)
        first_copy.append(copied.index(True))
    assert first_copy[0] < first_copy[1] < first_copy[2], first_copy


@pytest.mark.parametrize("model", MODELS)
def test_the_failure_clock_matches_the_oracle(model):  # D71
    config, lane, oracle, _ = setup(model, ("reproduce", ()))
    rng_env, rng_agent = np.random.default_rng(1), np.random.default_rng(0)
    M = config.agent.exploitation_steps  # 20 in the harness
    schedule = [(0, True, 8)] * 3 + [
        (1, True, None),
        (0, False, None),
        (0, True, 8),
        (0, True, None),
    ]
    run, runs = 0.0, []
    for task, learning, obstacle_at in schedule:
        outcome, _, _ = lockstep_trial(
            config, lane, oracle, task, learning, rng_env, rng_agent, obstacle_at
        )
        if task == 0 and learning:  # D71, written out: 8 steps more, at most M, or 0
            run = min(run + 8, M) if outcome == "obstacle" else 0.0
        runs.append((outcome, float(lane.agent.failure_steps[0])))
        assert runs[-1][1] == run, runs
    # task 0's run rose to M and stayed there over task 1 and a frozen trial; a trial that
    # ended on the target or by timeout ended it
    assert [r for _, r in runs[:5]] == [8.0, 16.0, M, M, M], runs
    assert runs[-1][1] == 0.0 and runs[-1][0] in ("target", "timeout"), runs


@pytest.mark.parametrize(("model", "variant"), matrix(VARIANTS))
def test_agent_step_matches_the_oracle(model, variant):
    config, lane, oracle, _ = setup(model, variant)
    outcomes, froze, _copied = lockstep_schedule(config, lane, oracle)
    learned = [o for o, (_, learning) in zip(outcomes, SCHEDULE) if learning]
    # the comparison covered both ends of a learning trial (eq. 12's t = T and the timeout)
    assert "target" in learned and "timeout" in learned, outcomes
    assert any(froze) == (model in ("TERL", "TERLs"))  # and freezing, where it exists


@pytest.mark.parametrize(
    "variant", [VARIANTS[0], VARIANTS[1], VARIANTS[8], VARIANTS[-1]], ids=variant_id
)
@pytest.mark.parametrize("model", MODELS)
def test_trial_loop_matches_the_oracle_with_its_own_arm(model, variant):
    config, lane, oracle, arm = setup(model, variant)
    targets = [config.targets[name] for name in config.tasks]
    ours_env, theirs_env = np.random.default_rng(1), np.random.default_rng(1)
    ours_agent = np.random.default_rng(0)
    outcomes = []
    for task, learning in SCHEDULE:
        out = lane.trials(np.array([task]), learning, generators=(ours_env, ours_agent))
        steps, reward, outcome = O.run_trial(
            oracle,
            arm,
            targets[task],
            config.arm.reach_radius,
            config.arm.timeout,
            task,
            learning,
            theirs_env,
        )
        assert (out["steps"][0], out["reward"][0]) == (steps, reward), (task, learning)
        assert ("target", "timeout")[out["outcome"][0]] == outcome
        g_A, g_C = oracle.priors(task)
        np.testing.assert_allclose(out["actor_prior"][0], g_A, rtol=0, atol=TOL)
        np.testing.assert_allclose(out["critic_prior"][0], g_C, rtol=0, atol=TOL)
        outcomes.append(outcome)
    for name in WEIGHTS:
        np.testing.assert_allclose(
            paper_layout(lane.agent, name), getattr(oracle, name), rtol=0, atol=TOL, err_msg=name
        )
    assert {"target", "timeout"} <= set(outcomes), outcomes

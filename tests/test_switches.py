"""Every agent.* field is used: changing it changes a short run's results."""

import dataclasses

import numpy as np
import pytest
from test_oracle import SCHEDULE, WEIGHTS, setup

from terl import make_config
from terl.config import AgentConfig
from terl.engine.records import OUTCOMES
from terl.experiments.lane import Lane

#: field -> (changed value, model that uses it); the base is `reproduce` + test_oracle.HARNESS
CHANGES = {
    "n_experts": (6, "TERL"),
    "kappa": (0.02, "TERL"),
    "sigma2_actor_gating": (0.2, "TERL"),
    "sigma2_critic_gating": (0.2, "TERL"),
    "gamma": (0.9, "SIM"),
    "eta_actor_gating": (1.0, "TERL"),
    "eta_critic_gating": (0.3, "TERL"),
    "eta_actor": (0.6, "SIM"),
    "eta_critic": (0.05, "SIM"),
    "epsilon": (20.0, "SIM"),
    "tau": (0.05, "SIM"),
    "exploitation_steps": (10, "SIM"),
    "v": (0.8, "SIM"),
    "beta": (0.1, "SIM"),
    "zeta": (3.0, "TERL"),
    "learning_ranks": (2, "TERL"),
    "freeze_threshold": (1.0, "TERL"),
    "noise": ("eq7", "SIM"),
    "learn_actor_bias": (False, "SIM"),
    "learn_critic_bias": (True, "SIM"),
    "eq16_posterior": ("h_t-1", "TERL"),
    "freeze_scope": ("current_task", "TERL"),
    "bootstrap_timeout": (True, "SIM"),
    "noise_reset": (False, "SIM"),
    "actor_weight_init": (0.1, "EXP"),
    "actor_bias_init": (0.3, "EXP"),
    "scattered_bias_init": (0.5, "TERLs"),
    "recruit_copy": (False, "TERL"),
    "baseline_rate": ("one", "EXP"),
    "failure_memory": (0.4, "TERL"),
    "recruit_failure_rate": (0.0, "TERL"),
    "freeze_failure_rate": (0.0, "TERL"),
    "freeze_after_trials": (1, "TERL"),  # the default, 50, acts after the harness's trials
    "failure_exploration": (True, "SIM"),
    "failure_clock": (False, "EXP"),
    "gating_distance": ("plant", "TERL"),
}
#: overrides that a change needs (a config that is refused otherwise)
NEEDS = {"freeze_scope": ["agent.recruit_copy=false"]}
#: changes tested on test_oracle's settled harness, where they act
SETTLED = {
    "recruit_copy",
    "failure_memory",
    "recruit_failure_rate",
    "freeze_failure_rate",
    "freeze_after_trials",
}
#: changes that act only where trials end by an event without reward: tested on the iCub
ICUB = {"failure_clock"}
#: overrides of both runs (the base and the changed one) where the default would hide a change
BOTH = {
    "recruit_copy": ["agent.failure_memory=1.0"],  # a copy at the first failure
    "freeze_failure_rate": ["agent.failure_memory=0.4"],  # task 0 fails: no freeze at 0 (D85)
    # task 0 fails, so under D85 it freezes nothing; after its first trial it does (D96)
    "freeze_after_trials": ["agent.failure_memory=0.4", "agent.freeze_failure_rate=0.2"],
}


def short_run(model, overrides=(), settled=False):
    """Per-trial reaching times and final weights of the SCHEDULE's trials."""
    _, lane, _, _ = setup(model, ("reproduce", tuple(overrides)), settled=settled)
    steps = [lane.trials(np.array([task]), learning)["steps"] for task, learning in SCHEDULE]
    return np.concatenate(steps), [getattr(lane.agent, name) for name in WEIGHTS]


def icub_run(model, overrides=()):
    """Per-trial reaching times and final weights of 10 short iCub trials of task B, some of
    which end on the obstacle."""
    config = make_config(
        "icub", seeds=[0], models=[model], overrides=["icub.timeout=200", *overrides]
    )
    lane = Lane(config, model, 0)
    out = lane.trials(np.zeros(10, dtype=np.int64), True)
    assert (out["outcome"] == OUTCOMES.index("obstacle")).any()
    return out["steps"], [getattr(lane.agent, name) for name in WEIGHTS]


def test_every_agent_field_is_listed():
    assert set(CHANGES) == {f.name for f in dataclasses.fields(AgentConfig)}


@pytest.mark.parametrize("field", sorted(CHANGES))
def test_changing_an_agent_field_changes_the_results(field):
    value, model = CHANGES[field]
    assert value != getattr(AgentConfig(), field)
    text = repr(value).replace("'", '"') if isinstance(value, str) else str(value).lower()
    settled, both = field in SETTLED, BOTH.get(field, [])
    changed = [*both, f"agent.{field}={text}", *NEEDS.get(field, [])]
    if field in ICUB:
        (base_steps, base_weights), (steps, weights) = icub_run(model), icub_run(model, changed)
    else:
        base_steps, base_weights = short_run(model, both, settled=settled)
        steps, weights = short_run(model, changed, settled)
    same_weights = all(
        a.shape == b.shape and np.array_equal(a, b) for a, b in zip(base_weights, weights)
    )
    assert not (np.array_equal(base_steps, steps) and same_weights), field

"""TERL, TERLs and the baselines SIM and EXP (Secs. 3.1, 3.3; docs/spec.md §3-§4).

All four share the functions of :mod:`terl.kernel.equations`; they differ in the
number of experts, in how the experts are chosen per task, and in the
initialisation:

======  =======  ================================  ====================================
model   experts  gating                            actor initialisation
======  =======  ================================  ====================================
TERL    E        learned (eqs. 2-3, 8-9, 14-21)    W ~ U[-0.2, 0.2], b ~ U[-0.1, 0.1]
TERLs   E        learned                           W = 0, b ~ U[-1, 1] (scattered EPs)
SIM     1        none: one expert for every task   as TERL
EXP     K        none: expert k for task k only    as TERL, each task's copy drawn anew
======  =======  ================================  ====================================

EXP's per-task expert is exactly the paper's features replicated per task with
a separate bias per task: only the current task's copy is active, so the copies
never interact.  Critic weights and gating weights start at 0 (Sec. 3.2).
"""

from __future__ import annotations

import numpy as np

from ..config import MODELS, AgentConfig
from .equations import AgentParams, AgentState


def agent_params(
    model: str, cfg: AgentConfig, action_span, external_features: bool = False
) -> AgentParams:
    """The kernel parameters of ``model`` under the agent config ``cfg`` for a plant whose
    action entry j spans ``action_span[j]`` of its own units (the [0, 1] action's range:
    radians of desired joint angle on the arms); with ``external_features`` the caller
    supplies eq. 1's features (a user feature map)."""
    gated = model in ("TERL", "TERLs")
    return AgentParams(
        kappa=cfg.kappa,
        sigma2_actor_gating=cfg.sigma2_actor_gating,
        sigma2_critic_gating=cfg.sigma2_critic_gating,
        gamma=cfg.gamma,
        eta_actor_gating=cfg.eta_actor_gating,
        eta_critic_gating=cfg.eta_critic_gating,
        eta_actor=cfg.eta_actor,
        eta_critic=cfg.eta_critic,
        epsilon=cfg.epsilon,
        tau=cfg.tau,
        exploitation_steps=cfg.exploitation_steps,
        v=cfg.v,
        beta=cfg.beta,
        zeta=cfg.zeta,
        learning_ranks=cfg.learning_ranks,
        freeze_threshold=cfg.freeze_threshold,
        centred_noise=cfg.noise == "centred",
        learn_actor_bias=cfg.learn_actor_bias,
        learn_critic_bias=cfg.learn_critic_bias,
        eq16_current_posterior=cfg.eq16_posterior == "h_t",
        freezing=gated,
        freeze_scope_other_tasks=cfg.freeze_scope == "other_tasks",
        gating_learned=gated,
        bootstrap_timeout=cfg.bootstrap_timeout,
        noise_reset=cfg.noise_reset,
        recruit_copy=cfg.recruit_copy,
        failure_memory=cfg.failure_memory,
        failure_exploration=cfg.failure_exploration,
        failure_clock=cfg.failure_clock,
        recruit_failure_rate=cfg.recruit_failure_rate,
        freeze_failure_rate=cfg.freeze_failure_rate,
        freeze_after_trials=cfg.freeze_after_trials,
        baseline_rate=1.0 if cfg.baseline_rate == "one" else main_expert_share(cfg),
        external_features=external_features,
        gating_scale=gating_scale(cfg, action_span),
    )


def gating_scale(cfg: AgentConfig, action_span) -> np.ndarray:
    """Eq. 14's weight of each action entry's squared difference: 1 (``gating_distance =
    'unit'``, the actor's [0, 1] units) or the entry's squared span (``'plant'``: the
    plant's units, D75)."""
    span = np.asarray(action_span, float)
    return np.ones(len(span)) if cfg.gating_distance == "unit" else span * span


def main_expert_share(cfg: AgentConfig) -> float:
    """Eq. 17's g^L of rank 0: zeta^0 / sum_{r < learning_ranks} zeta^-r (0.834 by default)."""
    return 1.0 / sum(cfg.zeta**-r for r in range(cfg.learning_ranks))


def n_experts(model: str, cfg: AgentConfig, n_tasks: int) -> int:
    return {"TERL": cfg.n_experts, "TERLs": cfg.n_experts, "SIM": 1, "EXP": n_tasks}[model]


def initial_state(
    model: str,
    cfg: AgentConfig,
    n_tasks: int,
    n_joints: int,
    n_features: int,
    rng: np.random.Generator,
) -> AgentState:
    """Fresh parameters of ``model`` drawn from ``rng`` (Sec. 3.2, 3.3; docs/spec.md §3)."""
    if model not in MODELS:
        raise ValueError(f"model {model!r} is not allowed: choose one of {', '.join(MODELS)}")
    E = n_experts(model, cfg, n_tasks)
    if model == "TERLs":
        W_A = np.zeros((E, n_joints, n_features))
        b_A = rng.uniform(-cfg.scattered_bias_init, cfg.scattered_bias_init, (E, n_joints))
    else:
        W_A = rng.uniform(-cfg.actor_weight_init, cfg.actor_weight_init, (E, n_joints, n_features))
        b_A = rng.uniform(-cfg.actor_bias_init, cfg.actor_bias_init, (E, n_joints))
    W_A = np.ascontiguousarray(W_A.transpose(2, 0, 1))  # stored feature-major (AgentState)
    # docs/spec.md §3: ties of eq. 17 are broken by a fixed random permutation per task.
    tie_rank = np.stack([rng.permutation(E) for _ in range(n_tasks)]).astype(np.int64)
    expert_of_task = (np.arange(n_tasks) if model == "EXP" else np.zeros(n_tasks)).astype(np.int64)
    return AgentState(
        W_A=W_A,
        b_A=b_A,
        W_C=np.zeros((n_features, E)),
        b_C=np.zeros(E),
        W_AG=np.zeros((n_tasks, E)),
        W_CG=np.zeros((n_tasks, E)),
        tie_rank=tie_rank,
        expert_of_task=expert_of_task,
        learning_trials=np.zeros(n_tasks, dtype=np.int64),
        failure_rate=np.zeros(n_tasks),
        failure_steps=np.zeros(n_tasks),
    )


#: the axis order that turns a field saved expert-major (before D60) feature-major
_LEGACY_ORDER = {"W_A": (2, 0, 1), "W_C": (1, 0)}


def renamed_saved(saved: dict) -> dict:
    """Saved :class:`AgentState` fields under this version's names and with the fields older
    files lack.  Agent files written before D96 hold ``trained`` (whether each task had
    learning trials) instead of ``learning_trials``: a trained task counts as one learning
    trial, which matters only where such a file is resumed with ``freeze_after_trials`` > 1.
    Files written before D71 have no ``failure_steps``: no run of failure-ended trials yet."""
    out = dict(saved)
    if "trained" in out and "learning_trials" not in out:
        out["learning_trials"] = np.asarray(out.pop("trained")).astype(np.int64)
    if "failure_steps" not in out and "failure_rate" in out:
        out["failure_steps"] = np.zeros_like(np.asarray(out["failure_rate"], dtype=float))
    return out


def adopt_saved(name: str, value: np.ndarray, shape: tuple) -> np.ndarray:
    """A saved :class:`AgentState` field in the current layout.  Agent files written before
    the expert weights became feature-major (D60) hold ``W_A`` as (E, J, D) and
    ``W_C`` as (E, D): those are transposed; any other shape is returned as it is (the
    caller's shape check names the mismatch)."""
    order = _LEGACY_ORDER.get(name)
    if (
        value.shape != tuple(shape)
        and order is not None
        and value.transpose(order).shape == tuple(shape)
    ):
        return np.ascontiguousarray(value.transpose(order))
    return value

"""The compiled trial loop of the planar arm (eqs. 24-25) with one agent (eqs. 1-23).

:func:`run_trials` runs a block of trials of one lane (one agent, one seed)
without returning to Python between steps.  It only couples the plant
(:mod:`terl.envs.planar_arm`) with the agent's per-step functions
(:func:`terl.agents.terl.agent_start`, :func:`terl.agents.terl.agent_step`);
it holds no physics or learning rule of its own.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import jit
from ..agents.terl import STATUS_OK, agent_start, agent_step, current_priors
from ..envs.planar_arm import arm_step, reach_reward, sample_start_posture, target_reached

OUTCOME_TARGET = 0
OUTCOME_TIMEOUT = 1
OUTCOMES = ("target", "timeout", "obstacle", "other")  #: outcome codes 0-3 (iCub: 2, 3)


class TrialRecords(NamedTuple):
    """Per-trial outputs of a block (row i = trial i), written at each trial's end."""

    steps: np.ndarray  #: (n,) int, reaching time
    reward: np.ndarray  #: (n,) sum of rewards
    outcome: np.ndarray  #: (n,) int, index into OUTCOMES
    actor_prior: np.ndarray  #: (n, E) g^AG of the trial's task (eq. 3)
    critic_prior: np.ndarray  #: (n, E) g^CG (eq. 9)
    actor_frozen: np.ndarray  #: (n, E) bool, actor experts frozen in the trial (Sec. 2.3.7)
    critic_frozen: np.ndarray  #: (n, E) bool
    actor_learning: np.ndarray  #: (n, E) actor g^L of the trial's last learning step (eq. 17)
    critic_learning: np.ndarray  #: (n, E) critic g^L
    copied: np.ndarray  #: (n, 4) int, the trial's copies (D37): actor from, to, critic ...


def trial_records(n: int, n_experts: int) -> TrialRecords:
    E = n_experts
    return TrialRecords(np.zeros(n, np.int64), np.zeros(n), np.zeros(n, np.int64),
                        np.zeros((n, E)), np.zeros((n, E)), np.zeros((n, E), np.bool_),
                        np.zeros((n, E), np.bool_), np.zeros((n, E)), np.zeros((n, E)),
                        np.full((n, 4), -1, np.int64))


@jit
def record_trial(agent, hp, task, buf, out, i, steps, reward, outcome):
    """Row i of ``out`` at the end of a trial of ``task``."""
    out.steps[i] = steps
    out.reward[i] = reward
    out.outcome[i] = outcome
    current_priors(agent, hp, task, out.actor_prior[i], out.critic_prior[i])
    out.actor_frozen[i] = buf.frozen_A
    out.critic_frozen[i] = buf.frozen_C
    out.actor_learning[i] = buf.g_LA
    out.critic_learning[i] = buf.g_LC
    out.copied[i] = buf.copied


def trace_width(n_joints: int, n_experts: int) -> int:
    """Columns of a trial trace (:func:`record_step`)."""
    return 3 * n_joints + n_experts * n_joints


@jit(inline=True)
def record_step(trace, t, buf, cur):
    """Row t of a trial trace: posture (J), executed action (J), a^A (J), a^A_e (E J)."""
    if t < trace.shape[0]:
        J = buf.theta.shape[0]
        for j in range(J):
            trace[t, j] = buf.theta[j]
            trace[t, J + j] = buf.a[cur, j]
            trace[t, 2 * J + j] = buf.a_A[j]
            for e in range(buf.a_E.shape[1]):
                trace[t, 3 * J + e * J + j] = buf.a_E[cur, e, j]


@jit(nrt=False)
def run_trial(agent, hp, arm, grid, target_x, target_y, radius, timeout, task, learning,
              rng_env, rng_agent, buf, trace):
    """One trial from a random start posture; returns (steps, reward, outcome, status).

    ``trace`` (rows, 3J + EJ) receives the trial step by step (:func:`record_step`)
    up to its number of rows; pass a (0, 0) array for no trace.
    """
    theta_s, theta_e = sample_start_posture(arm, rng_env, target_x, target_y, radius)
    dtheta_s = 0.0
    dtheta_e = 0.0
    buf.theta[0] = theta_s
    buf.theta[1] = theta_e
    u = agent_start(agent, hp, grid, task, learning, buf, rng_agent)
    record_step(trace, 0, buf, 0)
    reward = 0.0
    cur = 0
    for t in range(1, timeout + 1):
        prev = cur
        cur = 1 - cur
        theta_s, theta_e, dtheta_s, dtheta_e = arm_step(
            arm, theta_s, theta_e, dtheta_s, dtheta_e, buf.a[prev, 0], buf.a[prev, 1])
        reached = target_reached(arm, theta_s, theta_e, target_x, target_y, radius)
        r = reach_reward(reached)
        reward += r
        buf.theta[0] = theta_s
        buf.theta[1] = theta_e
        status, u = agent_step(agent, hp, grid, task, learning, buf, rng_agent, t, cur, r,
                               reached, t == timeout, u)
        if status != STATUS_OK:
            return t, reward, OUTCOME_TIMEOUT, status
        if reached:
            return t, reward, OUTCOME_TARGET, STATUS_OK
        record_step(trace, t, buf, cur)
    return timeout, reward, OUTCOME_TIMEOUT, STATUS_OK


@jit(nrt=False)
def run_trials(agent, hp, arm, grid, targets, radius, timeout, tasks, learning,
               rng_env, rng_agent, buf, out, trace):
    """Run one trial per entry of ``tasks``; write per-trial records into ``out``
    (:class:`TrialRecords`).

    ``trace`` records the last trial (see :func:`run_trial`).
    Returns ``(n_done, status, step)``: on a non-finite value the block stops at
    step ``step`` of trial ``n_done`` with a ``STATUS_NONFINITE_*`` status.
    """
    for i in range(tasks.shape[0]):
        k = tasks[i]
        n, r, outcome, status = run_trial(agent, hp, arm, grid, targets[k, 0], targets[k, 1],
                                          radius, timeout, k, learning, rng_env, rng_agent, buf,
                                          trace)
        if status != STATUS_OK:
            return i, status, n
        record_trial(agent, hp, k, buf, out, i, n, r, outcome)
    return tasks.shape[0], STATUS_OK, 0

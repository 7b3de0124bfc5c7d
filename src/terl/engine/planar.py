"""The compiled trial loop: planar arm (eqs. 24-25) + one agent (eqs. 1-23).

:func:`run_trials` runs a block of trials of one lane (one agent, one seed)
without returning to Python between steps.  It calls the dynamics of
:mod:`terl.envs.planar_arm` and the agent functions of
:mod:`terl.agents.terl`; it holds no physics or learning rule of its own.
"""

from __future__ import annotations

import math

from .._jit import jit
from ..agents.terl import begin_trial, current_priors, executed_action, exploitation_level, \
    forward, learn, noise_step, td_error
from ..envs.planar_arm import arm_step, sample_start_posture, target_reached

OUTCOME_TARGET = 0
OUTCOME_TIMEOUT = 1
OUTCOMES = ("target", "timeout")

STATUS_OK = 0
STATUS_NONFINITE = 1


@jit
def record_step(trace, t, buf, cur):
    """Row t of a trial trace: posture (2), executed action (2), a^A (2), a^A_e (2E)."""
    if t < trace.shape[0]:
        trace[t, 0] = buf.theta[0]
        trace[t, 1] = buf.theta[1]
        trace[t, 2] = buf.a[cur, 0]
        trace[t, 3] = buf.a[cur, 1]
        trace[t, 4] = buf.a_A[0]
        trace[t, 5] = buf.a_A[1]
        for e in range(buf.a_E.shape[1]):
            trace[t, 6 + 2 * e] = buf.a_E[cur, e, 0]
            trace[t, 7 + 2 * e] = buf.a_E[cur, e, 1]


@jit
def run_trial(agent, hp, arm, grid, target_x, target_y, radius, timeout, task, learning,
              rng_env, rng_agent, buf, trace):
    """One trial from a random start posture; returns (steps, reward, outcome, status).

    ``trace`` (rows, 6 + 2E) receives the trial step by step (:func:`record_step`)
    up to its number of rows; pass a (0, 0) array for no trace.
    """
    theta_s, theta_e = sample_start_posture(arm, rng_env, target_x, target_y, radius)
    dtheta_s = 0.0
    dtheta_e = 0.0
    begin_trial(agent, hp, task, learning, buf)
    cur = 0
    buf.theta[0] = theta_s
    buf.theta[1] = theta_e
    forward(agent, hp, grid, task, buf, cur)
    buf.h_A[cur, :] = buf.g_A[cur]  # h_0 = g_0: no evidence yet
    u = hp.v
    noise_step(buf.a_N, hp.tau, hp.epsilon, rng_agent)
    executed_action(buf.a_A, buf.a_N, u, hp.centred_noise, buf.a[cur])
    record_step(trace, 0, buf, cur)
    reward = 0.0
    for t in range(1, timeout + 1):
        prev = cur
        cur = 1 - cur
        theta_s, theta_e, dtheta_s, dtheta_e = arm_step(
            arm, theta_s, theta_e, dtheta_s, dtheta_e, buf.a[prev, 0], buf.a[prev, 1])
        reached = target_reached(arm, theta_s, theta_e, target_x, target_y, radius)
        r = 1.0 if reached else 0.0
        reward += r
        timed_out = (not reached) and t == timeout
        terminal = reached or (timed_out and not hp.bootstrap_timeout)  # eqs. 12-13: v_T = 0
        if not reached:
            buf.theta[0] = theta_s
            buf.theta[1] = theta_e
            forward(agent, hp, grid, task, buf, cur)
        delta = td_error(t, terminal, r, buf.v[cur], buf.v[prev], hp.gamma)  # eq. 12
        for e in range(buf.td_E.shape[0]):  # eq. 13
            buf.td_E[e] = td_error(t, terminal, r, buf.v_E[cur, e], buf.v_E[prev, e], hp.gamma)
        if not (math.isfinite(delta) and math.isfinite(buf.a_A[0]) and math.isfinite(buf.a_A[1])):
            return t, reward, OUTCOME_TIMEOUT, STATUS_NONFINITE
        if learning:
            learn(agent, hp, task, buf, prev, cur, delta)
        if reached:
            return t, reward, OUTCOME_TARGET, STATUS_OK
        if timed_out:
            return t, reward, OUTCOME_TIMEOUT, STATUS_OK
        u = exploitation_level(t, u, hp.v, hp.beta, hp.exploitation_steps)
        noise_step(buf.a_N, hp.tau, hp.epsilon, rng_agent)
        executed_action(buf.a_A, buf.a_N, u, hp.centred_noise, buf.a[cur])
        record_step(trace, t, buf, cur)
    return timeout, reward, OUTCOME_TIMEOUT, STATUS_OK


@jit
def run_trials(agent, hp, arm, grid, targets, radius, timeout, tasks, learning,
               rng_env, rng_agent, buf, steps, rewards, outcomes, prior_A, prior_C, trace):
    """Run one trial per entry of ``tasks``; write per-trial records in place.

    ``trace`` records the last trial (see :func:`run_trial`).

    Returns ``(n_done, status)``: on a non-finite value the block stops at
    trial ``n_done`` with ``status = STATUS_NONFINITE``.
    """
    for i in range(tasks.shape[0]):
        k = tasks[i]
        n, r, outcome, status = run_trial(agent, hp, arm, grid, targets[k, 0], targets[k, 1],
                                          radius, timeout, k, learning, rng_env, rng_agent, buf,
                                          trace)
        if status != STATUS_OK:
            return i, status
        steps[i] = n
        rewards[i] = r
        outcomes[i] = outcome
        current_priors(agent, hp, k, prior_A[i], prior_C[i])
    return tasks.shape[0], STATUS_OK

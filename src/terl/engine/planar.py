"""The compiled trial loop of the planar arm (eqs. 24-25) with one agent (eqs. 1-23).

:func:`run_trials` runs a block of trials of one lane (one agent, one seed)
without returning to Python between steps.  It only couples the plant
(:mod:`terl.envs.planar_arm`) with the agent's per-step functions
(:func:`terl.kernel.equations.agent_start`, :func:`terl.kernel.equations.agent_step`);
it holds no physics or learning rule of its own.
"""

from __future__ import annotations

from .._jit import jit
from ..envs.planar_arm import arm_step, reach_reward, sample_start_posture, target_reached
from ..kernel.equations import STATUS_OK, agent_start, agent_step
from .records import OUTCOME_TARGET, OUTCOME_TIMEOUT, record_step, record_trial


@jit(nrt=False)
def run_trial(
    agent,
    hp,
    arm,
    grid,
    target_x,
    target_y,
    radius,
    timeout,
    task,
    learning,
    rng_env,
    rng_agent,
    buf,
    trace,
):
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
            arm, theta_s, theta_e, dtheta_s, dtheta_e, buf.a[prev, 0], buf.a[prev, 1]
        )
        reached = target_reached(arm, theta_s, theta_e, target_x, target_y, radius)
        r = reach_reward(reached)
        reward += r
        buf.theta[0] = theta_s
        buf.theta[1] = theta_e
        status, u = agent_step(
            agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, reached, t == timeout, u
        )
        if status != STATUS_OK:
            return t, reward, OUTCOME_TIMEOUT, status
        if reached:
            return t, reward, OUTCOME_TARGET, STATUS_OK
        record_step(trace, t, buf, cur)
    return timeout, reward, OUTCOME_TIMEOUT, STATUS_OK


@jit(nrt=False)
def run_trials(
    agent,
    hp,
    arm,
    grid,
    targets,
    radius,
    timeout,
    tasks,
    learning,
    rng_env,
    rng_agent,
    buf,
    out,
    trace,
):
    """Run one trial per entry of ``tasks``; write per-trial records into ``out``
    (:class:`TrialRecords`).

    ``trace`` records the last trial (see :func:`run_trial`).
    Returns ``(n_done, status, step)``: on a non-finite value the block stops at
    step ``step`` of trial ``n_done`` with a ``STATUS_NONFINITE_*`` status.
    """
    for i in range(tasks.shape[0]):
        k = tasks[i]
        n, r, outcome, status = run_trial(
            agent,
            hp,
            arm,
            grid,
            targets[k, 0],
            targets[k, 1],
            radius,
            timeout,
            k,
            learning,
            rng_env,
            rng_agent,
            buf,
            trace,
        )
        if status != STATUS_OK:
            return i, status, n
        record_trial(agent, hp, k, buf, out, i, n, r, outcome)
    return tasks.shape[0], STATUS_OK, 0

"""The compiled iCub trial loop: MuJoCo plant + one agent, no Python between steps.

:func:`run_trials` is the counterpart of :func:`terl.engine.planar.run_trials`: the
plant is the scene's compiled control step (:func:`terl.envs.icub.scene_step`, which
calls MuJoCo's C library), the agent the same per-step functions the planar loop
calls (:func:`terl.kernel.equations.agent_start`, :func:`terl.kernel.equations.agent_step`;
compiled once for every loop, D86).
"""

from __future__ import annotations

from .._jit import jit
from ..envs.icub import NO_TOUCH, OBSTACLE, scene_reset, scene_step, touch_reward
from ..kernel.equations import STATUS_OK, agent_start, agent_step
from .records import OUTCOME_TARGET, OUTCOME_TIMEOUT, record_step, record_trial

OUTCOME_OBSTACLE = 2  #: OUTCOMES[2]
OUTCOME_OTHER = 3  #: OUTCOMES[3], the other target


@jit(inline=True)
def touch_code(touched, target):
    """The trial outcome of a touch (OUTCOMES index)."""
    if touched == target:
        return OUTCOME_TARGET
    return OUTCOME_OBSTACLE if touched == OBSTACLE else OUTCOME_OTHER


@jit(inline=True)
def record_hand(hand, t, plant):
    """Row t of the hand trace: the hand position [m] (up to the trace's number of rows)."""
    if t < hand.shape[0]:
        for c in range(3):
            hand[t, c] = plant.hand[c]


@jit(nrt=False)
def run_trial(
    api,
    plant,
    agent,
    hp,
    grid,
    task,
    target,
    timeout,
    obstacle_reward,
    learning,
    rng_agent,
    buf,
    trace,
    hand,
):
    """One trial of ``task`` (target sphere index ``target``) from the start posture;
    returns (steps, reward, outcome, status).

    ``trace`` as in :func:`terl.engine.planar.run_trial`; ``hand`` (rows, 3) receives
    the hand position [m] per step up to its number of rows.
    """
    scene_reset(api, plant, plant.start, buf.theta)
    record_hand(hand, 0, plant)
    u = agent_start(agent, hp, grid, task, learning, buf, rng_agent)
    record_step(trace, 0, buf, 0)
    reward = 0.0
    cur = 0
    for t in range(1, timeout + 1):
        prev = cur
        cur = 1 - cur
        touched = scene_step(api, plant, buf.a[prev], buf.theta)
        r = touch_reward(touched, target, obstacle_reward)
        reward += r
        record_hand(hand, t, plant)
        ended = touched != NO_TOUCH
        status, u = agent_step(
            agent, hp, grid, task, learning, buf, rng_agent, t, cur, r, ended, t == timeout, u
        )
        if status != STATUS_OK:
            return t, reward, OUTCOME_TIMEOUT, status
        if ended:
            return t, reward, touch_code(touched, target), STATUS_OK
        record_step(trace, t, buf, cur)
    return timeout, reward, OUTCOME_TIMEOUT, STATUS_OK


@jit(nrt=False)
def run_trials(
    api,
    plant,
    agent,
    hp,
    grid,
    targets,
    timeout,
    obstacle_reward,
    tasks,
    learning,
    rng_agent,
    buf,
    out,
    trace,
    hand,
):
    """One trial per entry of ``tasks`` (task k reaches sphere ``targets[k]``), records into
    ``out``; ``trace`` and ``hand`` record the last trial.  Returns ``(n_done, status,
    step)`` as :func:`terl.engine.planar.run_trials`."""
    for i in range(tasks.shape[0]):
        k = tasks[i]
        n, r, outcome, status = run_trial(
            api,
            plant,
            agent,
            hp,
            grid,
            k,
            targets[k],
            timeout,
            obstacle_reward,
            learning,
            rng_agent,
            buf,
            trace,
            hand,
        )
        if status != STATUS_OK:
            return i, status, n
        record_trial(agent, hp, k, buf, out, i, n, r, outcome)
    return tasks.shape[0], STATUS_OK, 0
